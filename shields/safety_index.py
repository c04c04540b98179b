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

Everything is one array expression over all pairs; no Python loop over pairs.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from rsis_gym.robot import Kinematics
from rsis_gym.state import HumanEstimate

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
    p = human.position[part]
    if segments is None:
        a = caps.a[cap]
        ab = caps.b[cap] - a
    else:
        seg = np.repeat(np.arange(len(capsules)), n_parts)
        a = segments[0][seg]
        ab = segments[1][seg] - a
    t = ((p - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-12)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    c = a + t[:, None] * ab  # closest point on the capsule axis (the paper's c)
    diff = c - p
    rho = np.maximum(np.sqrt((diff * diff).sum(axis=1)), _RHO_FLOOR)
    normal = diff / rho[:, None]
    uncertainty = human.uncertainty if len(human.uncertainty) == n_parts else np.zeros(n_parts)
    d = rho - (caps.radius[cap] + (human.radius + uncertainty)[part])
    n_jacobian, n_drift, velocity = kin.normal_terms(cap, c, normal)
    v_part = human.velocity[part]
    v_rel = velocity - v_part
    d_dot = (normal * v_rel).sum(axis=1)
    phi = D - d * np.abs(d) - k_phi * d_dot
    approach = (normal * v_part).sum(axis=1)
    return SafetyIndex(phi, d, d_dot, rho, normal, v_rel, approach, n_jacobian, n_drift, cap, part)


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
