"""Safety index φ of every robot-capsule / human-part pair (paper Section IV-D).

For a pair with closest point ``c`` on the capsule axis and human-part centre ``p_r``:

* relative vectors ``d⃗ = c − p_r``, ``v = ċ − ṗ_r`` and the centre-line distance ``ρ = ‖d⃗‖``;
* the **surface distance** ``d = ρ − r_capsule − r_part − σ`` in [m], with ``σ`` the estimate's
  uncertainty radius (``HumanEstimate.uncertainty``). The requirement of eq. (8) is
  ``d ≥ d_min``; ``d_min`` is *not* subtracted from ``d`` and therefore ``D > d_min²`` is needed;
* ``ḋ = nᵀv`` with ``n = d⃗/ρ`` (radii are constant, so ``ḋ`` and ``d̈`` are the paper's);
* ``φ = D − d|d| − k_φ ḋ``. For ``d ≥ 0`` this is exactly the paper's ``D − d² − k_φ ḋ``;
  writing ``d|d|`` keeps φ decreasing in ``d`` if a pair already overlaps, so the shield then
  still pushes the parts apart instead of holding them together.

Why ``φ ≤ ε`` everywhere implies ``d ≥ d_min`` when ``ε < D − d_min²``: at ``d = d_min``,
``k_φ ḋ = D − d_min² − φ ≥ D − d_min² − ε > 0``, so ``d`` cannot cross ``d_min`` downwards.

All pairs are evaluated in one compiled loop (:mod:`shields._jit`) on the capsule–sphere geometry
the planner's collision rows share (:mod:`shields._capsule_pairs`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from rsis_gym.robot import Kinematics
from rsis_gym.state import HumanEstimate
from shields._capsule_pairs import DISTANCE_FLOOR, capsule_sphere, normal_jacobian
from shields._jit import kernel


class SafetyIndex(NamedTuple):
    """φ and the kinematic pieces of ``φ̇`` for ``P`` pairs (capsule-major order).

    Attributes:
        phi: ``(P,)`` safety index ``φ = D − d|d| − k_φ ḋ`` in [m²].
        d: ``(P,)`` surface distance in [m].
        d_dot: ``(P,)`` ``ḋ`` in [m/s].
        rho: ``(P,)`` centre-line distance ``‖c − p_r‖`` in [m].
        normal: ``(P, 3)`` unit vector ``n = (c − p_r)/ρ``.
        v_rel: ``(P, 3)`` relative velocity ``v = ċ − ṗ_r`` in [m/s].
        approach: ``(P,)`` the human part's speed toward the robot point, ``nᵀṗ_r`` in [m/s]
            (so ``ḋ = nᵀċ − nᵀṗ_r``).
        n_jacobian: ``(P, nv)`` ``nᵀJ_c`` of the closest robot point (the paper's ``dᵀJ_c/d``).
        n_drift: ``(P,)`` ``nᵀH_c`` with ``H_c = J̇_c θ̇`` in [m/s²].
        capsule: ``(P,)`` capsule index of each pair.
        part: ``(P,)`` human-part index of each pair.
    """

    phi: np.ndarray
    d: np.ndarray
    d_dot: np.ndarray
    rho: np.ndarray
    normal: np.ndarray
    v_rel: np.ndarray
    approach: np.ndarray
    n_jacobian: np.ndarray
    n_drift: np.ndarray
    capsule: np.ndarray
    part: np.ndarray


def safety_index(
    kin: Kinematics, capsules: np.ndarray, human: HumanEstimate, D: float, k_phi: float,
    segments: tuple[np.ndarray, np.ndarray] | None = None,
) -> SafetyIndex:
    """Evaluate φ for every pair ``capsules × human parts`` (Section IV-D).

    Args:
        kin: robot kinematics at the current ``(θ, θ̇)``.
        capsules: ``(C,)`` indices of the capsules to guard (the moving ones).
        human: perceived human parts (spheres).
        D: the index constant ``D`` in [m²] (``D > d_min²``).
        k_phi: the index gain ``k_φ`` in [s·m].
        segments: optional axis end points ``(a, b)``, each ``(C, 3)``, replacing the capsules'
            (e.g. clipped to the part hands can reach, :mod:`shields.keep_out`).

    Returns:
        The :class:`SafetyIndex` of the ``C·H`` pairs, capsule-major.
    """
    caps = kin.capsules
    n_parts = len(human.radius)
    cap, part = pairs(capsules, n_parts)
    if segments is None:
        a, b = caps.a[capsules], caps.b[capsules]
    else:
        a, b = segments
    uncertainty = human.uncertainty if len(human.uncertainty) == n_parts else 0.0
    terms = pair_kernel(
        np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float), caps.radius[capsules],
        kin.support[capsules], kin.jacobians, kin.dq, np.ascontiguousarray(human.position, dtype=float),
        np.ascontiguousarray(human.velocity, dtype=float), np.asarray(human.radius + uncertainty, dtype=float),
        float(D), float(k_phi),
    )
    return SafetyIndex._make((*terms, cap, part))


class PairTerms(NamedTuple):
    """What :func:`pair_kernel` computes per pair: the fields of :class:`SafetyIndex` up to ``n_drift``.

    A named tuple so compiled callers read fields by name (free inside numba); see
    :class:`SafetyIndex` for their meaning.
    """

    phi: np.ndarray
    d: np.ndarray
    d_dot: np.ndarray
    rho: np.ndarray
    normal: np.ndarray
    v_rel: np.ndarray
    approach: np.ndarray
    n_jacobian: np.ndarray
    n_drift: np.ndarray


@kernel
def pair_kernel(a, b, cap_radius, support, jacobians, dq, part_position, part_velocity, part_radius, D,
                k_phi):  # pragma: no cover - compiled
    """All pairs in one compiled loop; the formulas of the module docstring, term by term.

    Per capsule ``c`` the twists ``J θ̇ = (v_O, ω)`` and ``J̇ θ̇ = (a_O, α)`` at the world origin
    (masked to the capsule's chain; ``jacobians`` is :attr:`rsis_gym.robot.Kinematics.jacobians`,
    ``J`` stacked on ``J̇``); per pair the closest axis point ``x``, ``n`` and ``nᵀJ_x``
    (:mod:`shields._capsule_pairs`), ``ẋ = v_O + ω × x`` and
    ``nᵀH_x = n·a_O + α·(x × n) + ω·(ẋ × n)``.

    Returns:
        :class:`PairTerms` of the ``C·H`` pairs, capsule-major.
    """
    C, H, nv = a.shape[0], part_position.shape[0], dq.shape[0]
    P = C * H
    phi, d, d_dot, rho = np.empty(P), np.empty(P), np.empty(P), np.empty(P)
    normal, v_rel = np.empty((P, 3)), np.empty((P, 3))
    approach, n_drift = np.empty(P), np.empty(P)
    n_jac = np.empty((P, nv))
    tw = np.empty(12)
    for c in range(C):
        _chain_twists(jacobians, support[c], dq, tw)
        u0, u1, u2 = b[c, 0] - a[c, 0], b[c, 1] - a[c, 1], b[c, 2] - a[c, 2]
        for h in range(H):
            i = c * H + h
            hp0, hp1, hp2 = part_position[h, 0], part_position[h, 1], part_position[h, 2]
            dist, x0, x1, x2, n0, n1, n2 = capsule_sphere(a[c, 0], a[c, 1], a[c, 2], u0, u1, u2, hp0, hp1, hp2)
            r_ = max(dist, DISTANCE_FLOOR)
            l0, l1, l2 = normal_jacobian(jacobians, support[c], x0, x1, x2, n0, n1, n2, n_jac[i])
            vel0 = tw[0] + tw[4] * x2 - tw[5] * x1
            vel1 = tw[1] + tw[5] * x0 - tw[3] * x2
            vel2 = tw[2] + tw[3] * x1 - tw[4] * x0
            # ω · (ẋ × n)
            w_vn = (tw[3] * (vel1 * n2 - vel2 * n1) + tw[4] * (vel2 * n0 - vel0 * n2)
                    + tw[5] * (vel0 * n1 - vel1 * n0))
            n_drift[i] = n0 * tw[6] + n1 * tw[7] + n2 * tw[8] + l0 * tw[9] + l1 * tw[10] + l2 * tw[11] + w_vn
            hv0, hv1, hv2 = part_velocity[h, 0], part_velocity[h, 1], part_velocity[h, 2]
            v_rel[i, 0], v_rel[i, 1], v_rel[i, 2] = vel0 - hv0, vel1 - hv1, vel2 - hv2
            normal[i, 0], normal[i, 1], normal[i, 2] = n0, n1, n2
            dd = n0 * v_rel[i, 0] + n1 * v_rel[i, 1] + n2 * v_rel[i, 2]
            dist = r_ - cap_radius[c] - part_radius[h]
            rho[i], d[i], d_dot[i], approach[i] = r_, dist, dd, n0 * hv0 + n1 * hv1 + n2 * hv2
            phi[i] = D - dist * abs(dist) - k_phi * dd
    return PairTerms(phi, d, d_dot, rho, normal, v_rel, approach, n_jac, n_drift)


@kernel
def _chain_twists(jacobians, support, dq, tw):  # pragma: no cover - compiled
    """``tw = [v_O, ω, a_O, α]``: ``J θ̇`` and ``J̇ θ̇`` at the world origin over the dofs ``support`` marks."""
    for r in range(12):
        acc = 0.0
        for j in range(dq.shape[0]):
            acc += jacobians[r, j] * support[j] * dq[j]
        tw[r] = acc


@functools.lru_cache(maxsize=64)
def _pairs(capsules: tuple[int, ...], n_parts: int) -> tuple[np.ndarray, np.ndarray]:
    cap = np.repeat(np.array(capsules, dtype=int), n_parts)
    part = np.tile(np.arange(n_parts), len(capsules))
    cap.setflags(write=False)
    part.setflags(write=False)
    return cap, part


def pairs(capsules: np.ndarray, n_parts: int) -> tuple[np.ndarray, np.ndarray]:
    """Capsule and part index of every pair, capsule-major (cached)."""
    return _pairs(tuple(int(c) for c in capsules), int(n_parts))
