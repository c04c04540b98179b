"""Joint position and velocity limits Γ as an interval on ``u`` (so ``x ∈ X_S ⇒ x_R ∈ Γ``).

The env holds ``u`` constant for ``t_s``, so each joint is an exact double integrator over the
period: ``θ(t) = θ + θ̇ t + ½ u t²``. A state is *viable* for the upper limit ``θ̄`` if braking at
``ū`` stops in time, ``θ + max(θ̇, 0)²/(2ū) ≤ θ̄``. For one joint, the set of ``u`` that

1. keeps ``|θ̇ + u t_s| ≤ θ̇̄`` (velocity limit; linear in ``t``, so the end point suffices),
2. keeps the end state viable, ``θ_{k+1} + θ̇_{k+1}|θ̇_{k+1}|/(2ū) ≤ θ̄`` (monotone in ``u``), and
3. keeps ``θ(t) ≤ θ̄`` *inside* the period — the only interior maximum is ``θ + θ̇²/(2|u|)`` when
   ``u < −θ̇/t_s < 0``,

is an interval ``u ≤ u_up`` computed in closed form below (and symmetrically ``u ≥ u_lo``).
Viability is thus invariant under the sampled closed loop, and ``θ(t) ∈ [θ_min, θ̄]`` for all
``t``, not only at samples. Where a state is not viable (it starts outside, or ``u`` must be
shared with a collision constraint that wins), the interval is empty; :func:`joint_limit_interval`
then returns the single hardest braking input toward safety (documented fallback).
"""

from __future__ import annotations

import numpy as np

from rsis_gym.robot import JointLimits

_MIRROR = np.array([[1.0], [-1.0]])  # rows: the joint, and the joint mirrored (lower limit as upper)


def _upper_bound(q, dq, q_max, u_bar, dt):
    """Largest ``u`` satisfying conditions 2–3 for the upper limit ``q_max`` (vectorised)."""
    # 2. end-state viability in terms of the end velocity w = dq + u dt:
    #    w dt/2 + w|w|/(2ū) ≤ r := q_max − q − dq dt/2 (left side increasing in w).
    r = q_max - q - 0.5 * dq * dt
    half = 0.5 * dt
    w_pos = u_bar * (-half + np.sqrt(half**2 + 2.0 * np.maximum(r, 0.0) / u_bar))
    w_neg = u_bar * (half - np.sqrt(half**2 + 2.0 * np.maximum(-r, 0.0) / u_bar))
    w = np.where(r >= 0.0, w_pos, w_neg)
    u_b = (w - dq) / dt
    # 3. interior maximum for dq > 0 braking within the period: needs u ≤ −dq²/(2Δ) whenever
    #    the end-viable interval [−dq/dt, u_b] is empty, i.e. dq dt > 2Δ.
    gap = q_max - q
    interior = (dq > 0.0) & (dq * dt > 2.0 * gap)
    u_int = -(dq**2) / (2.0 * np.maximum(gap, 1e-12))
    return np.where(interior, np.minimum(u_b, u_int), u_b)


def joint_limit_interval(
    q: np.ndarray, dq: np.ndarray, limits: JointLimits, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Interval ``[lo, hi]`` of ``u`` keeping Γ over the next period, intersected with Ω.

    Args:
        q: joint positions [rad], ``(nv,)``.
        dq: joint velocities [rad/s], ``(nv,)``.
        limits: Γ and Ω.
        dt: control period ``t_s`` [s].

    Returns:
        ``(lo, hi)`` with ``lo ≤ hi``; where the constraints conflict (non-viable state, or the
        viability boundary up to round-off) both equal the position-limit bound of the limit the
        joint moves toward, clipped to Ω (hardest allowed braking).
    """
    u_bar = limits.acceleration
    # Both limits in one pass: the lower limit is the upper limit of the mirrored joint.
    bounds = np.stack((limits.upper, -limits.lower))
    pos = _upper_bound(_MIRROR * q, _MIRROR * dq, bounds, u_bar, dt)
    hi_pos, lo_pos = pos[0], -pos[1]
    hi = np.minimum(np.minimum(u_bar, hi_pos), (limits.velocity - dq) / dt)
    lo = np.maximum(np.maximum(-u_bar, lo_pos), (-limits.velocity - dq) / dt)
    bad = lo > hi
    if np.any(bad):
        # Non-viable (or on the viability boundary up to round-off): the position limit the joint
        # moves toward wins, braked as hard as Ω allows.
        brake = np.clip(np.where(dq > 0.0, hi_pos, lo_pos), -u_bar, u_bar)
        lo = np.where(bad, brake, lo)
        hi = np.where(bad, brake, hi)
    return lo, hi

