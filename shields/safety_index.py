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

All pairs are evaluated in one compiled loop (:mod:`shields._jit`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from rsis_gym.robot import Kinematics
from rsis_gym.state import HumanEstimate
from shields._jit import kernel

_RHO_FLOOR = 1e-9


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
    phi, d, d_dot, rho, normal, v_rel, approach, n_jacobian, n_drift = _pair_kernel(
        np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float), caps.radius[capsules],
        kin.support[capsules], kin.jacobians, kin.dq, np.ascontiguousarray(human.position, dtype=float),
        np.ascontiguousarray(human.velocity, dtype=float), np.asarray(human.radius + uncertainty, dtype=float),
        float(D), float(k_phi),
    )
    return SafetyIndex(phi, d, d_dot, rho, normal, v_rel, approach, n_jacobian, n_drift, cap, part)


@kernel
def _pair_kernel(a, b, cap_radius, support, JdJ, dq, hp, hv, hr, D, k_phi):  # pragma: no cover - compiled
    """All pairs in one compiled loop; the formulas of the module docstring, term by term.

    Per capsule ``c`` the twists ``J θ̇ = (v_O, ω)`` and ``J̇ θ̇ = (a_O, α)`` at the world origin
    (masked to the capsule's chain); per pair the closest axis point ``x``, ``n = (x − p_r)/ρ``,
    ``nᵀJ_x = nᵀJ_lin + (x × n)ᵀJ_ang``, ``ẋ = v_O + ω × x`` and
    ``nᵀH_x = n·a_O + α·(x × n) + ω·(ẋ × n)``.
    """
    C, H, nv = a.shape[0], hp.shape[0], dq.shape[0]
    P = C * H
    phi, d, d_dot, rho = np.empty(P), np.empty(P), np.empty(P), np.empty(P)
    normal, v_rel = np.empty((P, 3)), np.empty((P, 3))
    approach, n_drift = np.empty(P), np.empty(P)
    n_jac = np.empty((P, nv))
    tw = np.empty(12)
    x, n, pxn, vel = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for c in range(C):
        for r in range(12):
            acc = 0.0
            for j in range(nv):
                acc += JdJ[r, j] * support[c, j] * dq[j]
            tw[r] = acc  # 0-2 v_O, 3-5 ω, 6-8 a_O, 9-11 α
        ab0, ab1, ab2 = b[c, 0] - a[c, 0], b[c, 1] - a[c, 1], b[c, 2] - a[c, 2]
        ab2sum = max(ab0 * ab0 + ab1 * ab1 + ab2 * ab2, 1e-12)
        for h in range(H):
            i = c * H + h
            t = ((hp[h, 0] - a[c, 0]) * ab0 + (hp[h, 1] - a[c, 1]) * ab1 + (hp[h, 2] - a[c, 2]) * ab2) / ab2sum
            t = min(max(t, 0.0), 1.0)
            x[0], x[1], x[2] = a[c, 0] + t * ab0, a[c, 1] + t * ab1, a[c, 2] + t * ab2
            e0, e1, e2 = x[0] - hp[h, 0], x[1] - hp[h, 1], x[2] - hp[h, 2]
            r_ = max(np.sqrt(e0 * e0 + e1 * e1 + e2 * e2), _RHO_FLOOR)
            n[0], n[1], n[2] = e0 / r_, e1 / r_, e2 / r_
            pxn[0] = x[1] * n[2] - x[2] * n[1]
            pxn[1] = x[2] * n[0] - x[0] * n[2]
            pxn[2] = x[0] * n[1] - x[1] * n[0]
            for j in range(nv):
                acc = 0.0
                for k in range(3):
                    acc += n[k] * JdJ[k, j] + pxn[k] * JdJ[3 + k, j]
                n_jac[i, j] = acc * support[c, j]
            vel[0] = tw[0] + tw[4] * x[2] - tw[5] * x[1]
            vel[1] = tw[1] + tw[5] * x[0] - tw[3] * x[2]
            vel[2] = tw[2] + tw[3] * x[1] - tw[4] * x[0]
            # ω · (ẋ × n)
            w_vn = (tw[3] * (vel[1] * n[2] - vel[2] * n[1]) + tw[4] * (vel[2] * n[0] - vel[0] * n[2])
                    + tw[5] * (vel[0] * n[1] - vel[1] * n[0]))
            n_drift[i] = n[0] * tw[6] + n[1] * tw[7] + n[2] * tw[8] + pxn[0] * tw[9] + pxn[1] * tw[10] \
                + pxn[2] * tw[11] + w_vn
            dd = 0.0
            ap = 0.0
            for k in range(3):
                v_rel[i, k] = vel[k] - hv[h, k]
                normal[i, k] = n[k]
                dd += n[k] * v_rel[i, k]
                ap += n[k] * hv[h, k]
            dist = r_ - cap_radius[c] - hr[h]
            rho[i], d[i], d_dot[i], approach[i] = r_, dist, dd, ap
            phi[i] = D - dist * abs(dist) - k_phi * dd
    return phi, d, d_dot, rho, normal, v_rel, approach, n_jac, n_drift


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
