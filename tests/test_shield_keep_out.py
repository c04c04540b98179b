"""Keep-out clipping: unreachable capsule parts are dropped, the rest is exactly what hands can reach."""

import numpy as np

from rsis_gym.geometry import segment_point
from shields.keep_out import clip_to_reachable


def test_inside_capsule_dropped_outside_kept_crossing_clipped():
    a = np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5], [0.0, 0.0, 0.5], [1.0, 0.0, 0.5]])
    b = np.array([[0.1, 0.0, 0.5], [2.0, 0.0, 0.5], [1.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
    radius = np.full(4, 0.05)
    a2, b2, reachable = clip_to_reachable(a, b, radius, keep_out_radius=0.5, keep_out_height=np.inf, clearance=0.15)
    r_safe = 0.5 - 0.05 - 0.15
    np.testing.assert_array_equal(reachable, [False, True, True, True])
    np.testing.assert_array_equal(a2[1], a[1])
    np.testing.assert_array_equal(b2[1], b[1])
    np.testing.assert_allclose(a2[2], [r_safe, 0, 0.5])  # leaving through b: a moves out to r_safe
    np.testing.assert_allclose(b2[3], [r_safe, 0, 0.5])  # entering: b moves back to r_safe


def test_clipped_part_is_unreachable_by_any_allowed_hand():
    rng = np.random.default_rng(0)
    R, clearance, radius = 0.5, 0.3, 0.05
    for _ in range(200):
        a, b = rng.uniform(-1, 1, (2, 3))
        a2, b2, reachable = clip_to_reachable(a[None], b[None], np.array([radius]), R, np.inf, clearance)
        points = a + np.linspace(0, 1, 201)[:, None] * (b - a)
        if reachable[0]:
            cut_away = segment_point(a2[0], b2[0], points).distance > 1e-9
        else:
            cut_away = np.ones(len(points), dtype=bool)
        # Points of the original axis that were cut away lie within r_safe of the base axis.
        r_safe = R - radius - clearance
        assert np.all(np.hypot(points[cut_away, 0], points[cut_away, 1]) <= r_safe + 1e-9)


def test_capsule_above_the_cylinder_is_kept_whole():
    a = np.array([[0.0, 0.0, 1.5]])
    b = np.array([[0.1, 0.0, 1.6]])
    a2, b2, reachable = clip_to_reachable(a, b, np.array([0.05]), 0.5, keep_out_height=1.0, clearance=0.1)
    assert reachable[0]
    np.testing.assert_array_equal(a2, a)
