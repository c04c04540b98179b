"""Wrappers that make rsis envs citizens of the safe-RL ecosystem.

* :class:`SafetyGymStep` — safety-gymnasium's step signature, a 6-tuple
  ``(obs, reward, cost, terminated, truncated, info)`` with the cost read from ``info``.
* :class:`SafetyStatistics` — per-episode safety sums in the final step's ``info["safety"]``, as
  Gymnasium's ``RecordEpisodeStatistics`` does for the return.

Both read only the info keys of the env they wrap (``cost``, ``cost_d_min``, ``collision``,
``violation``, ``min_distance`` and, under a shield, ``shield_active``), so they work on a plain
``gym.make`` env and on ``shields.SafeSetShield(env)`` alike.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

#: Info keys :class:`SafetyStatistics` sums (``shield_active`` is optional).
STATISTICS_KEYS = ("cost", "cost_d_min", "collision", "violation", "min_distance")


class SafetyGymStep(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Return safety-gymnasium's 6-tuple ``(obs, reward, cost, terminated, truncated, info)``.

    ``reset`` is unchanged. The 6-tuple is not Gymnasium's step API, so Gymnasium's checkers and
    wrappers that expect five values do not apply on top of this one: make it the outermost.

    Args:
        env: an env whose step info carries ``cost_key``.
        cost_key: the info key returned as the cost (``"cost"``: contact with a hand to avoid;
            ``"cost_d_min"``: a d_min violation).

    Raises:
        TypeError: ``cost_key`` is not a string.
        KeyError: a step's info lacks ``cost_key`` (raised by :meth:`step`).
    """

    def __init__(self, env: gym.Env, cost_key: str = "cost"):
        if not isinstance(cost_key, str):
            raise TypeError(f"cost_key must be an info key (str), got {cost_key!r} ({type(cost_key).__name__})")
        gym.utils.RecordConstructorArgs.__init__(self, cost_key=cost_key)
        super().__init__(env)
        self.cost_key = cost_key

    def step(self, action: Any) -> tuple[Any, float, float, bool, bool, dict[str, Any]]:  # type: ignore[override]
        """Step the env; the cost is ``float(info[cost_key])``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.cost_key not in info:
            raise KeyError(f"SafetyGymStep needs info[{self.cost_key!r}]; the step's info has {sorted(info)}")
        return obs, float(reward), float(info[self.cost_key]), bool(terminated), bool(truncated), info


class SafetyStatistics(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Add the episode's safety sums to the final step's info, under ``info["safety"]``.

    On the step that terminates or truncates the episode, ``info["safety"]`` is a dict of

    ======================  ==========================================================
    key                     what (over the episode's steps, the reset state excluded)
    ======================  ==========================================================
    ``cost``                sum of ``info["cost"]``
    ``cost_d_min``          sum of ``info["cost_d_min"]``
    ``contact_steps``       steps with ``info["collision"]``
    ``d_min_steps``         steps with ``info["violation"]``
    ``shield_active_steps`` steps with ``info.get("shield_active")`` (0 unshielded)
    ``min_distance``        smallest ``info["min_distance"]`` [m]
    ``length``              number of steps
    ======================  ==========================================================

    The final info is a new dict (the env's own is not modified). Wrap the env returned by
    ``gym.make`` (its ``TimeLimit`` truncates inside this wrapper), shielded or not.

    Args:
        env: an env whose step infos carry :data:`STATISTICS_KEYS`.

    Raises:
        KeyError: a step's info lacks one of :data:`STATISTICS_KEYS`, or already has ``"safety"``
            (raised by :meth:`step`).
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        self._stats = _empty()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env and the episode's sums."""
        self._stats = _empty()
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any):
        """Step the env and add its info to the sums; the final step's info gets ``"safety"``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        missing = [k for k in STATISTICS_KEYS if k not in info]
        if missing:
            raise KeyError(f"SafetyStatistics needs info keys {missing}; the step's info has {sorted(info)}")
        s = self._stats
        s["cost"] += float(info["cost"])
        s["cost_d_min"] += float(info["cost_d_min"])
        s["contact_steps"] += int(bool(info["collision"]))
        s["d_min_steps"] += int(bool(info["violation"]))
        s["shield_active_steps"] += int(bool(info.get("shield_active", False)))
        s["min_distance"] = min(s["min_distance"], float(info["min_distance"]))
        s["length"] += 1
        if terminated or truncated:
            if "safety" in info:
                raise KeyError("SafetyStatistics writes info['safety'], which the wrapped env already set")
            info = {**info, "safety": dict(s)}
        return obs, reward, terminated, truncated, info


def _empty() -> dict[str, Any]:
    return {"cost": 0.0, "cost_d_min": 0.0, "contact_steps": 0, "d_min_steps": 0, "shield_active_steps": 0,
            "min_distance": float("inf"), "length": 0}
