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
from shields._jit import kernel


@kernel
def _upper_bound(q: float, dq: float, q_max: float, u_bar: float, dt: float) -> float:
    """Largest ``u`` satisfying conditions 2–3 for the upper limit ``q_max`` (one joint)."""
    # 2. end-state viability in terms of the end velocity w = dq + u dt:
    #    w dt/2 + w|w|/(2ū) ≤ r := q_max − q − dq dt/2 (left side increasing in w).
    r = q_max - q - 0.5 * dq * dt
    half = 0.5 * dt
    if r >= 0.0:
        w = u_bar * (-half + np.sqrt(half * half + 2.0 * r / u_bar))
    else:
        w = u_bar * (half - np.sqrt(half * half - 2.0 * r / u_bar))
    u_b = (w - dq) / dt
    # 3. interior maximum for dq > 0 braking within the period: needs u ≤ −dq²/(2Δ) whenever
    #    the end-viable interval [−dq/dt, u_b] is empty, i.e. dq dt > 2Δ.
    gap = q_max - q
    if dq > 0.0 and dq * dt > 2.0 * gap:
        return min(u_b, -(dq * dq) / (2.0 * max(gap, 1e-12)))
    return u_b


@kernel
def _interval(q, dq, lower, upper, velocity, u_bar, dt):  # pragma: no cover - compiled
    n = q.shape[0]
    lo, hi = np.empty(n), np.empty(n)
    for i in range(n):
        # The lower limit is the upper limit of the mirrored joint.
        hi_pos = _upper_bound(q[i], dq[i], upper[i], u_bar[i], dt)
        lo_pos = -_upper_bound(-q[i], -dq[i], -lower[i], u_bar[i], dt)
        h = min(min(u_bar[i], hi_pos), (velocity[i] - dq[i]) / dt)
        l_ = max(max(-u_bar[i], lo_pos), (-velocity[i] - dq[i]) / dt)
        if l_ > h:
            # Non-viable (beyond a limit, too fast to stop in time, or on the viability boundary
            # up to round-off): the bound on the side the joint moves toward wins — position and
            # velocity — braked as hard as Ω allows.
            brake = min(max(h if dq[i] > 0.0 else l_, -u_bar[i]), u_bar[i])
            l_ = h = brake
        lo[i], hi[i] = l_, h
    return lo, hi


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
        ``(lo, hi)`` with ``lo ≤ hi``; where the constraints conflict (non-viable state, e.g. a
        joint faster than its limit after a jolt, or the viability boundary up to round-off) both
        equal the bound — position and velocity — on the side the joint moves toward, clipped to
        Ω (hardest allowed braking).
    """
    return _interval(
        np.asarray(q, dtype=float), np.asarray(dq, dtype=float), limits.lower, limits.upper, limits.velocity,
        limits.acceleration, float(dt),
    )
