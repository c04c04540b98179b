"""Closest points, distances, normals and ``nᵀJ`` of robot capsules against human parts (compiled).

One home for the geometry both layers linearise: the shield's safety index
(:mod:`shields.safety_index`, Section IV-D) and the planner's collision rows
(:mod:`planners._kernels`, eq. 22c). A robot capsule is a segment ``[a, a + u]`` with a radius;
for a human part the kernels return the robot's witness point ``x`` on the segment, the
centre-line distance and the unit normal ``n`` pointing from the part to ``x``, and
:func:`normal_jacobian` turns ``(x, n)`` into the row ``nᵀJ_x = nᵀJ_lin + (x × n)ᵀJ_ang`` of a
world-origin joint Jacobian (Danskin: the witness point may be held fixed).

Pair kinds sit side by side: :func:`capsule_sphere` (a part as a sphere); a capsule–capsule
kernel (limbs as capsules) returns the same ``(distance, x, n)`` and reuses
:func:`normal_jacobian` unchanged. Everything is scalars in, scalars out (no array views in the
pair loops); compiled with :func:`shields._jit.kernel`.
"""

from __future__ import annotations

import math

from shields._jit import kernel

#: Shortest squared segment length [m²] (a point-like capsule) and smallest centre-line distance
#: [m] by which the normal is divided (a part centred on the axis: ``n`` is then not unit).
SEGMENT_FLOOR = 1e-12
DISTANCE_FLOOR = 1e-9


@kernel
def segment_parameter(a0, a1, a2, u0, u1, u2, p0, p1, p2):  # pragma: no cover - compiled
    """``t ∈ [0, 1]`` of the point ``a + t u`` of a segment closest to the point ``p``."""
    uu = max(u0 * u0 + u1 * u1 + u2 * u2, SEGMENT_FLOOR)
    t = ((p0 - a0) * u0 + (p1 - a1) * u1 + (p2 - a2) * u2) / uu
    return min(max(t, 0.0), 1.0)


@kernel
def capsule_sphere(a0, a1, a2, u0, u1, u2, p0, p1, p2):  # pragma: no cover - compiled
    """Witness point, distance and normal of the segment ``[a, a + u]`` against a sphere centre ``p``.

    Returns:
        ``(dist, x0, x1, x2, n0, n1, n2)``: the centre-line distance ``‖x − p‖`` [m] (radii not
        subtracted), the closest segment point ``x`` and ``n = (x − p) / max(dist, DISTANCE_FLOOR)``.
    """
    t = segment_parameter(a0, a1, a2, u0, u1, u2, p0, p1, p2)
    x0, x1, x2 = a0 + t * u0, a1 + t * u1, a2 + t * u2
    e0, e1, e2 = x0 - p0, x1 - p1, x2 - p2
    dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    rho = max(dist, DISTANCE_FLOOR)
    return dist, x0, x1, x2, e0 / rho, e1 / rho, e2 / rho


@kernel
def normal_jacobian(J, support, x0, x1, x2, n0, n1, n2, out):  # pragma: no cover - compiled
    """``out[j] = (nᵀJ_lin[:, j] + (x × n)ᵀJ_ang[:, j]) · support[j]``; returns the lever ``x × n``.

    Args:
        J: joint Jacobian at the world origin, rows 0–2 linear and 3–5 angular (further rows,
            such as the shield's ``J̇`` below them, are not read).
        support: ``(n,)`` 1 where a dof moves the capsule, else 0.
        x0: witness point ``x`` [m], x component (``x1``, ``x2``: y, z).
        x1: y component of ``x``.
        x2: z component of ``x``.
        n0: normal ``n``, x component (``n1``, ``n2``: y, z).
        n1: y component of ``n``.
        n2: z component of ``n``.
        out: ``(n,)`` the row, written in place.

    Returns:
        ``(l0, l1, l2) = x × n`` (what ``nᵀ`` of the angular terms of a twist or its derivative needs).
    """
    l0, l1, l2 = x1 * n2 - x2 * n1, x2 * n0 - x0 * n2, x0 * n1 - x1 * n0
    for j in range(out.shape[0]):
        # Summed per axis (linear and angular term together), the order the shield has always used.
        out[j] = ((n0 * J[0, j] + l0 * J[3, j]) + (n1 * J[1, j] + l1 * J[4, j]) + (n2 * J[2, j] + l2 * J[5, j])) \
            * support[j]
    return l0, l1, l2
