"""Segment distances against brute force and against MuJoCo's own capsule/sphere distances."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rsis_gym.geometry import capsule_sphere_distance, segment_point, segment_segment

GRID = np.linspace(0.0, 1.0, 401)
DISTMAX = 100.0

PAIRS_XML = """
<mujoco>
  <worldbody>
    <geom name="capsule1" type="capsule" size="0.1 0.5"/>
    <geom name="capsule2" type="capsule" size="0.1 0.5"/>
    <geom name="sphere" type="sphere" size="0.1"/>
  </worldbody>
</mujoco>
"""


def special_segment_pairs() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(name, a1, b1, a2, b2): parallel, collinear, crossing and degenerate pairs."""
    v = np.array
    return [
        ("parallel-overlapping", v([0, 0, 0]), v([1, 0, 0]), v([0.3, 0.5, 0]), v([1.6, 0.5, 0])),
        ("parallel-disjoint", v([0, 0, 0]), v([1, 0, 0]), v([1.5, 0.2, 0.1]), v([2.5, 0.2, 0.1])),
        ("antiparallel", v([0, 0, 0]), v([1, 0, 0]), v([0.8, 0.3, 0]), v([-0.4, 0.3, 0])),
        ("collinear-gap", v([0, 0, 0]), v([1, 0, 0]), v([1.4, 0, 0]), v([2.0, 0, 0])),
        ("nearly-parallel", v([0, 0, 0]), v([1, 0, 0]), v([0, 0.4, 0]), v([1, 0.4 + 1e-9, 0])),
        ("crossing", v([-1, 0, 0]), v([1, 0, 0]), v([0, -1, 0.3]), v([0, 1, 0.3])),
        ("intersecting", v([-1, 0, 0]), v([1, 0, 0]), v([0.2, -1, 0]), v([0.2, 1, 0])),
        ("t-clamped", v([0, 0, 0]), v([1, 0, 0]), v([2, -1, 0.5]), v([2, 1, 0.5])),
        ("point-segment", v([0.3, 0.4, 0.2]), v([0.3, 0.4, 0.2]), v([0, 0, 0]), v([1, 0, 0])),
        ("segment-point", v([0, 0, 0]), v([1, 0, 0]), v([1.3, 0.4, 0.2]), v([1.3, 0.4, 0.2])),
        ("point-point", v([0, 0, 0]), v([0, 0, 0]), v([0.3, 0.4, 0]), v([0.3, 0.4, 0])),
    ]


def random_segment_pairs(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    return tuple(rng.uniform(-1.0, 1.0, size=(n, 3)) for _ in range(4))


def all_segment_pairs() -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    special = special_segment_pairs()
    randoms = random_segment_pairs(40, seed=0)
    names = [s[0] for s in special] + [f"random-{i}" for i in range(len(randoms[0]))]
    arrays = [np.vstack([np.array([s[k] for s in special], dtype=float), randoms[k - 1]]) for k in range(1, 5)]
    return names, *arrays


def brute_force_segment_segment(a1, b1, a2, b2) -> float:
    """Minimum over a 401 × 401 grid of (s, t)."""
    p1 = a1 + GRID[:, None] * (b1 - a1)
    p2 = a2 + GRID[:, None] * (b2 - a2)
    return float(np.linalg.norm(p1[:, None] - p2[None], axis=-1).min())


def grid_slack(*lengths: float) -> float:
    """The grid minimum exceeds the true minimum by at most half a grid step along each segment."""
    return sum(lengths) * (GRID[1] - GRID[0]) / 2 + 1e-12


def place_capsule(model: mujoco.MjModel, geom: int, a: np.ndarray, b: np.ndarray, radius: float) -> None:
    axis = b - a
    half = np.linalg.norm(axis) / 2
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    if half > 0:
        mujoco.mju_quatZ2Vec(quat, axis / (2 * half))
    model.geom_pos[geom] = (a + b) / 2
    model.geom_quat[geom] = quat
    model.geom_size[geom, :2] = radius, half


@pytest.fixture()
def pairs_model():
    model = mujoco.MjModel.from_xml_string(PAIRS_XML)
    # The geoms are moved by editing geom_pos/geom_quat; "same frame as the body" would ignore that.
    model.geom_sameframe[:] = 0
    return model, mujoco.MjData(model)


def mujoco_distance(model, data, geom1: int, geom2: int) -> tuple[float, np.ndarray]:
    mujoco.mj_kinematics(model, data)
    fromto = np.zeros(6)
    distance = mujoco.mj_geomDistance(model, data, geom1, geom2, DISTMAX, fromto)
    return distance, fromto


# --- segment–segment -----------------------------------------------------------------------


def test_segment_segment_matches_brute_force():
    names, a1, b1, a2, b2 = all_segment_pairs()
    result = segment_segment(a1, b1, a2, b2)
    for i, name in enumerate(names):
        brute = brute_force_segment_segment(a1[i], b1[i], a2[i], b2[i])
        slack = grid_slack(np.linalg.norm(b1[i] - a1[i]), np.linalg.norm(b2[i] - a2[i]))
        assert brute - slack <= result.distance[i] <= brute + 1e-12, name


def test_segment_segment_witnesses_lie_on_the_segments_and_realise_the_distance():
    names, a1, b1, a2, b2 = all_segment_pairs()
    result = segment_segment(a1, b1, a2, b2)
    assert np.all((0.0 <= result.s) & (result.s <= 1.0)) and np.all((0.0 <= result.t) & (result.t <= 1.0))
    np.testing.assert_allclose(result.closest1, a1 + result.s[:, None] * (b1 - a1), atol=1e-12)
    np.testing.assert_allclose(result.closest2, a2 + result.t[:, None] * (b2 - a2), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(result.closest1 - result.closest2, axis=1), result.distance, atol=1e-12)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("parallel-overlapping", 0.5),
        ("parallel-disjoint", np.sqrt(0.5**2 + 0.2**2 + 0.1**2)),
        ("antiparallel", 0.3),
        ("collinear-gap", 0.4),
        ("crossing", 0.3),
        ("intersecting", 0.0),
        ("point-point", 0.5),
    ],
)
def test_segment_segment_known_distances(name, expected):
    _, a1, b1, a2, b2 = next(s for s in special_segment_pairs() if s[0] == name)
    assert segment_segment(a1, b1, a2, b2).distance == pytest.approx(expected, abs=1e-12)


def test_capsule_capsule_distance_matches_mujoco(pairs_model):
    model, data = pairs_model
    names, a1, b1, a2, b2 = all_segment_pairs()
    radius1, radius2 = 0.05, 0.08
    result = segment_segment(a1, b1, a2, b2)
    parallel = np.linalg.norm(np.cross(b1 - a1, b2 - a2), axis=1) < 1e-6
    for i, name in enumerate(names):
        place_capsule(model, 0, a1[i], b1[i], radius1)
        place_capsule(model, 1, a2[i], b2[i], radius2)
        distance, fromto = mujoco_distance(model, data, 0, 1)
        assert result.distance[i] - radius1 - radius2 == pytest.approx(distance, abs=1e-9), name
        if distance > 0 and not parallel[i]:  # unique witness pair: MuJoCo's is the surface one
            normal = (result.closest2[i] - result.closest1[i]) / result.distance[i]
            np.testing.assert_allclose(fromto[:3], result.closest1[i] + radius1 * normal, atol=1e-7, err_msg=name)
            np.testing.assert_allclose(fromto[3:], result.closest2[i] - radius2 * normal, atol=1e-7, err_msg=name)


def test_segment_segment_broadcasts_over_capsules_and_parts():
    a1, b1, a2, b2 = random_segment_pairs(7, seed=1)
    grid = segment_segment(a1[:, None], b1[:, None], a2[None, :2], b2[None, :2])
    assert grid.distance.shape == (7, 2) and grid.closest1.shape == (7, 2, 3)
    for i in range(7):
        for j in range(2):
            one = segment_segment(a1[i], b1[i], a2[j], b2[j])
            assert grid.distance[i, j] == pytest.approx(float(one.distance), abs=1e-15)


# --- segment–point -------------------------------------------------------------------------


def segment_point_cases():
    rng = np.random.default_rng(2)
    a = rng.uniform(-1, 1, size=(40, 3))
    b = rng.uniform(-1, 1, size=(40, 3))
    p = rng.uniform(-1.5, 1.5, size=(40, 3))
    b[:3] = a[:3]  # degenerate (zero-length) segments
    p[3] = a[3] + 0.3 * (b[3] - a[3])  # point on the segment
    p[4] = a[4] - 0.5 * (b[4] - a[4])  # beyond a: t clamps to 0
    p[5] = b[5] + 0.5 * (b[5] - a[5])  # beyond b: t clamps to 1
    return a, b, p


def test_segment_point_matches_brute_force():
    a, b, p = segment_point_cases()
    result = segment_point(a, b, p)
    for i in range(len(a)):
        samples = a[i] + GRID[:, None] * (b[i] - a[i])
        brute = np.linalg.norm(samples - p[i], axis=1).min()
        assert brute - grid_slack(np.linalg.norm(b[i] - a[i])) <= result.distance[i] <= brute + 1e-12
    assert result.distance[3] == pytest.approx(0.0, abs=1e-12)
    assert result.t[4] == 0.0 and result.t[5] == 1.0
    np.testing.assert_array_equal(result.t[:3], 0.0)


def test_segment_point_witness_lies_on_the_segment_and_realises_the_distance():
    a, b, p = segment_point_cases()
    result = segment_point(a, b, p)
    assert np.all((0.0 <= result.t) & (result.t <= 1.0))
    np.testing.assert_allclose(result.closest, a + result.t[:, None] * (b - a), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(result.closest - p, axis=1), result.distance, atol=1e-12)


def test_capsule_sphere_distance_matches_mujoco(pairs_model):
    model, data = pairs_model
    a, b, p = segment_point_cases()
    capsule_radius, sphere_radius = 0.06, 0.1
    distance, closest = capsule_sphere_distance(a, b, capsule_radius, p, sphere_radius)
    sphere = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "sphere")
    model.geom_size[sphere, 0] = sphere_radius
    for i in range(len(a)):
        place_capsule(model, 0, a[i], b[i], capsule_radius)
        model.geom_pos[sphere] = p[i]
        expected, fromto = mujoco_distance(model, data, 0, sphere)
        assert distance[i] == pytest.approx(expected, abs=1e-9), i
        if expected > 0:
            normal = (p[i] - closest[i]) / np.linalg.norm(p[i] - closest[i])
            np.testing.assert_allclose(fromto[:3], closest[i] + capsule_radius * normal, atol=1e-7)
            np.testing.assert_allclose(fromto[3:], p[i] - sphere_radius * normal, atol=1e-7)
