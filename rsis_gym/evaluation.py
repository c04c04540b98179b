"""Run seeded episodes of any policy and count what happened, from the raw step data.

A policy is anything with SB3's ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)`` (docs/design.md; :mod:`planners.policies` builds them by
name). The metrics use only the env's info keys
(``min_distance``, ``collision``, ``violation``, ``is_success`` and, under a shield,
``shield_active`` / ``shield_time``), so they work for every rsis env and wrapper.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from rsis_gym.actions import joint_acceleration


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
        onsets: contact onsets by kind (:class:`ContactOnsets`), or ``None`` if no travel bound
            was available to classify them.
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
    onsets: dict | None = None
    distances: list = field(default_factory=list, repr=False)
    frames: list = field(default_factory=list, repr=False)

    def summary(self) -> dict:
        """The scalar fields as a dict."""
        out = asdict(self)
        out.pop("distances")
        out.pop("frames")
        return out


def shield_in(env) -> Any:
    """The first wrapper in ``env``'s chain with a shield's ``algorithm`` and ``last_diagnostics``, or ``None``."""
    while env is not None:
        if hasattr(env, "algorithm") and hasattr(env, "last_diagnostics"):
            return env
        env = getattr(env, "env", None)
    return None


def run_episode(env: gym.Env, policy, seed: int, render: bool = False, max_steps: int | None = None,
                travel: Any = None) -> EpisodeResult:
    """Roll out ``policy`` for one episode from ``env.reset(seed=seed)``.

    ``travel``: an object with ``max_travel(dq, u, dt, payload)`` (``shields.SafeSetAlgorithm``)
    that classifies contact onsets (:class:`ContactOnsets`); default: the shield's in ``env``'s
    wrapper chain, if there is one. The applied input is the shield's output, or the action.
    """
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    if callable(getattr(policy, "seed", None)):  # a random policy samples its own copy of the space
        policy.seed(seed)
    if callable(getattr(policy, "reset", None)):
        policy.reset()
    result = EpisodeResult(seed=seed)
    base: Any = env.unwrapped
    dt = base.control_dt
    onsets = EpisodeOnsets(env, travel)
    start, compute = True, 0.0
    state = None
    while True:
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        t1 = time.perf_counter()
        onsets.before_step()
        obs, _, term, trunc, info = env.step(action)
        onsets.after_step(action, info)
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
    result.onsets = onsets.counts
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
        **{f"contact_onsets_{kind}": (sum(r.onsets[kind] for r in results if r.onsets is not None)
                                      if all(r.onsets for r in results) else None) for kind in ContactOnsets.KINDS},
    }


#: Largest travel [m] of any robot point during a step that counts as standstill (docs/safety.md):
#: a braked arm keeps, for a step, a residual speed of 1–2 % of its last speed change.
STANDSTILL_TRAVEL = 2e-3


class ContactOnsets:
    """Counts the onsets of unsafe contact by kind: at standstill, pushed, or moving (docs/safety.md).

    An onset is the first step of a run of ``info["unsafe_contact"]`` steps. It is *at standstill*
    if no robot point could move more than :data:`STANDSTILL_TRAVEL` during the step (the caller
    passes that travel, e.g. ``SafeSetAlgorithm.max_travel`` of the joint velocity at the start of
    the step and the applied input); *pushed* if a hand or what it carries touched the robot
    (``world.touched``) since the robot was last at standstill; otherwise *moving*, which the
    shield's Claim 1 excludes.
    """

    KINDS = ("standstill", "pushed", "moving")

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        """Zero the counts (call at every episode start, or keep counting across episodes)."""
        self.counts = dict.fromkeys(self.KINDS, 0)
        self._was_unsafe = False
        self._pushed = False

    def update(self, unsafe: bool, travel: float, touched: bool) -> str | None:
        """Record one step; returns the kind of the onset it starts, or ``None``."""
        still = float(travel) <= STANDSTILL_TRAVEL
        kind = None
        if unsafe and not self._was_unsafe:
            kind = "standstill" if still else "pushed" if self._pushed else "moving"
            self.counts[kind] += 1
        self._was_unsafe = bool(unsafe)
        self._pushed = bool(touched) or (self._pushed and not still)
        return kind


class EpisodeOnsets:
    """:class:`ContactOnsets` of one episode of ``env``, fed around each ``env.step``.

    ``travel``: an object with ``max_travel(dq, u, dt, payload)`` (``shields.SafeSetAlgorithm``);
    default: the shield's in ``env``'s wrapper chain. The applied input is the shield's output,
    or the (clipped, scaled) action without a shield. :attr:`counts` is ``None`` when there is
    no travel bound or no world to read.
    """

    def __init__(self, env: gym.Env, travel: Any = None):
        self.base: Any = env.unwrapped
        self.shield = shield_in(env)
        self.travel = self.shield.algorithm if travel is None and self.shield is not None else travel
        self.world: Any = getattr(getattr(self.base, "core", None), "world", None)
        self.onsets = ContactOnsets() if self.travel is not None and self.world is not None else None
        self._dq = np.zeros(0)

    def before_step(self) -> None:
        """Remember the joint velocity at the start of the step."""
        if self.onsets is not None:
            self._dq = self.world.dq.copy()

    def after_step(self, action, info: dict) -> str | None:
        """Classify the step just taken; the kind of the onset it starts, or ``None``."""
        if self.onsets is None:
            return None
        n = self._dq.size
        u = self.shield.last_diagnostics.u if self.shield is not None else joint_acceleration(
            action, np.asarray(self.base.action_scale)[:n])
        moved = self.travel.max_travel(self._dq, u, self.base.control_dt, self.base.controller_view().payload)
        return self.onsets.update(bool(info.get("unsafe_contact", info["collision"])), moved,
                                  bool(self.world.touched))

    @property
    def counts(self) -> dict | None:
        """Onsets by kind so far, or ``None`` (class doc)."""
        return None if self.onsets is None else dict(self.onsets.counts)
