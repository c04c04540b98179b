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
        stop_creep: relative residual joint speed ``ρ`` the realised stop may keep (assumption A3:
            the world's tracking error, 2–8 % measured with a carried workpiece); the stop verifies
            one more period of creeping from ``ρ`` × the last braking period's speed (``[0, 1)``).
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
    stop_creep: float = 0.1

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
        if isinstance(params.stop_creep, bool) or not isinstance(params.stop_creep, (int, float)) or not (
                0.0 <= params.stop_creep < 1.0):
            raise ShieldConfigError(f"stop_creep must be a fraction in [0, 1), got {params.stop_creep!r}")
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
#: The certified stop (``stop=True``) alone keeps contact to a robot at standstill, so the index
#: is chosen for what it adds, the distance d_min and efficiency, not for a contact guarantee:
#: it passes the sampled feasibility condition of :func:`shields.check_feasibility`, kept d_min
#: in the paper's Fig. 10 scenario, and was as fast on the RSIS benchmark as the smaller
#: ``k_φ = 0.1`` while keeping the arm farther from the hand (``docs/permissive_shield.md`` has the
#: sweep and its commands). The standoff from a hand at rest is
#: ``a_max t_s²/2 + √(D + k_φ a_max t_s + η t_s)``: 0.24 m on PickPlace (0.52 m with the earlier
#: ``k_φ = 0.8``, ``D_offset = η = 0.1``, chosen when SSA was the only layer).
#: planar2link keeps ``k_φ = 0.35`` and the look-ahead rows (PPO on PlanarReach, ``docs/rl.md``).
DEFAULTS: dict[str, dict] = {
    "planar2link": dict(D_offset=0.1, k_phi=0.35, eta=0.1, lookahead=True),
    "lrmate200id7l": dict(D_offset=0.05, k_phi=0.15, eta=0.02),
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
