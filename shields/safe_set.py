"""Set of safe control ``U_S = {u : L u ≤ S}`` (paper eq. 12–13, Section IV-D).

Continuous time (the paper). With ``a = c̈ − p̈_r = J_c u + H_c − p̈_r``,

    φ̇ = −2|d| ḋ − k_φ d̈,   d̈ = nᵀa + (vᵀv − ḋ²)/ρ,

so ``φ̇ ≤ −η_R`` ⇔ ``L u ≤ S`` with

    L = −k_φ nᵀ J_c,
    S = −η_R + 2|d|ḋ + k_φ (nᵀH_c − nᵀp̈_r + (vᵀv − (nᵀv)²)/ρ).

The worst case over the human bound ``‖p̈_r‖ ≤ a_max`` is ``−nᵀp̈_r = −a_max``. The paper's
switch (13b) keeps the row only where ``φ ≥ 0`` (``S = ∞`` otherwise):
:func:`set_of_safe_control`.

Sampled time (what the env runs: ``u`` held for ``t_s = control_dt``). The switch ``φ ≥ 0``
oscillates and lets φ cross 0 between samples. :func:`sampled_set_of_safe_control` instead
constrains the *next sample* φ_{k+1}, predicted along the pair's normal ``n`` over the period
with the robot point's acceleration held, ``β(u) = nᵀ(J_c u + H_c)``, and the human part doing
its worst within its bounds: approaching along ``n`` at full acceleration ``a_max`` until its
approach speed ``w = nᵀṗ_r`` reaches ``v_max``. With ``Δ_h`` the part's approach displacement
over the period and ``w₁`` its final approach speed (:func:`human_worst_approach`),

    d₁(β) = d + ṙ t_s + ½ β t_s² − Δ_h,   ḋ₁(β) = ṙ + β t_s − w₁,   (ṙ = nᵀċ = ḋ + w)
    φ₁(β) = D − d₁|d₁| − k_φ ḋ₁,

and the row requires φ₁ ≤ −η_R t_s: the next sample lies inside the safe set with the margin
η_R t_s (the sampled counterpart of φ̇ ≤ −η_R). From φ_k ≤ 0 that keeps the index ≤ 0; from
φ_k > 0 (the human broke the assumptions, or a fallback step) it demands the whole way back at
once — a mere decrease of η_R t_s per period, the literal discretisation, would let a fast hand
close in while φ stays positive — and when that is infeasible the fallback minimises the
predicted overshoot. Since d₁ is affine in β, φ₁ is *concave* in β (for d₁ ≥ 0), so its
tangent at β₀ = β(u_lin) is an upper bound everywhere:

    φ₁(β) ≤ φ₁(β₀) + φ₁'(β₀)(β − β₀),   φ₁'(β) = −(|d₁| t_s² + k_φ t_s).

The row ``φ₁(β₀) + φ₁'(β₀) nᵀJ_c (u − u_lin) ≤ −η_R t_s`` is therefore linear in
``u`` and sufficient for the predicted condition, for any linearisation point (``u_lin`` is the
clipped reference, which makes it tight where it matters). Its slope is the paper's
``L = −k_φ nᵀJ_c`` scaled by ``t_s(1 + |d₁| t_s / k_φ)``: the continuous-time SSA is the limit
``t_s → 0``. Far from the human (φ_k ≪ 0) the row is slack and never binds, so the QP keeps
one row per pair (fixed sparsity) without a switch. What the prediction neglects — the change
of ``β`` as the arm moves during one period, and the curvature of ``d`` (``(vᵀv − ḋ²)/ρ ≥ 0``,
which only helps) — is second order in ``t_s`` and covered by the gap ``D − d_min²``; the
closed-loop tests check the promise on the real (MuJoCo) sampled system.

A predictor's uncertainty set (eq. 13 takes the worst case over ``ẋ_H ∈ Γ̇_H``, "obtained by
estimating the mean squared error in the learning model"): a ball ``‖ṗ_r,k+1 − v̂‖ ≤ r`` per
part for the velocity at the next sample caps the part's approach speed at the end of the
period by ``w_cap = nᵀv̂ + r``, and, with the acceleration bound, at every ``τ`` of the period
by ``w_cap + a_max (t_s − τ)``. The worst approach profile is then
``min(w + a_max τ, v_max, w_cap + a_max (t_s − τ))``, whose integral is ``Δ_h`` and whose end
value is ``w₁`` (:func:`human_worst_approach`). Without a predictor ``w_cap = ∞`` and this is
the bounds' worst case above; with one, the rows are only as conservative as the prediction is
uncertain — and only as safe as the ball is right.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shields._jit import kernel
from shields.safety_index import SafetyIndex


class Constraint(NamedTuple):
    """Linear inequality ``G u ≤ h`` (mink's ``Constraint``): ``G`` is ``(m, nv)``, ``h`` ``(m,)``."""

    G: np.ndarray
    h: np.ndarray


def safe_direction(index: SafetyIndex, k_phi: float) -> np.ndarray:
    """``L = −k_φ nᵀ J_c`` for every pair, shape ``(P, nv)`` (eq. 13a)."""
    return -k_phi * index.n_jacobian


def _s_without_margin(index: SafetyIndex, k_phi: float, max_acceleration: float) -> np.ndarray:
    """``2|d|ḋ + k_φ (nᵀH_c − a_max)`` (S of eq. 13b without η_R and without curvature)."""
    return 2.0 * np.abs(index.d) * index.d_dot + k_phi * (index.n_drift - max_acceleration)


def curvature(index: SafetyIndex) -> np.ndarray:
    """``(vᵀv − ḋ²)/ρ ≥ 0`` in [m/s²], the centripetal part of ``d̈``."""
    vv = np.einsum("pi,pi->p", index.v_rel, index.v_rel)
    return np.maximum(vv - index.d_dot**2, 0.0) / index.rho


def set_of_safe_control(
    index: SafetyIndex, k_phi: float, eta: float, max_acceleration: float, switch: bool = True
) -> Constraint:
    """Continuous-time ``U_S`` of eq. (12)–(13) with the worst case ``‖p̈_r‖ ≤ a_max``.

    Args:
        index: safety indices of the pairs.
        k_phi: ``k_φ`` in [s·m].
        eta: ``η_R`` in [m²/s].
        max_acceleration: human bound ``a_max`` in [m/s²].
        switch: apply (13b): rows with ``φ < 0`` get ``S = +∞``.

    Returns:
        ``Constraint(L, S)``.
    """
    S = -eta + _s_without_margin(index, k_phi, max_acceleration) + k_phi * curvature(index)
    if switch:
        S = np.where(index.phi >= 0.0, S, np.inf)
    return Constraint(safe_direction(index, k_phi), S)


@kernel
def human_worst_approach(w: float, a_max: float, v_max: float, dt: float,
                         w_cap: float = np.inf) -> tuple[float, float]:
    """Largest approach displacement ``Δ_h`` and final approach speed ``w₁`` over one period.

    The part approaches the robot at most as fast as ``min(w + a_max τ, v_max, w_cap + a_max
    (dt − τ))`` at time ``τ`` of the period: accelerating from the approach speed ``w`` at
    ``a_max`` up to ``v_max``, and able to end the period at approach speed at most ``w_cap``
    (a predictor's uncertainty set; ``∞`` for none). ``v_max = ∞`` is allowed. The profile is the
    minimum of three lines, so the trapezoid rule over its kinks integrates it exactly.
    """
    w = min(w, v_max)
    w_cap = max(w_cap, w - a_max * dt)  # no prediction can demand more than braking at a_max
    # The kinks inside (0, dt), sorted by compare-and-swap: no array per call (this runs per pair).
    t1, t2, t3 = (v_max - w) / a_max, (w_cap + a_max * dt - w) / (2.0 * a_max), (w_cap + a_max * dt - v_max) / a_max
    k1 = t1 if 0.0 < t1 < dt else dt  # False for nan/inf (unbounded speed or no prediction): dt adds nothing
    k2 = t2 if 0.0 < t2 < dt else dt
    k3 = t3 if 0.0 < t3 < dt else dt
    if k1 > k2:
        k1, k2 = k2, k1
    if k2 > k3:
        k2, k3 = k3, k2
    if k1 > k2:
        k1, k2 = k2, k1
    travel, prev, last = 0.0, min(w, v_max, w_cap + a_max * dt), 0.0
    for t in (k1, k2, k3, dt):
        value = min(w + a_max * t, v_max, w_cap + a_max * (dt - t))
        travel += 0.5 * (prev + value) * (t - last)
        prev, last = value, t
    return travel, prev


@kernel
def part_worst_approach(w: float, speed_bound: float, a_max: float, v_max: float, dt: float,
                        w_cap: float = np.inf) -> tuple[float, float]:
    """:func:`human_worst_approach` of a part with approach speed ``w`` and speed bound ``speed_bound``.

    A part with a speed profile (``HumanEstimate.speed_bound``: ``a_max`` bounds the growth of
    its speed bound, not its acceleration) may approach at up to that bound from now on, so its
    worst case starts there; ``speed_bound = −inf`` (a part with an acceleration bound, the
    hands) starts at ``w``. The one rule for the shield's rows and the planner's standoff.
    """
    return human_worst_approach(max(w, speed_bound), a_max, v_max, dt, w_cap)


def sampled_set_of_safe_control(
    index: SafetyIndex,
    k_phi: float,
    eta: float,
    max_acceleration: float | np.ndarray,
    dt: float,
    D: float,
    u_lin: np.ndarray,
    max_speed: float | np.ndarray = np.inf,
    approach_cap: np.ndarray | None = None,
) -> Constraint:
    """Sampled-time ``U_S``: one always-present row per pair bounding the next-sample φ (module doc).

    Args:
        index: safety indices of the pairs at the current sample.
        k_phi: ``k_φ`` in [s·m].
        eta: ``η_R`` in [m²/s].
        max_acceleration: human bound ``a_max`` in [m/s²]: one for every part, or ``(P,)`` per
            pair (the bound of the pair's part: an articulated body's parts have their own).
        dt: control period ``t_s`` in [s] over which ``u`` is held.
        D: index constant ``D`` in [m²].
        u_lin: ``(nv,)`` linearisation input (e.g. the clipped reference) [rad/s²].
        max_speed: human bound ``v_max`` in [m/s], one or ``(P,)`` per pair.
        approach_cap: ``(P,)`` largest approach speed ``w_cap`` [m/s] of each pair's part at the
            next sample, from a predictor's uncertainty set (module doc); ``None``: no cap.

    Returns:
        ``Constraint(G, h)``: ``G u ≤ h`` implies ``φ₁ ≤ −η_R t_s`` under the model.
    """
    P = len(index.d)
    cap = np.full(P, np.inf) if approach_cap is None else np.asarray(approach_cap, dtype=float)
    a_max = np.ascontiguousarray(np.broadcast_to(np.asarray(max_acceleration, dtype=float), (P,)))
    v_max = np.ascontiguousarray(np.broadcast_to(np.asarray(max_speed, dtype=float), (P,)))
    G, h = _sampled_rows(
        index.n_jacobian, index.n_drift, index.d, index.d_dot, index.approach, np.full(P, -np.inf),
        np.asarray(u_lin, dtype=float), float(k_phi), float(eta), a_max, v_max, float(dt), float(D), cap, True,
    )
    return Constraint(G, h)


@kernel
def _sampled_rows(nJ, n_drift, d, d_dot, approach, speed_bound, u_lin, k_phi, eta, a_max, v_max, dt, D, cap,
                  extrapolate):  # pragma: no cover
    """The rows of :func:`sampled_set_of_safe_control`, pair by pair (formulas of the module doc).

    ``extrapolate``: the pairs are those of the current sample, and the robot's part of the
    next-sample distance and rate is extrapolated over the period (``ṙ t_s + β₀ t_s²/2``,
    ``β₀ t_s``). ``False``: the pairs already belong to the state ``u_lin`` reaches at the next
    sample (:func:`shields.core._sampled_constraint`); only the hands' worst-case approach is
    added. ``a_max``, ``v_max``, ``speed_bound``: ``(P,)`` the bounds of each pair's part
    (:func:`part_worst_approach`; ``speed_bound = −inf`` for a part with an acceleration bound).
    """
    P, nv = nJ.shape
    G = np.empty((P, nv))
    h = np.empty(P)
    for i in range(P):
        nJu = 0.0
        for j in range(nv):
            nJu += nJ[i, j] * u_lin[j]
        beta0 = nJu + n_drift[i]  # nᵀ(J_c u_lin + H_c)
        travel, w1 = part_worst_approach(approach[i], speed_bound[i], a_max[i], v_max[i], dt, cap[i])
        r_dot = d_dot[i] + approach[i]
        if extrapolate:
            d1 = d[i] + r_dot * dt + 0.5 * beta0 * dt * dt - travel
            phi1 = D - d1 * abs(d1) - k_phi * (r_dot + beta0 * dt - w1)
        else:
            d1 = d[i] - travel
            phi1 = D - d1 * abs(d1) - k_phi * (r_dot - w1)
        slope = -(abs(d1) * dt * dt + k_phi * dt)
        for j in range(nv):
            G[i, j] = slope * nJ[i, j]
        h[i] = -eta * dt - phi1 + slope * nJu
    return G, h
