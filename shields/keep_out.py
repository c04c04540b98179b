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

import numpy as np

from shields._jit import kernel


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
    return _clip(np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(capsule_radius, dtype=float),
                 float(keep_out_radius), float(keep_out_height), float(clearance))


@kernel
def _clip(a, b, capsule_radius, keep_out_radius, keep_out_height, clearance):  # pragma: no cover - compiled
    n = a.shape[0]
    a2, b2 = a.copy(), b.copy()
    reachable = np.ones(n, dtype=np.bool_)
    for k in range(n):
        r_safe = keep_out_radius - capsule_radius[k] - clearance  # points inside r_safe are unreachable
        low = max(a[k, 2], b[k, 2]) + capsule_radius[k] <= keep_out_height  # entirely below the top
        in_a = low and np.hypot(a[k, 0], a[k, 1]) < r_safe
        in_b = low and np.hypot(b[k, 0], b[k, 1]) < r_safe
        if in_a and in_b:
            reachable[k] = False
        elif in_a or in_b:
            # Crossing of |xy(t)| = r_safe with xy(t) = a_xy + t (b_xy − a_xy), t ∈ [0, 1]: the
            # larger root when a is inside (leaving), the smaller when b is inside (entering).
            ox, oy = a[k, 0], a[k, 1]
            dx, dy = b[k, 0] - ox, b[k, 1] - oy
            qa = dx * dx + dy * dy
            qb = 2.0 * (ox * dx + oy * dy)
            qc = ox * ox + oy * oy - r_safe * r_safe
            root = np.sqrt(max(qb * qb - 4.0 * qa * qc, 0.0))
            t = ((-qb + root) if in_a else (-qb - root)) / max(2.0 * qa, 1e-12)
            t = min(max(t, 0.0), 1.0)
            for i in range(3):
                cut = a[k, i] + t * (b[k, i] - a[k, i])
                if in_a:
                    a2[k, i] = cut
                else:
                    b2[k, i] = cut
    return a2, b2, reachable
