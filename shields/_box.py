"""Exact signed distance between a capsule axis (a line segment) and an oriented box.

A box has centre ``c``, rotation ``R`` (its columns are the box axes in world) and half extents
``h``; a world point ``x`` has box coordinates ``y = Rᵀ(x − c)``. The box's signed distance is

* outside: the Euclidean distance ``‖y − clamp(y, −h, h)‖``;
* inside or on the surface: ``−min_k (h_k − |y_k|)``, minus the distance to the nearest face.

Along the segment, ``p(s) = q + s d`` in box coordinates (``s ∈ [0, 1]``), both cases are solved in
closed form (no iterations, no sorting of breakpoints, no arrays):

* **Separated.** ``f(s) = Σ_k max(|p_k(s)| − h_k, 0)²`` is convex, C¹ and piecewise quadratic with
  breakpoints where ``p_k(s) = ±h_k``, so ``f'`` is continuous, non-decreasing and linear between
  breakpoints. ``f'`` at ``{0, 1}`` and the (at most 6) breakpoints in ``(0, 1)`` brackets its zero
  between the largest candidate with ``f' < 0`` and the smallest with ``f' ≥ 0``; no breakpoint lies
  between them, so one linear interpolation gives the zero exactly.
* **Touching or penetrating** (``min f = 0``). The depth ``g(s) = min_k (h_k − |p_k(s)|)`` is concave
  and piecewise linear; its maximum is an LP in the plane and therefore the smallest of a handful
  of two-constraint sub-problems (:func:`_maximise_depth`).

The result is ``min_s sd(p(s))``: ``> 0`` the gap, ``0`` touching, ``< 0`` minus the deepest
penetration (the largest distance from a segment point inside the box to the box surface).
Box-frame direction components below ``1e-12`` of ``Σ_k |d_k|`` are treated as exactly zero
(segments parallel to a face up to rounding are parallel; the distance moves by at most
``1e-12`` of the segment length), so that ``t`` is stable for them.
"""

from __future__ import annotations

import numpy as np

from shields._jit import kernel

#: Box-frame direction components below this fraction of ``Σ_k |d_k|`` are set to zero: a segment
#: parallel to a face up to rounding is treated as parallel (its distance changes by at most this
#: fraction of its length), so ``t`` lands on the middle of the minimising interval.
_PARALLEL = 1e-12


@kernel
def segment_box(a, b, centre, rotation, half):  # pragma: no cover - compiled
    """Signed distance between the segment ``[a, b]`` and an oriented box.

    Args:
        a: segment start (world frame) [m], ``(3,)`` float.
        b: segment end [m], ``(3,)``; ``a == b`` gives the point–box distance of ``a``.
        centre: box centre [m], ``(3,)``.
        rotation: ``(3, 3)`` rotation whose columns are the box axes in world.
        half: ``(3,)`` half extents along the box axes [m], ``≥ 0``.

    Returns:
        ``(distance, t, x_seg, x_box)``:

        * ``distance`` [m]: ``min_{s ∈ [0,1]} sd(a + s(b − a))`` with ``sd`` the box's signed
          distance. ``> 0``: the gap between segment and box. ``0.0``: the segment touches the box
          without entering it. ``< 0``: ``−depth`` with ``depth = max_s min_k (h_k − |y_k(s)|)``,
          the largest distance from a segment point inside the box to the box surface.
        * ``t``: the minimising ``s`` (the deepest point for penetration). Where it is not unique,
          the midpoint of the minimising interval: ``0.5`` for a degenerate segment, the middle
          of the overlap for a segment parallel to a face, the middle of a plateau of the depth.
        * ``x_seg``: ``(3,)`` the segment point ``a + t(b − a)`` (world).
        * ``x_box``: ``(3,)`` (world) for ``distance > 0`` the box point closest to ``x_seg``;
          otherwise ``x_seg`` moved onto the nearest face of the box (ties between faces go to
          the lowest box axis, and to its ``+`` face when ``y_k = 0``). In both cases
          ``‖x_seg − x_box‖ = |distance|`` up to rounding.
    """
    R = rotation
    dist, t, xs0, xs1, xs2, xb0, xb1, xb2, _, _, _ = _solve(
        (a[0], a[1], a[2]), (b[0], b[1], b[2]), (centre[0], centre[1], centre[2]),
        (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]),
        (float(half[0]), float(half[1]), float(half[2])))
    x_seg = np.empty(3)
    x_box = np.empty(3)
    x_seg[0], x_seg[1], x_seg[2] = xs0, xs1, xs2
    x_box[0], x_box[1], x_box[2] = xb0, xb1, xb2
    return dist, t, x_seg, x_box


@kernel
def segments_boxes(a, b, centres, rotations, halves):  # pragma: no cover - compiled
    """Signed distance of every segment to every box (see :func:`segment_box`).

    Args:
        a: ``(n_seg, 3)`` segment start points (world) [m].
        b: ``(n_seg, 3)`` segment end points [m] (a row equal to ``a``'s: point–box distance).
        centres: ``(n_box, 3)`` box centres [m].
        rotations: ``(n_box, 3, 3)`` box rotations (columns: box axes in world).
        halves: ``(n_box, 3)`` half extents [m].

    Returns:
        ``(dist, t, normal)``: ``dist`` ``(n_seg, n_box)`` the signed distance and ``t``
        ``(n_seg, n_box)`` the segment parameter, exactly as :func:`segment_box` returns them;
        ``normal`` ``(n_seg, n_box, 3)`` the unit gradient ``∂ dist / ∂ x_seg`` of the box's signed
        distance at the segment point (world): ``(x_seg − x_box)/dist`` for ``dist > 0``,
        otherwise (touching or penetrating) the outward normal of the face ``x_box`` lies on
        (one-sided where ``x_seg`` is equally deep below two faces).
    """
    n_seg, n_box = a.shape[0], centres.shape[0]
    dist = np.empty((n_seg, n_box))
    t = np.empty((n_seg, n_box))
    normal = np.empty((n_seg, n_box, 3))
    for i in range(n_seg):
        a_i, b_i = (a[i, 0], a[i, 1], a[i, 2]), (b[i, 0], b[i, 1], b[i, 2])
        for j in range(n_box):
            Rj = (rotations[j, 0, 0], rotations[j, 0, 1], rotations[j, 0, 2], rotations[j, 1, 0],
                  rotations[j, 1, 1], rotations[j, 1, 2], rotations[j, 2, 0], rotations[j, 2, 1], rotations[j, 2, 2])
            c_j = (centres[j, 0], centres[j, 1], centres[j, 2])
            h_j = (float(halves[j, 0]), float(halves[j, 1]), float(halves[j, 2]))
            d_ij, t_ij, _, _, _, _, _, _, n0, n1, n2 = _solve(a_i, b_i, c_j, Rj, h_j)
            dist[i, j], t[i, j] = d_ij, t_ij
            normal[i, j, 0], normal[i, j, 1], normal[i, j, 2] = n0, n1, n2
    return dist, t, normal


@kernel
def _slope(q, d, h, s):  # pragma: no cover - compiled
    """``f'(s)/2 = Σ_k d_k (p_k − clamp(p_k, −h_k, h_k))`` of the squared distance at ``s``."""
    acc = 0.0
    for k in range(3):
        p = q[k] + s * d[k]
        if p > h[k]:
            acc += d[k] * (p - h[k])
        elif p < -h[k]:
            acc += d[k] * (p + h[k])
    return acc


@kernel
def _interpolate_zero(s0, g0, s1, g1):  # pragma: no cover - compiled
    """Zero of the line through ``(s0, g0)`` and ``(s1, g1)``, given ``g0 ≤ 0 ≤ g1`` and ``g0 < g1``."""
    return s0 + (s1 - s0) * (-g0 / (g1 - g0))


@kernel
def _minimise_gap(q, d, h):  # pragma: no cover - compiled
    """Midpoint of ``argmin_{s ∈ [0,1]} f(s)``: zero set of the monotone, piecewise linear ``f'``."""
    # Brackets over the candidates {0, 1, breakpoints}: the largest s with f' < 0 / ≤ 0 and the
    # smallest s with f' ≥ 0 / > 0. No breakpoint lies strictly between the two of a bracket, so
    # f' is linear there.
    neg_s, neg_g = -1.0, 0.0  # largest s with f' < 0
    nneg_s, nneg_g = 2.0, 0.0  # smallest s with f' ≥ 0
    npos_s, npos_g = -1.0, 0.0  # largest s with f' ≤ 0
    pos_s, pos_g = 2.0, 0.0  # smallest s with f' > 0
    for c in range(8):
        if c == 0:
            s = 0.0
        elif c == 1:
            s = 1.0
        else:
            k = (c - 2) // 2
            if d[k] == 0.0:
                continue
            bound = h[k] if c % 2 == 0 else -h[k]
            s = (bound - q[k]) / d[k]
            if not (0.0 < s < 1.0):
                continue
        g = _slope(q, d, h, s)
        if g < 0.0:
            if s > neg_s:
                neg_s, neg_g = s, g
        elif s < nneg_s:
            nneg_s, nneg_g = s, g
        if g <= 0.0:
            if s > npos_s:
                npos_s, npos_g = s, g
        elif s < pos_s:
            pos_s, pos_g = s, g
    # s_lo = inf{f' ≥ 0}, s_hi = sup{f' ≤ 0} (clamped to [0, 1]).
    if nneg_s > 1.0:
        s_lo = 1.0
    elif neg_s < 0.0:
        s_lo = nneg_s
    else:
        s_lo = _interpolate_zero(neg_s, neg_g, nneg_s, nneg_g)
    if npos_s < 0.0:
        s_hi = 0.0
    elif pos_s > 1.0:
        s_hi = npos_s
    else:
        s_hi = _interpolate_zero(npos_s, npos_g, pos_s, pos_g)
    return min(max(0.5 * (s_lo + s_hi), 0.0), 1.0)


@kernel
def _maximise_depth(q, d, h):  # pragma: no cover - compiled
    """``(g_max, t)``: the largest depth ``max_s g(s)`` and the midpoint ``t`` of its maximising interval.

    ``g(s) = min_k (h_k − |p_k(s)|)`` is the minimum of, per axis with ``d_k ≠ 0``, the rising line
    ``P_k(s) = h_k + w_k p_k(s)`` and the falling ``N_k(s) = h_k − w_k p_k(s)`` (``w_k = sign d_k``,
    slopes ``±|d_k|``), and per axis with ``d_k = 0`` the constant ``h_k − |q_k|``. The LP
    ``max z`` s.t. ``z ≤`` every line, ``0 ≤ s ≤ 1`` lives in the plane, so its optimum is the
    optimum of the sub-problem of at most two of its constraints (KKT with two multipliers), and
    every sub-problem is a relaxation; hence ``g_max`` is the minimum over those sub-problems that
    are bounded: the constants, ``N_k(0)``, ``P_k(1)`` and, for every rising ``i`` and falling
    ``j``, the crossing value ``(|d_j| P_i(0) + |d_i| N_j(0)) / (|d_i| + |d_j|)``. The maximising
    interval is ``{s ∈ [0, 1]: P_k(s) ≥ g_max, N_k(s) ≥ g_max ∀k}``; ``t`` is its midpoint.
    """
    g_max = np.inf
    for k in range(3):
        if d[k] == 0.0:
            g_max = min(g_max, h[k] - abs(q[k]))
        else:
            wq = q[k] if d[k] > 0.0 else -q[k]
            g_max = min(g_max, h[k] - wq, h[k] + wq + abs(d[k]))  # N_k(0), P_k(1)
    for i in range(3):
        if d[i] == 0.0:
            continue
        rise0 = h[i] + (q[i] if d[i] > 0.0 else -q[i])  # P_i(0)
        for j in range(3):
            if d[j] == 0.0:
                continue
            fall0 = h[j] - (q[j] if d[j] > 0.0 else -q[j])  # N_j(0)
            di, dj = abs(d[i]), abs(d[j])
            g_max = min(g_max, (dj * rise0 + di * fall0) / (di + dj))
    # Intersect the axes' intervals {P_k ≥ g_max, N_k ≥ g_max}, steepest first: a shallow axis's
    # bounds carry the rounding of g_max divided by |d_k|, so where they contradict the steeper
    # ones (by rounding) they only move t to the end of the interval found so far.
    s_lo, s_hi = 0.0, 1.0
    k0, k1, k2 = 0, 1, 2
    if abs(d[k1]) > abs(d[k0]):
        k0, k1 = k1, k0
    if abs(d[k2]) > abs(d[k1]):
        k1, k2 = k2, k1
        if abs(d[k1]) > abs(d[k0]):
            k0, k1 = k1, k0
    for k in (k0, k1, k2):
        if d[k] == 0.0:
            continue
        wq = q[k] if d[k] > 0.0 else -q[k]
        dk = abs(d[k])
        lo = max(s_lo, (g_max - h[k] - wq) / dk)
        hi = min(s_hi, (h[k] - wq - g_max) / dk)
        if lo <= hi:
            s_lo, s_hi = lo, hi
        elif lo > s_hi:
            s_lo = s_hi
        elif hi < s_lo:
            s_hi = s_lo
        else:
            s_lo = s_hi = min(max(0.5 * (lo + hi), s_lo), s_hi)
    return g_max, min(max(0.5 * (s_lo + s_hi), 0.0), 1.0)


@kernel
def _solve(a, b, centre, R, h):  # pragma: no cover - compiled
    """``(distance, t, x_seg[3], x_box[3], normal[3])`` as 11 scalars (see :func:`segment_box`).

    All inputs are tuples of floats (no array views in the pair loop): ``a``, ``b``, ``centre``,
    ``h`` of 3, ``R`` of 9 (row-major, ``R[3 r + k]`` the world component ``r`` of box axis ``k``).
    """
    e0, e1, e2 = a[0] - centre[0], a[1] - centre[1], a[2] - centre[2]
    u0, u1, u2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    q = (R[0] * e0 + R[3] * e1 + R[6] * e2,
         R[1] * e0 + R[4] * e1 + R[7] * e2,
         R[2] * e0 + R[5] * e1 + R[8] * e2)
    d = (R[0] * u0 + R[3] * u1 + R[6] * u2,
         R[1] * u0 + R[4] * u1 + R[7] * u2,
         R[2] * u0 + R[5] * u1 + R[8] * u2)
    snap = _PARALLEL * (abs(d[0]) + abs(d[1]) + abs(d[2]))
    d = (d[0] if abs(d[0]) > snap else 0.0, d[1] if abs(d[1]) > snap else 0.0, d[2] if abs(d[2]) > snap else 0.0)

    t = _minimise_gap(q, d, h)
    p0, p1, p2 = q[0] + t * d[0], q[1] + t * d[1], q[2] + t * d[2]
    y0, y1, y2 = min(max(p0, -h[0]), h[0]), min(max(p1, -h[1]), h[1]), min(max(p2, -h[2]), h[2])
    r0, r1, r2 = p0 - y0, p1 - y1, p2 - y2  # box point → segment point, box frame
    f = r0 * r0 + r1 * r1 + r2 * r2
    if f > 0.0:
        dist = np.sqrt(f)
        r0, r1, r2 = r0 / dist, r1 / dist, r2 / dist
    else:
        # Touching or penetrating: deepest point, moved onto its nearest face.
        _, t = _maximise_depth(q, d, h)
        p0, p1, p2 = q[0] + t * d[0], q[1] + t * d[1], q[2] + t * d[2]
        g0, g1, g2 = h[0] - abs(p0), h[1] - abs(p1), h[2] - abs(p2)
        y0, y1, y2 = p0, p1, p2
        r0, r1, r2 = 0.0, 0.0, 0.0
        if g0 <= g1 and g0 <= g2:
            sign = 1.0 if p0 >= 0.0 else -1.0
            y0, r0, depth = sign * h[0], sign, g0
        elif g1 <= g2:
            sign = 1.0 if p1 >= 0.0 else -1.0
            y1, r1, depth = sign * h[1], sign, g1
        else:
            sign = 1.0 if p2 >= 0.0 else -1.0
            y2, r2, depth = sign * h[2], sign, g2
        dist = -depth if depth > 0.0 else 0.0
    xs0, xs1, xs2 = a[0] + t * u0, a[1] + t * u1, a[2] + t * u2
    xb0 = centre[0] + R[0] * y0 + R[1] * y1 + R[2] * y2
    xb1 = centre[1] + R[3] * y0 + R[4] * y1 + R[5] * y2
    xb2 = centre[2] + R[6] * y0 + R[7] * y1 + R[8] * y2
    n0 = R[0] * r0 + R[1] * r1 + R[2] * r2
    n1 = R[3] * r0 + R[4] * r1 + R[5] * r2
    n2 = R[6] * r0 + R[7] * r1 + R[8] * r2
    return dist, t, xs0, xs1, xs2, xb0, xb1, xb2, n0, n1, n2
