"""Shield parameters and the per-robot defaults (checked by :func:`shields.check_feasibility`)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from shields.exceptions import ShieldConfigError


@dataclass(frozen=True)
class ShieldParams:
    """Parameters of the safety index and the set of safe control (Section IV).

    Attributes:
        d_min: required surface distance robot–human in [m] (eq. 8).
        D: index constant in [m²]; ``D > d_min²``. ``None`` → ``(d_min + D_offset)²``.
        D_offset: used when ``D`` is ``None`` [m].
        k_phi: index gain ``k_φ`` in [s·m] (``> 0``).
        eta: margin ``η_R`` in [m²/s] (``> 0``): φ decreases at least this fast while positive.
        Q: weight of eq. (14), ``(nv,)`` diagonal or ``(nv, nv)``; ``None`` → identity.
        max_parts: human parts the QP rows are allocated for (fixed sparsity).
        discretization: ``"sampled"`` (default; the next-sample set of
            :func:`shields.safe_set.sampled_set_of_safe_control`, which keeps its promise on the
            sampled loop) or ``"paper"`` (eq. 12–13 evaluated at the samples with the φ ≥ 0 switch
            of eq. 13b, as the paper implements it; less conservative, no sampled guarantee).
        lookahead: with ``"sampled"``, a second row per pair evaluated at the closest points of
            the state the linearisation input reaches at the next sample (one more kinematics
            pass per step): the current closest point's extrapolation misses a capsule end that
            turns towards the hand within the period (``shields.core._sampled_constraint``).
        stop: the certified stop (:mod:`shields.stop`) vetoes every input whose braking
            trajectory it cannot verify. ``False`` leaves SSA alone (no standstill guarantee).
        stop_margin: clearance [m] the stop keeps between any capsule and any hand's reachable set.
        stop_substeps: samples per control period along the verified trajectory (``≥ 1``).
    """

    d_min: float = 0.1
    D: float | None = None
    D_offset: float = 0.1
    k_phi: float = 1.0
    eta: float = 0.1
    Q: np.ndarray | None = None
    max_parts: int = 2
    discretization: str = "sampled"
    lookahead: bool = False
    stop: bool = True
    stop_margin: float = 0.005
    stop_substeps: int = 2

    def resolved(self) -> ShieldParams:
        """These parameters with ``D`` filled in and validated."""
        for name in ("d_min", "k_phi", "eta", "D_offset") + (() if self.D is None else ("D",)):
            _positive(name, getattr(self, name))
        D = (self.d_min + self.D_offset) ** 2 if self.D is None else float(self.D)
        params = replace(self, D=D)
        if not D > params.d_min**2:
            raise ShieldConfigError(f"D must exceed d_min² = {params.d_min**2:.4g} m², got D = {D!r}")
        if params.discretization not in ("sampled", "paper"):
            raise ShieldConfigError(f"discretization must be 'sampled' or 'paper', got {params.discretization!r}")
        for name in ("lookahead", "stop"):
            if not isinstance(getattr(params, name), (bool, np.bool_)):
                raise ShieldConfigError(f"{name} must be True or False, got {getattr(params, name)!r}")
        if not (isinstance(params.stop_margin, (int, float)) and np.isfinite(params.stop_margin)
                and params.stop_margin >= 0) or isinstance(params.stop_margin, bool):
            raise ShieldConfigError(f"stop_margin must be a finite distance ≥ 0 in metres, got {params.stop_margin!r}")
        if isinstance(params.stop_substeps, bool) or not isinstance(params.stop_substeps, (int, np.integer)) or (
                params.stop_substeps < 1):
            raise ShieldConfigError(f"stop_substeps must be an integer ≥ 1, got {params.stop_substeps!r}")
        if int(params.max_parts) < 1:
            raise ShieldConfigError(f"max_parts must be ≥ 1, got {params.max_parts!r}")
        return params


def _positive(name: str, value) -> None:
    """A positive finite real number (not a bool or a string), else :class:`ShieldConfigError`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) or not (
            np.isfinite(value) and value > 0):
        raise ShieldConfigError(f"{name} must be a positive finite number, got {value!r}")


#: Per-robot defaults; ``d_min`` is normally taken from the env (``env.unwrapped.d_min``).
#: Chosen with ``scripts/feasibility_sweep.py`` (moving states of :func:`shields.check_feasibility`,
#: 6000 draws per setting, t_s = 0.05 s, full joint speeds; "paired": on the draws every setting
#: accepts) over D_offset ∈ {0.05 … 0.2}, k_φ ∈ {0.3 … 1.2}, η ∈ {0.05, 0.1}, as the least
#: conservative setting (standoff from a resting hand ``√(D + k_φ a_max t_s + η t_s)``) whose
#: fraction of moving states without a safe input is near the minimum. D_offset and η stay 0.1:
#: 0.05 moves the fractions by ≤ 1 point, and would shrink the gap ``D − d_min²`` (which covers
#: what the sampled rows neglect) or halve the margin η the closed-loop tests ran with.
#: planar2link (PlanarReach bounds): ``k_φ = 0.35`` kept. The sweep favours 0.5 for SSA alone;
#: against 0.35: no safe input in
#: 27.7 % of the moving states instead of 29.9 % (paired 17.2 % vs 22.6 %; among states whose
#: closest point can out-accelerate the hand, 7.3 % vs 12.9 %), rest-state margin
#: ``min_Ω φ̇ + η`` −0.51 instead of −0.10 m²/s, for a standoff of 0.38 m instead of 0.34 m
#: (k_φ 0.6: 27.2 %, 0.41 m; the fraction rises again above 0.7). Closed loop
#: (``scripts/stress_shield.py`` rollouts, random policy, ``approach`` human, seeds 0–59): 125
#: steps with d < d_min and 74 steps in contact instead of 219 and 90 (k_φ 0.6: 82, 29); with the
#: ``waypoints`` human no contact either way. Under 0.35 a PPO policy succeeded in 0.82 of PlanarReach
#: seeds 1000–1049 and in 0.80 under the earlier (D_offset, k_φ) = (0.2, 0.7), standoff 0.49 m (paper's
#: elbow range). With the certified stop no contact depends on k_φ any more, and 0.5 would add 4 cm of
#: standoff to a reach that ends at the hand, so 0.35 stays. ``lookahead``: the arm's links turn fast
#: (both joints at 3 rad/s); PPO on
#: PlanarReach touched the hand in 1 of 7981 training episodes without it (seed 2), 0 with it
#: (seeds 0–2).
#: lrmate200id7l: unchanged. Over k_φ ∈ [0.6, 1.2] the moving fractions hardly move (NeutralHold
#: 75–78 %, paired 72–73 %; PickPlace 72–75 %, paired 67–70 %): they are set by the upper arm near
#: the shoulder, whose guarded points cannot out-accelerate a hand (``a_max`` 6 m/s²) whatever the
#: parameters, and by the drift of a fast arm; below k_φ 0.6 the rest-state condition fails or
#: holds by < 0.13 m²/s. The
#: less conservative 0.6/0.7 gave d < d_min in closed loop (NeutralHold, ``approach`` human, 60
#: seeds: 25/52 steps, 0/2 in contact; none under 0.8). ``lookahead=False``: with it,
#: ``scripts/bench_shield.py`` measured build + solve 103 µs (59 without) and shielded/unshielded
#: env steps 0.58 (0.70), over its targets.
DEFAULTS: dict[str, dict] = {
    "planar2link": dict(D_offset=0.1, k_phi=0.35, eta=0.1, lookahead=True),
    "lrmate200id7l": dict(D_offset=0.1, k_phi=0.8, eta=0.1),
}


def default_params(robot_name: str, **overrides) -> ShieldParams:
    """Defaults for a shipped robot, with keyword overrides (unknown robots get the generic ones)."""
    unknown = set(overrides) - set(ShieldParams.__dataclass_fields__)
    if unknown:
        raise ShieldConfigError(
            f"unknown shield parameter(s) {sorted(unknown)}; expected {sorted(ShieldParams.__dataclass_fields__)}"
        )
    base = dict(DEFAULTS.get(robot_name, {}))
    base.update({k: v for k, v in overrides.items() if v is not None or k == "D"})
    return ShieldParams(**base).resolved()
