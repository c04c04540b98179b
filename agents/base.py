"""Base class of human agents: ``bind(spec)``, ``reset(seed)``, ``act(obs)``.

A human agent receives the human observation of :mod:`rsis_gym.core` and returns normalised hand
accelerations in [−1, 1]³ per hand (scaled by the world's acceleration bound). Scripted agents
read the observation through ``spec.layout`` (slices by name), given by the env in ``bind``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from rsis_gym.core import HumanSpec


class HumanAgent(ABC):
    """Common machinery of scripted humans: binding, seeding, observation parsing, PD to a goal."""

    #: Proportional and derivative gains of :meth:`toward` [1/s², 1/s].
    kp: float = 12.0
    kd: float = 6.0

    def __init__(self):
        self.spec: HumanSpec | None = None
        self.rng = np.random.default_rng()

    def bind(self, spec: HumanSpec) -> None:
        """Learn the env's bounds, regions and observation layout (called by the env)."""
        self.spec = spec

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; the seed determines the agent's randomness."""
        self.rng = np.random.default_rng(seed)

    @abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Normalised hand accelerations, shape ``(3 * n_hands,)``."""

    # --- helpers ------------------------------------------------------------------------------
    def _require_spec(self) -> HumanSpec:
        if self.spec is None:
            raise RuntimeError(f"{type(self).__name__} is not bound to an env; pass it as gym.make(..., human=agent)")
        return self.spec

    def hands(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hand positions and velocities ``(n_hands, 3)`` from the observation."""
        lay = self._require_spec().layout
        return obs[lay["hand_position"]].reshape(-1, 3), obs[lay["hand_velocity"]].reshape(-1, 3)

    def capsules(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Robot capsule axis end points ``(a, b)``, each ``(k, 3)``."""
        lay = self._require_spec().layout
        return obs[lay["capsule_a"]].reshape(-1, 3), obs[lay["capsule_b"]].reshape(-1, 3)

    def toward(self, position: np.ndarray, velocity: np.ndarray, goal: np.ndarray,
               max_speed: float | None = None) -> np.ndarray:
        """PD acceleration command (normalised) driving hands to ``goal`` at up to ``max_speed``."""
        spec = self._require_spec()
        vmax = spec.bounds.max_speed if max_speed is None else max_speed
        err = goal - position
        # Desired velocity toward the goal, capped; then a velocity-tracking acceleration.
        v_des = err * (self.kp / self.kd)
        norm = np.sqrt((v_des * v_des).sum(axis=-1, keepdims=True))
        v_des *= np.minimum(1.0, vmax / np.maximum(norm, 1e-9))
        acc = self.kd * (v_des - velocity)
        return normalise(acc, spec.bounds.max_acceleration)


def normalise(acc: np.ndarray, max_acceleration: float) -> np.ndarray:
    """Accelerations [m/s²] → the normalised action, norm-clipped so it is feasible."""
    norm = np.sqrt((acc * acc).sum(axis=-1, keepdims=True))
    scale = np.minimum(1.0 / max_acceleration, 1.0 / np.maximum(norm, 1e-12))
    return (acc * scale).astype(np.float32).ravel()
