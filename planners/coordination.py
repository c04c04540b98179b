"""Coordination of the two layers of RSIS: the long-term margin (paper Section III-C).

"To avoid instability, a margin is added in the safety constraint in the long term planner so
that the long term plan will not be revoked by the short term planner if the long term
prediction of the human motion is correct." The margin that achieves this is the distance the
short-term layer itself keeps: a plan closer to a hand than the SSA shield lets the arm be is
revoked at every step, and the arm ends up parked on the shield's boundary while the plan keeps
pulling it in (a local minimum of the two layers together, not of either one).

:class:`ShieldStandoff` computes that distance for :class:`shields.SafeSetShield`'s sampled set of
safe control from its parameters alone (it reads ``D``, ``k_φ``,
``η_R`` and the discretisation of the shield found in the env's wrapper chain; the hand's worst
case over a period is the shield's own :func:`shields.safe_set.human_worst_approach`). With the
safety index ``φ = D − d|d| − k_φ ḋ`` (Section IV-D) the sampled shield requires the next sample
to satisfy ``φ₁ ≤ −η_R t_c`` (the sampled counterpart of eq. 12–13, ``t_c`` the control period)
for the worst human within its bounds: approaching along the normal at ``a_max`` until
``v_max``. For a robot point approaching a hand at speed ``s`` while the hand approaches at
``w`` (both ≥ 0, towards each other), the hand covers ``Δ_h = w t_c + ½ a_max t_c²`` (capped at
``v_max``) and reaches ``w₁ = min(w + a_max t_c, v_max)``, the robot covers ``s t_c``, and
``φ₁ ≤ −η_R t_c`` holds iff the surface distance now is at least

    ``d_s(w, s) = s t_c + Δ_h + sqrt(D + η_R t_c + k_φ (s + w₁))``.

For the lrmate200id7l defaults (``D = 0.15²``, ``k_φ = 0.8``, ``η_R = 0.1``, ``t_c = 0.05 s``,
``a_max = 6 m/s²``) ``d_s(0, 0) ≈ 0.52 m``: the shield pushes the arm away from a hand at rest
until it is half a metre from it, because the hand might start towards the arm at any moment
(the ``k_φ a_max t_c`` term).

Read the other way round, the same condition caps how fast the arm may approach a hand it is
``d`` away from: ``s ≤ s_max(d, w)`` (:meth:`ShieldStandoff.approach_speed`, the inverse of
``d_s`` in ``s``). Near the standoff ``s_max`` falls to zero (``∂d_s/∂s ≈ t_c + k_φ / (2√…)``,
about 0.8 s at rest: an arm 0.1 m outside the standoff may close in at ~0.12 m/s), so the
shield turns every approach into an exponential creep towards its boundary. A plan that closes
in faster is revoked at every step (the shield is *active*) even though it ends outside the
standoff; :meth:`ShieldStandoff.approach_envelope` is the closest a plan may come over its
horizon without that.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from planners._kernels import worst_approach


class PartBounds(NamedTuple):
    """Each part's bounds as the shield reads them (``HumanEstimate``), ``(P,)`` arrays for the last axis of a call.

    Attributes:
        max_speed: ``v_max`` per part [m/s].
        max_acceleration: ``a_max`` per part [m/s²] (a speed profile's growth rate where
            ``speed_bound`` is finite).
        speed_bound: the part's current speed bound [m/s], where its worst approach starts; ``−inf``
            for a part with an acceleration bound (the hands).
    """

    max_speed: np.ndarray
    max_acceleration: np.ndarray
    speed_bound: np.ndarray

    @classmethod
    def from_estimate(cls, estimate, names=None) -> PartBounds | None:
        """The bounds of ``estimate``'s entries ``names`` (default: all), or ``None`` when it has none of its own."""
        if not len(estimate.max_speed):
            return None
        index = slice(None) if names is None else [estimate.names.index(n) for n in names]
        now = np.asarray(estimate.speed_bound, dtype=float)
        now = np.full(len(estimate.names), -np.inf) if not len(now) else now
        return cls(np.asarray(estimate.max_speed, dtype=float)[index],
                   np.asarray(estimate.max_acceleration, dtype=float)[index], now[index])


@dataclass(frozen=True)
class ShieldStandoff:
    """The distance the sampled SSA shield keeps from a hand (module docstring).

    Attributes:
        D: safety-index constant ``D`` [m²].
        k_phi: safety-index gain ``k_φ`` [s·m].
        eta: ``η_R`` [m²/s].
        control_dt: control period ``t_c`` over which the shield's input is held [s].
        max_acceleration: human bound ``a_max`` [m/s²].
        max_speed: human bound ``v_max`` [m/s].
        sampled: the shield uses the sampled set (else the paper's continuous-time set with the
            ``φ ≥ 0`` switch, which only keeps ``d ≥ √D`` from a hand at rest).
    """

    D: float
    k_phi: float
    eta: float
    control_dt: float
    max_acceleration: float
    max_speed: float
    sampled: bool = True

    @classmethod
    def from_env(cls, env) -> ShieldStandoff | None:
        """The standoff of the first SSA shield in ``env``'s wrapper chain, or ``None`` if there is none.

        A shield is recognised by an ``algorithm.params`` with ``D``, ``k_phi`` and ``eta`` (what
        :class:`shields.SafeSetShield` has); the human bounds and control period are the env's.
        """
        base = env.unwrapped
        core = getattr(base, "core", None)
        bounds = getattr(core, "bounds", None)
        current = env
        while current is not None:
            params = getattr(getattr(current, "algorithm", None), "params", None)
            if params is not None and all(hasattr(params, a) for a in ("D", "k_phi", "eta")) and bounds is not None:
                return cls(
                    D=float(params.D), k_phi=float(params.k_phi), eta=float(params.eta),
                    control_dt=float(base.control_dt), max_acceleration=float(bounds.max_acceleration),
                    max_speed=float(bounds.max_speed),
                    sampled=getattr(params, "discretization", "sampled") == "sampled",
                )
            current = getattr(current, "env", None)
        return None

    def distance(self, human_approach: np.ndarray | float = 0.0,
                 robot_approach: np.ndarray | float = 0.0, parts: PartBounds | None = None) -> np.ndarray:
        """``d_s(w, s)`` [m] for hand approach speeds ``w`` and robot approach speeds ``s`` [m/s].

        Negative speeds are parts moving apart: a receding hand may be followed closely (the
        square root's argument is clipped at 0), never closer than 0. ``parts``: each part's own
        bounds along the last axis of ``w`` (the articulated body's), as the shield's rows use
        them; ``None``: the hand bounds for every part.
        """
        w = self._clipped(human_approach, parts)
        s = np.asarray(robot_approach, dtype=float)
        if not self.sampled:
            return np.sqrt(self.D) + 0.0 * (w + s)
        dt = self.control_dt
        travel, w1 = self._hand_terms(w, parts)  # hand displacement over the period, final approach speed
        root = np.sqrt(np.maximum(self.D + self.eta * dt + self.k_phi * (s + w1), 0.0))
        return np.maximum(s * dt + travel + root, 0.0)

    def _clipped(self, human_approach, parts: PartBounds | None) -> np.ndarray:
        """Approach speeds clipped to ``±v_max`` (each part's with ``parts``)."""
        w = np.asarray(human_approach, dtype=float)
        v = self.max_speed if parts is None else np.asarray(parts.max_speed, dtype=float)
        return np.clip(w, -v, v)

    def _hand_terms(self, w: np.ndarray, parts: PartBounds | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(Δ_h, w₁)`` of the module docstring for hand approach speeds ``w`` [m/s]: the shield's own bound.

        :func:`shields.safe_set.part_worst_approach`, what the sampled rows assume, so the
        standoff cannot drift from the shield it predicts; with ``parts``, each part's bounds and
        start (``PartBounds.speed_bound``), broadcast along the last axis of ``w``.
        """
        shape = np.shape(w)
        flat = np.ascontiguousarray(w, dtype=float).reshape(-1)
        if parts is None:  # the hand bounds for every part, each starting at its approach speed
            parts = PartBounds(np.asarray(self.max_speed, dtype=float), np.asarray(self.max_acceleration, dtype=float),
                               np.asarray(-np.inf))
        a, v, floor = (np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), shape)).reshape(-1)
                       for x in (parts.max_acceleration, parts.max_speed, parts.speed_bound))
        travel, final = worst_approach(flat, a, v, floor, float(self.control_dt))
        return travel.reshape(shape), final.reshape(shape)

    def approach_speed(self, distance: np.ndarray | float, human_approach: np.ndarray | float = 0.0,
                       parts: PartBounds | None = None) -> np.ndarray:
        """``s_max(d, w)`` [m/s]: the fastest robot approach the shield accepts at surface distance ``d`` [m].

        The largest ``s ≥ 0`` with ``d_s(w, s) ≤ d`` (:meth:`distance`), 0 where even an arm at
        rest is inside the standoff; ``inf`` with the paper's continuous-time set (its standoff
        does not depend on the approach speed). ``parts``: as in :meth:`distance`.
        """
        d = np.asarray(distance, dtype=float)
        w = self._clipped(human_approach, parts)
        if not self.sampled:
            return np.where(d >= np.sqrt(self.D), np.inf, 0.0) + 0.0 * w
        dt = self.control_dt
        travel, w1 = self._hand_terms(w, parts)
        y = d - travel  # what is left for s t_c + √(D + η t_c + k_φ (s + w₁))
        c = y * y - self.D - self.eta * dt - self.k_phi * w1
        # (y − s t_c)² = D + η t_c + k_φ (s + w₁), the root with y − s t_c ≥ 0: t_c² s² − (2 y t_c + k_φ) s + c = 0.
        b = 2.0 * y * dt + self.k_phi
        disc = np.maximum(b * b - 4.0 * dt * dt * c, 0.0)
        s = 2.0 * c / (b + np.sqrt(disc))  # the smaller root, written without cancellation
        return np.where((d > 0) & (y > 0) & (c > 0), s, 0.0)

    def approach_envelope(self, distance: np.ndarray, human_approach: np.ndarray, ts: float,
                          parts: PartBounds | None = None) -> np.ndarray:
        """Closest robot-induced distances [m] a plan sampled every ``ts`` may reach without the shield acting.

        Args:
            distance: ``(h, …)`` surface distance of the *current* pose to each part's predicted
                position at steps ``1…h`` (what the distance would be if the arm stayed put).
            human_approach: ``(h, …)`` the parts' predicted approach speeds [m/s].
            ts: plan sampling time [s].
            parts: as in :meth:`distance`.

        Returns:
            ``(h, …)``: ``distance`` minus the most the arm can have closed in by each step when
            it always approaches at :meth:`approach_speed` (integrated over control periods).
        """
        d = np.asarray(distance, dtype=float)
        w = np.asarray(human_approach, dtype=float)
        sub = max(int(round(ts / self.control_dt)), 1)
        closed = np.zeros(d.shape[1:])
        out = np.empty_like(d)
        for q in range(d.shape[0]):
            for _ in range(sub):
                closed = closed + (ts / sub) * self.approach_speed(np.maximum(d[q] - closed, 0.0), w[q], parts)
            out[q] = d[q] - closed
        return out
