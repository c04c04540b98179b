"""Residual RL: a learner's action is a small correction added to a base policy's action.

:class:`ResidualAction` is a Gymnasium wrapper whose action ``r ∈ [−1, 1]ⁿ`` (same shape as the
wrapped env's action) becomes ``clip(a_base + scale · r, −1, 1)``, where ``a_base`` is the base
policy's action for the current state (e.g. the scripted :class:`planners.expert.PickPlaceExpert`).
With ``r = 0`` the env sees exactly the base policy's actions. By default the observation is the
env's observation with ``a_base`` appended, so the learner sees what it corrects.

To keep the safety filter last, wrap the *shielded* env: ``ResidualAction(SafeSetShield(env),
"expert")``. The shield then filters the sum ``a_base + scale · r`` (what the robot would execute),
not the residual alone; :func:`make_residual_env` builds it in this order. With the pick-and-place
suction command as the last action entry, a residual of magnitude ``scale < 1`` cannot flip the
base's ±1 suction decision.

Example:
    >>> env = make_residual_env(gym.make("rsis/PickPlace-v0"), "expert", scale=0.3)  # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from planners.policies import RESIDUAL_BASES as BASES
from planners.policies import make_robot_policy
from rsis_gym.checks import finite_array

#: Default residual scale: the correction spans ±30 % of the action box.
DEFAULT_SCALE = 0.3


class ResidualActionError(ValueError):
    """A residual action of the wrong shape or with NaN/inf entries."""


class ResidualAction(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Action = base policy's action + ``scale`` × the learner's residual, clipped to the action box.

    Args:
        env: the env the summed action goes to; for shielded residual RL the shielded env (see the
            module docstring).
        base: a policy with SB3's ``predict(obs, state=None, episode_start=None, deterministic=True)``
            bound to ``env``, or a name of :data:`BASES` (built by
            :func:`planners.policies.make_robot_policy`: ``"expert"`` the task's scripted reference,
            ``"rsis"`` the CFS-based :class:`planners.RSISPolicy`, ``"zero"`` zero acceleration).
        scale: residual magnitude, ``0 < scale``; the correction is at most ``scale`` per entry.
        observe_base: append the base action to the observation.

    The constructor arguments are recorded in ``env.spec`` (Gymnasium's ``RecordConstructorArgs``),
    so ``env.spec.make()`` rebuilds the stack; with a policy object as ``base`` the rebuilt wrapper
    reuses that object, which stays bound to the original env: pass a name to make it rebuildable.

    Raises:
        ValueError: ``scale`` not positive and finite, ``env`` without a bounded ``Box`` action space,
            or ``base`` a name not in :data:`BASES` or with no policy for the env's task.
        TypeError: ``base`` has no ``predict``.
    """

    def __init__(self, env: gym.Env, base: Any = "expert", scale: float = DEFAULT_SCALE, observe_base: bool = True):
        gym.utils.RecordConstructorArgs.__init__(self, base=base, scale=scale, observe_base=observe_base)
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or not np.all(np.isfinite(space.low)) or \
                not np.all(np.isfinite(space.high)):
            raise ValueError(f"ResidualAction needs a bounded Box action space, got {space}")
        if not np.isfinite(scale) or scale <= 0:
            raise ValueError(f"scale must be a positive finite number, got {scale!r}")
        if isinstance(base, str) and base not in BASES:
            raise ValueError(f"unknown base policy {base!r}; expected one of {BASES}")
        self.base = make_robot_policy(base, env) if isinstance(base, str) else base
        if not callable(getattr(self.base, "predict", None)):
            raise TypeError(f"base policy must have predict(obs, ...), got {type(self.base).__name__}")
        self.base_name = base if isinstance(base, str) else type(base).__name__
        self.scale = float(scale)
        self.observe_base = bool(observe_base)
        self._low = space.low.astype(np.float64)
        self._shape: tuple[int, ...] = self._low.shape
        self._high = space.high.astype(np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, space.shape, np.float32)
        inner = env.observation_space
        if self.observe_base:
            if not isinstance(inner, gym.spaces.Box) or len(inner.shape) != 1:
                raise ValueError(f"observe_base needs a flat Box observation space, got {inner}")
            self.observation_space = gym.spaces.Box(
                np.concatenate([inner.low, space.low]).astype(np.float32),
                np.concatenate([inner.high, space.high]).astype(np.float32),
                dtype=np.float32,
            )
        self._base_action: np.ndarray | None = None
        self._episode_start = True

    @property
    def base_action(self) -> np.ndarray:
        """The base policy's action for the current state (computed at reset and after each step)."""
        if self._base_action is None:
            raise RuntimeError("the env has not been reset; call reset() first")
        return self._base_action

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.base.predict(obs, episode_start=np.array([self._episode_start]), deterministic=True)
        self._episode_start = False
        a = np.asarray(action, dtype=np.float64).reshape(self._low.shape)
        self._base_action = np.clip(a, self._low, self._high)
        if not self.observe_base:
            return obs
        return np.concatenate([obs, self._base_action]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset the env and the base policy; returns the (augmented) observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        if callable(getattr(self.base, "reset", None)):
            self.base.reset()
        self._episode_start = True
        return self._observe(obs), info

    def action(self, residual) -> np.ndarray:
        """The summed action ``clip(a_base + scale · residual)`` for ``residual`` (checked)."""
        r = finite_array(residual, self._shape, "residual action", ResidualActionError)
        summed = self.base_action + self.scale * np.clip(r, -1.0, 1.0)
        return np.clip(summed, self._low, self._high).astype(self.env.action_space.dtype)

    def step(self, residual):
        """Step the env with the summed action; adds ``residual_base_action`` and ``residual_action`` to ``info``."""
        base_action = self.base_action
        action = self.action(residual)
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info.update(residual_base_action=base_action, residual_action=action)
        return self._observe(obs), reward, terminated, truncated, info

    def close(self):
        """Close the base policy (if it has ``close``) and the env."""
        if callable(getattr(self.base, "close", None)):
            self.base.close()
        super().close()


def make_residual_env(env: gym.Env, base: Any = "expert", scale: float = DEFAULT_SCALE, shield: bool = False,
                      observe_base: bool = True, **shield_params) -> ResidualAction:
    """``ResidualAction`` over ``env``, with :class:`shields.SafeSetShield` in between when ``shield``.

    The shield sits between the residual and the env, so it filters the summed action.
    """
    if shield:
        from shields import SafeSetShield

        env = SafeSetShield(env, **shield_params)
    return ResidualAction(env, base, scale, observe_base)
