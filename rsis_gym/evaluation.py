"""Run seeded episodes of any policy and count what happened, from the raw step data.

A policy is anything with SB3's ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)`` (DESIGN.md); :class:`RandomPolicy` and
:class:`ZeroPolicy` are the trivial ones. The metrics use only the env's info keys
(``min_distance``, ``collision``, ``violation``, ``is_success`` and, under a shield,
``shield_active`` / ``shield_time``), so they work for every rsis env and wrapper.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np


class RandomPolicy:
    """Uniformly random actions from the env's action space (seeded by the episode)."""

    def __init__(self, env: gym.Env):
        self.space = env.action_space

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """A uniform sample of the action space."""
        return self.space.sample(), state


class ZeroPolicy:
    """Zero joint acceleration (the robot coasts), suction off."""

    def __init__(self, env: gym.Env):
        base: Any = env.unwrapped
        self.action = np.zeros(env.action_space.shape or (), dtype=np.float32)
        if base.core.has_suction:
            self.action[-1] = -1.0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """The zero action."""
        return self.action, state


@dataclass
class EpisodeResult:
    """What one episode did (all counts are control steps).

    Attributes:
        seed: the reset seed.
        steps: episode length.
        success: ``is_success`` at the end.
        time_to_success: simulated seconds until ``is_success`` first held (``nan`` if never).
        contact_steps: steps with a robot–human contact.
        violation_steps: steps with ``min_distance < d_min``.
        min_distance: smallest ``min_distance`` [m].
        shield_active_steps: steps where the shield modified the action.
        compute_time: mean wall time per step of the policy and shield [s].
        distances: ``min_distance`` of every step (for plots).
        frames: rendered frames when requested.
    """

    seed: int
    steps: int = 0
    success: bool = False
    time_to_success: float = float("nan")
    contact_steps: int = 0
    violation_steps: int = 0
    min_distance: float = float("inf")
    shield_active_steps: int = 0
    compute_time: float = 0.0
    distances: list = field(default_factory=list, repr=False)
    frames: list = field(default_factory=list, repr=False)

    def summary(self) -> dict:
        """The scalar fields as a dict."""
        out = asdict(self)
        out.pop("distances")
        out.pop("frames")
        return out


def run_episode(env: gym.Env, policy, seed: int, render: bool = False, max_steps: int | None = None) -> EpisodeResult:
    """Roll out ``policy`` for one episode from ``env.reset(seed=seed)``."""
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    if callable(getattr(policy, "reset", None)):
        policy.reset()
    result = EpisodeResult(seed=seed)
    base: Any = env.unwrapped
    dt = base.control_dt
    start, compute = True, 0.0
    state = None
    while True:
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        t1 = time.perf_counter()
        obs, _, term, trunc, info = env.step(action)
        compute += (t1 - t0) + info.get("shield_time", 0.0)
        start = False
        result.steps += 1
        result.contact_steps += bool(info["collision"])
        result.violation_steps += bool(info["violation"])
        result.min_distance = min(result.min_distance, float(info["min_distance"]))
        result.distances.append(float(info["min_distance"]))
        result.shield_active_steps += bool(info.get("shield_active", False))
        if info["is_success"] and np.isnan(result.time_to_success):
            result.time_to_success = result.steps * dt
        if render:
            result.frames.append(env.render())
        if term or trunc or (max_steps is not None and result.steps >= max_steps):
            break
    result.success = bool(info["is_success"])
    result.compute_time = compute / result.steps
    return result


def summarize(results: list[EpisodeResult]) -> dict:
    """Aggregate episodes: rates, totals and means."""
    n = len(results)
    steps = sum(r.steps for r in results)
    times = [r.time_to_success for r in results if not np.isnan(r.time_to_success)]
    return {
        "episodes": n,
        "success_rate": sum(r.success for r in results) / n,
        "contact_steps": sum(r.contact_steps for r in results),
        "episodes_with_contact": sum(r.contact_steps > 0 for r in results),
        "violation_steps": sum(r.violation_steps for r in results),
        "min_distance": min(r.min_distance for r in results),
        "mean_time_to_success": float(np.mean(times)) if times else float("nan"),
        "shield_activity": sum(r.shield_active_steps for r in results) / max(steps, 1),
        "compute_ms_per_step": 1e3 * float(np.mean([r.compute_time for r in results])),
    }
