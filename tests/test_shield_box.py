"""Segment–oriented-box signed distance: exact against brute force, normals, depth and symmetric cases."""

import time

import numpy as np
import pytest
from scipy.optimize import linprog, minimize_scalar
from scipy.spatial.transform import Rotation

from shields._box import segment_box, segments_boxes


def box_sd(points, centre, rotation, half):
    """Exact signed distance of world points ``(..., 3)`` to the box (independent NumPy reference)."""
    y = (np.asarray(points) - centre) @ rotation  # box coordinates Rᵀ(x − c)
    outside = np.linalg.norm(y - np.clip(y, -half, half), axis=-1)
    depth = np.min(half - np.abs(y), axis=-1)
    return np.where(outside > 0.0, outside, -np.maximum(depth, 0.0))


def brute_force(a, b, centre, rotation, half, n=4001):
    """``min_s sd(a + s(b − a))`` by dense sampling, refined by SciPy (sd is convex in s).

    Every candidate is a value of sd at a point of the segment, so the result is an upper bound
    on the true minimum that the refinements make tight:

    * bounded Brent around the best sample: accurate where sd is smooth at its minimum (the gap
      of a separated segment: s to ~1e-8 gives the distance to ~1e-16);
    * where the segment touches or enters the box, sd has a kink at its minimum (there Brent
      stalls at ~1e-8); the deepest point is the LP ``max z`` s.t. ``z ≤ h_k ∓ y_k(s)``,
      ``0 ≤ s ≤ 1`` (solved by HiGHS), and sd is evaluated at its ``s``.
    """
    def sd(x):
        return float(box_sd(a + x * (b - a), centre, rotation, half))

    s = np.linspace(0.0, 1.0, n)
    values = box_sd(a + s[:, None] * (b - a), centre, rotation, half)
    i = int(np.argmin(values))
    best = values[i]
    lo, hi = s[max(i - 1, 0)], s[min(i + 1, n - 1)]
    if hi > lo:
        res = minimize_scalar(sd, bounds=(lo, hi), method="bounded", options={"xatol": 1e-13})
        best = min(best, res.fun)
    q, d = rotation.T @ (a - centre), rotation.T @ (b - a)
    A = np.array([[sign * d[k], 1.0] for k in range(3) for sign in (1.0, -1.0)])
    ub = np.array([half[k] - sign * q[k] for k in range(3) for sign in (1.0, -1.0)])
    res = linprog([0.0, -1.0], A_ub=A, b_ub=ub, bounds=[(0.0, 1.0), (None, None)], method="highs",
                  options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    assert res.status == 0
    return min(best, sd(float(np.clip(res.x[0], 0.0, 1.0))))


def random_cases(seed=0, n=96):
    """Rotated boxes (some flat) with general, penetrating, through-going, face-parallel, near-parallel,
    corner-to-corner and degenerate segments."""
    rng = np.random.default_rng(seed)
    cases = []
    for m in range(n):
        centre = rng.uniform(-1.0, 1.0, 3)
        rotation = Rotation.random(random_state=rng).as_matrix()
        half = rng.uniform(0.05, 0.6, 3)
        if m % 11 == 0:
            half[rng.integers(3)] = 0.0  # a rectangle
        kind = m % 8
        if kind == 0:  # general
            a, b = centre + rng.uniform(-1.5, 1.5, (2, 3))
        elif kind == 1:  # penetrating: one end inside
            a = centre + rotation @ (rng.uniform(-0.9, 0.9, 3) * half)
            b = centre + rng.uniform(-1.5, 1.5, 3)
        elif kind == 2:  # passing through: both ends outside, through an interior point
            mid = centre + rotation @ (rng.uniform(-0.8, 0.8, 3) * half)
            u = rng.normal(size=3)
            u *= 3.0 * np.linalg.norm(half) / np.linalg.norm(u)
            a, b = mid - u * rng.uniform(0.5, 1.0), mid + u * rng.uniform(0.5, 1.0)
        elif kind == 3:  # parallel to a face (along a box axis), off the box
            k = rng.integers(3)
            y = rng.uniform(-1.5, 1.5, 3) * half
            y[(k + 1) % 3] = (half[(k + 1) % 3] + rng.uniform(0.0, 0.3)) * rng.choice([-1.0, 1.0])
            a = centre + rotation @ y
            b = a + rng.uniform(0.1, 2.0) * rotation[:, k] * rng.choice([-1.0, 1.0])
        elif kind == 4:  # parallel to a face plane, diagonal direction
            k = rng.integers(3)
            y = rng.uniform(-1.2, 1.2, 3) * half
            y[k] = half[k] + rng.uniform(0.01, 0.3)
            dy = rng.normal(size=3)
            dy[k] = 0.0
            a = centre + rotation @ y
            b = a + rotation @ dy
        elif kind == 5:  # nearly parallel to a box axis (tilted by 1e-14 … 1e-3), inside or out
            k = rng.integers(3)
            u = rotation[:, k] + rng.normal(size=3) * 10.0 ** rng.uniform(-14, -3)
            a = centre + rotation @ (rng.uniform(-1.5, 1.5, 3) * half)
            b = a + u * rng.uniform(0.1, 2.0)
        elif kind == 6:  # corner to (scaled) corner: edges, diagonals, faces
            a = centre + rotation @ (rng.choice([-1.0, 1.0], 3) * half)
            b = centre + rotation @ (rng.choice([-1.0, 1.0], 3) * half * rng.uniform(0.5, 1.5))
        else:  # degenerate (point): inside and outside
            a = centre + rotation @ (rng.uniform(-1.6, 1.6, 3) * half)
            b = a.copy()
        cases.append((a, b, centre, rotation, half))
    return cases


CASES = random_cases()


def test_distance_matches_brute_force():
    n_pen = 0
    for a, b, centre, rotation, half in CASES:
        dist, t, x_seg, x_box = segment_box(a, b, centre, rotation, half)
        ref = brute_force(a, b, centre, rotation, half)
        assert dist == pytest.approx(ref, abs=1e-9)
        assert dist <= ref + 1e-11  # exact: never above any sampled value
        assert 0.0 <= t <= 1.0
        np.testing.assert_allclose(x_seg, a + t * (b - a), atol=1e-12)
        # The returned points realise the distance.
        assert box_sd(x_seg, centre, rotation, half) == pytest.approx(dist, abs=1e-11)
        assert np.linalg.norm(x_seg - x_box) == pytest.approx(abs(dist), abs=1e-11)
        if dist > 0.0:
            assert box_sd(x_box, centre, rotation, half) == pytest.approx(0.0, abs=1e-12)
        else:
            n_pen += 1
            y = rotation.T @ (x_box - centre)  # on the surface
            assert np.all(np.abs(y) <= half + 1e-12)
            assert np.min(half - np.abs(y)) == pytest.approx(0.0, abs=1e-12)
    assert n_pen >= len(CASES) // 4  # the penetrating kinds really penetrate


def test_batch_matches_single_and_shapes():
    a = np.array([c[0] for c in CASES[:12]])
    b = np.array([c[1] for c in CASES[:12]])
    centres = np.array([c[2] for c in CASES[:5]])
    rotations = np.array([c[3] for c in CASES[:5]])
    halves = np.array([c[4] for c in CASES[:5]])
    dist, t, normal = segments_boxes(a, b, centres, rotations, halves)
    assert dist.shape == (12, 5) and t.shape == (12, 5) and normal.shape == (12, 5, 3)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=-1), 1.0, atol=1e-12)
    for i in range(12):
        for j in range(5):
            d1, t1, x_seg, x_box = segment_box(a[i], b[i], centres[j], rotations[j], halves[j])
            assert dist[i, j] == d1 and t[i, j] == t1
            if d1 > 1e-6:  # (below, the world-frame difference is dominated by rounding)
                np.testing.assert_allclose(normal[i, j], (x_seg - x_box) / d1, atol=1e-9)


def test_normal_is_the_gradient_of_the_distance():
    eps = 1e-7
    for a, b, centre, rotation, half in CASES:
        dist, t, normal = (x[0, 0] for x in segments_boxes(a[None], b[None], centre[None], rotation[None], half[None]))
        x_seg = a + t * (b - a)
        if dist > 1e-3:
            # ∇ sd at the segment point, by central differences along each world axis. Outside the
            # box sd is C¹ with Hessian ≤ 1/dist (its second derivative jumps across the borders of
            # the face/edge/corner regions, where x_seg often lies), so the differences are within
            # ε/(2 dist) of the gradient; along n itself they are exact (the nearest point stays).
            def diff(e):
                return (box_sd(x_seg + eps * e, centre, rotation, half)
                        - box_sd(x_seg - eps * e, centre, rotation, half)) / (2 * eps)

            np.testing.assert_allclose([diff(e) for e in np.eye(3)], normal, atol=eps / dist + 1e-8)
            assert diff(normal) == pytest.approx(1.0, abs=1e-8)
            # Envelope theorem: translating the whole segment by δ changes the distance by nᵀδ.
            for e in np.eye(3):
                up = segment_box(a + eps * e, b + eps * e, centre, rotation, half)[0]
                down = segment_box(a - eps * e, b - eps * e, centre, rotation, half)[0]
                assert (up - down) / (2 * eps) == pytest.approx(normal @ e, abs=eps / dist + 1e-8)
        elif dist < -1e-3:
            # The outward normal of the nearest face: a box axis, and moving the point along it by
            # ε < depth raises the signed distance by ε (one-sided: the depth may be a kink).
            assert np.max(np.abs(rotation.T @ normal)) == pytest.approx(1.0, abs=1e-12)
            step = box_sd(x_seg + eps * normal, centre, rotation, half) - box_sd(x_seg, centre, rotation, half)
            assert step / eps == pytest.approx(1.0, abs=1e-6)


def test_depth_of_segments_through_the_box():
    rng = np.random.default_rng(1)
    for _ in range(40):
        centre = rng.uniform(-1.0, 1.0, 3)
        rotation = Rotation.random(random_state=rng).as_matrix()
        half = rng.uniform(0.05, 0.6, 3)
        k = rng.integers(3)
        # Along box axis k through the centre: the deepest points reach min(h) (a plateau
        # symmetric about the centre when h_k is not the smallest half extent).
        u = rotation[:, k] * (half[k] + rng.uniform(0.1, 1.0))
        dist, t, x_seg, x_box = segment_box(centre - u, centre + u, centre, rotation, half)
        assert dist == pytest.approx(-half.min(), abs=1e-12)
        assert t == pytest.approx(0.5, abs=1e-9)
        np.testing.assert_allclose(x_seg, centre, atol=1e-9)
        # Through a random interior point in a random direction: negative, at most that point's depth.
        y = rng.uniform(-0.7, 0.7, 3) * half
        v = rng.normal(size=3)
        p = centre + rotation @ y
        dist, t, x_seg, _ = segment_box(p - 3 * v, p + 3 * v, centre, rotation, half)
        assert dist < 0.0
        assert dist <= -np.min(half - np.abs(y)) + 1e-12
        assert dist == pytest.approx(brute_force(p - 3 * v, p + 3 * v, centre, rotation, half), abs=1e-9)


def test_symmetric_cases():
    rng = np.random.default_rng(2)
    centre = np.array([0.3, -0.2, 0.5])
    rotation = Rotation.from_euler("zyx", [0.4, -0.3, 0.2]).as_matrix()
    half = np.array([0.2, 0.3, 0.4])
    ex, ey, ez = rotation.T  # box axes in world
    top = centre + half[2] * ez
    # Parallel to the top face at gap 0.1, overhanging both sides symmetrically: t = 0.5.
    a, b = top + 0.1 * ez - 0.5 * ex, top + 0.1 * ez + 0.5 * ex
    dist, t, x_seg, x_box = segment_box(a, b, centre, rotation, half)
    assert dist == pytest.approx(0.1, abs=1e-12) and t == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(x_box, top, atol=1e-12)
    np.testing.assert_allclose(segments_boxes(a[None], b[None], centre[None], rotation[None], half[None])[2][0, 0],
                               ez, atol=1e-12)
    # Reversing the segment mirrors t and keeps the distance.
    assert segment_box(b, a, centre, rotation, half)[:2] == pytest.approx((dist, 1.0 - t), abs=1e-12)
    # Parallel to the top face, beyond the edge: distance to the edge line.
    a, b = top + 0.1 * ez + 0.3 * ex - 0.1 * ey, top + 0.1 * ez + 0.3 * ex + 0.1 * ey
    assert segment_box(a, b, centre, rotation, half)[0] == pytest.approx(np.hypot(0.1, 0.1), abs=1e-12)
    # Lying in the top face: touching (0), normal = the face's, t = 0.5.
    a, b = top - 0.1 * ex - 0.1 * ey, top + 0.1 * ex + 0.1 * ey
    dist, t, normal = (x[0, 0] for x in segments_boxes(a[None], b[None], centre[None], rotation[None], half[None]))
    assert dist == pytest.approx(0.0, abs=1e-12) and t == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(normal, ez, atol=1e-12)
    # One end on a face, leaving perpendicular: touching at t = 0.
    dist, t, x_seg, _ = segment_box(top, top + 0.2 * ez, centre, rotation, half)
    assert dist == pytest.approx(0.0, abs=1e-12) and t == pytest.approx(0.0, abs=1e-12)
    # One end on a face, entering perpendicular to depth 0.15 (< the other depths): −0.15 at b.
    dist, t, x_seg, x_box = segment_box(top, top - 0.15 * ez, centre, rotation, half)
    assert dist == pytest.approx(-0.15, abs=1e-12) and t == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(x_box, top, atol=1e-12)
    # Both ends on opposite faces through the centre, along the shortest axis: the depth is
    # h_x at the centre (midpoint).
    dist, t, x_seg, _ = segment_box(centre - half[0] * ex, centre + half[0] * ex, centre, rotation, half)
    assert dist == pytest.approx(-half[0], abs=1e-12) and t == pytest.approx(0.5, abs=1e-12)
    # Degenerate segments: point–box distance, t = 0.5.
    for _ in range(10):
        p = centre + rng.uniform(-1.0, 1.0, 3)
        dist, t, x_seg, _ = segment_box(p, p.copy(), centre, rotation, half)
        assert dist == pytest.approx(box_sd(p, centre, rotation, half), abs=1e-12) and t == 0.5
        np.testing.assert_array_equal(x_seg, p)
    # Symmetric about the box: the mirror image through the centre has the same distance.
    for _ in range(10):
        a, b = centre + rng.uniform(-1.0, 1.0, (2, 3))
        d1 = segment_box(a, b, centre, rotation, half)[0]
        d2 = segment_box(2 * centre - a, 2 * centre - b, centre, rotation, half)[0]
        assert d1 == pytest.approx(d2, abs=1e-12)


def test_speed_report():
    a, b, centre, rotation, half = CASES[0]
    segment_box(a, b, centre, rotation, half)  # compiled
    n = 20000
    start = time.perf_counter()
    for _ in range(n):
        segment_box(a, b, centre, rotation, half)
    per_call = (time.perf_counter() - start) / n * 1e6
    A = np.array([c[0] for c in CASES])
    B = np.array([c[1] for c in CASES])
    C = np.array([c[2] for c in CASES])
    R = np.array([c[3] for c in CASES])
    H = np.array([c[4] for c in CASES])
    segments_boxes(A, B, C, R, H)
    reps = 20
    start = time.perf_counter()
    for _ in range(reps):
        segments_boxes(A, B, C, R, H)
    per_pair = (time.perf_counter() - start) / (reps * len(A) * len(C)) * 1e6
    print(f"\nsegment_box: {per_call:.2f} µs per Python call; segments_boxes: {per_pair:.3f} µs per pair in the loop")
