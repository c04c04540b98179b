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
oscillates and, worse, lets φ cross 0 between samples. :func:`sampled_set_of_safe_control`
replaces it by one row per pair that is always present (fixed QP sparsity) and bounds φ over the
*whole* next period:

    φ(t) ≤ φ_k + t · φ̇⁺(u) + ½ t² M,    t ∈ [0, t_s],                            (★)

where ``φ̇⁺(u) = L u − S₀`` is an upper bound of φ̇ at the sample (worst human acceleration;
the curvature term ``(vᵀv − ḋ²)/ρ ≥ 0`` is dropped, which only makes it larger, and removes the
one term whose rate of change is unbounded near ``ρ → 0``) and ``M`` bounds the growth of
``φ̇⁺`` over the period from the human and robot bounds (``pair_margin_rate``). The row is

    L u ≤ S₀ + max(−φ_k / t_s, −η_R) − ½ t_s M,

i.e. "the bound (★) at ``t_s`` is ≤ max(0, φ_k − η_R t_s)". Because (★) is convex in ``t`` its
maximum over the period is at an end point, so

* if ``φ_k ≤ 0`` then ``φ(t) ≤ 0`` on the whole period (no inter-sample crossing);
* if ``φ_k > 0`` then φ decreases by ``η_R t_s`` per period until it is ≤ 0.

Far from the human (``φ_k ≪ 0``) the row is slack by ``−φ_k/t_s`` and never binds, so no switch
is needed. What ``M`` neglects (the robot's own jerk ``J̇_c u + Ḣ_c`` over one period) is
second-order in ``t_s`` and absorbed by the gap ``D − d_min²`` (see :mod:`shields.safety_index`:
any overshoot ``ε < D − d_min²`` still gives ``d ≥ d_min``); the closed-loop tests check it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shields.safety_index import SafetyIndex


class Constraint(NamedTuple):
    """Linear inequality ``G u ≤ h`` (mink's ``Constraint``): ``G`` is ``(m, nv)``, ``h`` ``(m,)``."""

    G: np.ndarray
    h: np.ndarray


def safe_direction(index: SafetyIndex, k_phi: float) -> np.ndarray:
    """``L = −k_φ nᵀ J_c`` for every pair, shape ``(P, nv)`` (eq. 13a)."""
    return -k_phi * np.einsum("pi,pij->pj", index.normal, index.jacobian)


def _s_without_margin(index: SafetyIndex, k_phi: float, max_acceleration: float) -> np.ndarray:
    """``2|d|ḋ + k_φ (nᵀH_c − a_max)`` (S of eq. 13b without η_R and without curvature)."""
    n_h = np.einsum("pi,pi->p", index.normal, index.drift)
    return 2.0 * np.abs(index.d) * index.d_dot + k_phi * (n_h - max_acceleration)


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


def robot_acceleration_bound(index: SafetyIndex, acceleration_limit: np.ndarray) -> np.ndarray:
    """``A_c = Σ_i ‖J_c e_i‖ ū_i + ‖H_c‖ ≥ ‖J_c u + H_c‖`` for every ``u ∈ Ω``, shape ``(P,)``."""
    col = np.linalg.norm(index.jacobian, axis=1)  # (P, nv): ‖J_c e_i‖, lever of joint i
    return col @ acceleration_limit + np.linalg.norm(index.drift, axis=1)


def robot_acceleration(index: SafetyIndex, u: np.ndarray) -> np.ndarray:
    """``‖c̈‖ = ‖J_c u + H_c‖`` of every pair's robot point for the input ``u``, shape ``(P,)``."""
    return np.linalg.norm(index.jacobian @ u + index.drift, axis=1)


def pair_margin_rate(
    index: SafetyIndex,
    k_phi: float,
    max_acceleration: float,
    dt: float,
    robot_accel: np.ndarray,
) -> np.ndarray:
    """``M`` of (★): a bound on ``d/dt φ̇⁺`` over one period, shape ``(P,)`` in [m²/s²].

    ``φ̇⁺ = −2|d|ḋ − k_φ (nᵀ a_c − a_max)`` with ``a_c = J_c u + H_c``. Its rate is
    ``−2 sgn(d) ḋ² − 2|d| d̈ − k_φ (ṅᵀ a_c + nᵀ ȧ_c)``. Over the period, with
    ``A_c = Σ_i ‖J_c e_i‖ ū_i + ‖H_c‖`` (robot point acceleration for any ``u ∈ Ω``),
    ``V = ‖v‖ + (A_c + a_max) t_s`` (relative speed) and
    ``ρ_lo = ρ − V t_s`` (closest centre distance):

    * ``−2|d| d̈ ≤ 2 (|d| + V t_s)(a_max + A_c)`` since ``d̈ ≥ −(a_max + A_c)`` (curvature ≥ 0);
    * ``|ṅᵀ a_c| ≤ (V / ρ_lo) A_c`` since ``‖ṅ‖ ≤ ‖v‖/ρ``;
    * ``−2 sgn(d) ḋ² ≤ 0`` for ``d ≥ 0`` (kept as ``2V²`` if the pair overlaps);
    * ``nᵀ ȧ_c`` (robot jerk) is neglected (see the module docstring).
    """
    a_c = robot_accel
    a_rel = a_c + max_acceleration
    V = np.linalg.norm(index.v_rel, axis=1) + a_rel * dt
    rho_lo = np.maximum(index.rho - V * dt, 0.25 * index.rho + 1e-3)
    M = 2.0 * (np.abs(index.d) + V * dt) * a_rel + k_phi * V / rho_lo * a_c
    return M + np.where(index.d < 0.0, 2.0 * V**2, 0.0)


def sampled_set_of_safe_control(
    index: SafetyIndex,
    k_phi: float,
    eta: float,
    max_acceleration: float,
    dt: float,
    robot_accel: np.ndarray,
) -> Constraint:
    """Sampled-time ``U_S``: one always-present row per pair keeping (★) below 0 over the period.

    Args:
        index: safety indices of the pairs.
        k_phi: ``k_φ`` in [s·m].
        eta: ``η_R`` in [m²/s].
        max_acceleration: human bound ``a_max`` in [m/s²].
        dt: control period ``t_s`` in [s] over which ``u`` is held.
        robot_accel: ``(P,)`` bound ``A_c ≥ ‖J_c u + H_c‖`` of the robot point acceleration
            [m/s²] valid for the ``u`` that will be applied.

    Returns:
        ``Constraint(L, S)`` with ``S = S₀ + max(−φ/t_s, −η_R) − ½ t_s M``.
    """
    M = pair_margin_rate(index, k_phi, max_acceleration, dt, robot_accel)
    S = (
        _s_without_margin(index, k_phi, max_acceleration)
        + np.maximum(-index.phi / dt, -eta)
        - 0.5 * dt * M
    )
    return Constraint(safe_direction(index, k_phi), S)
