"""Use the human keep-out zone: the parts of the robot no hand can come close to need no constraint.

The paper's safety argument for a fixed-base arm assumes "the human hand is not allowed to get
close to the robot base" (Section IV-D). The world enforces it as a vertical cylinder of radius
``R`` around the base axis that hand *centres* never enter (:class:`rsis_gym.HumanBounds`). A
capsule point at horizontal distance ``r`` from the axis is therefore at least
``R − r − r_capsule − r_hand − σ`` from any hand surface (σ: the estimate's uncertainty). Where
that is at least ``d_min + margin`` the point can never violate eq. (8), whatever anyone does:

* capsules lying entirely in that inner region are dropped (their rows would only demand motion
  the shoulder of an arm cannot make, e.g. a hand approaching fast toward the keep-out boundary);
* capsules that leave the region through one end are clipped to their outer part (the radial
  distance along a segment is convex, so the outer part is a single sub-segment).

``margin`` absorbs the robot's own motion during one control period. Capsules reaching above the
cylinder's height are kept whole.
"""

from __future__ import annotations

import math

import numpy as np


def clip_to_reachable(a: np.ndarray, b: np.ndarray, capsule_radius: np.ndarray, keep_out_radius: float,
                      keep_out_height: float, clearance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clip capsule axes ``[a, b]`` (n, 3) to the part a hand can come within ``clearance`` of.

    Args:
        a: capsule axis start points (world frame) [m], ``(n, 3)``.
        b: capsule axis end points [m], ``(n, 3)``.
        capsule_radius: (n,) capsule radii [m].
        keep_out_radius: radius ``R`` of the keep-out cylinder hand centres never enter [m].
        keep_out_height: top of the cylinder [m].
        clearance: ``d_min + r_hand + σ + margin`` [m].

    Returns:
        ``(a', b', reachable)``: clipped end points and a mask of capsules that need a row.
    """
    r_safe = keep_out_radius - capsule_radius - clearance  # points inside r_safe are unreachable
    ra = np.hypot(a[:, 0], a[:, 1])
    rb = np.hypot(b[:, 0], b[:, 1])
    low = np.maximum(a[:, 2], b[:, 2]) + capsule_radius <= keep_out_height  # entirely below the top
    in_a = (ra < r_safe) & low
    in_b = (rb < r_safe) & low
    reachable = ~(in_a & in_b)
    one = np.flatnonzero(in_a ^ in_b)
    if not len(one):
        return a, b, reachable
    a2, b2 = a.copy(), b.copy()
    for k in one.tolist():  # at most a few capsules: scalar arithmetic is cheapest
        # Crossing of |xy(t)| = r_safe with xy(t) = a_xy + t (b_xy − a_xy), t ∈ [0, 1]: the larger
        # root when a is inside (leaving), the smaller when b is inside (entering).
        ox, oy = a[k, 0], a[k, 1]
        dx, dy = b[k, 0] - ox, b[k, 1] - oy
        qa = dx * dx + dy * dy
        qb = 2.0 * (ox * dx + oy * dy)
        qc = ox * ox + oy * oy - r_safe[k] ** 2
        root = math.sqrt(max(qb * qb - 4.0 * qa * qc, 0.0))
        t = ((-qb + root) if in_a[k] else (-qb - root)) / max(2.0 * qa, 1e-12)
        cut = a[k] + min(max(t, 0.0), 1.0) * (b[k] - a[k])
        if in_a[k]:
            a2[k] = cut
        else:
            b2[k] = cut
    return a2, b2, reachable
