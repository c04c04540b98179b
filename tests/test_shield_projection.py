"""Projection (eq. 14): constraints hold, inactive passthrough, fallback, input errors."""

import numpy as np
import pytest

from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate
from shields import SafeSetAlgorithm, ShieldInputError
from shields.projection import SafeProjection


def test_solution_satisfies_constraints_and_box():
    rng = np.random.default_rng(0)
    proj = SafeProjection(3, 5)
    for _ in range(200):
        G = rng.normal(size=(4, 3))
        u0 = rng.uniform(-0.5, 0.5, 3)  # a feasible point
        h = G @ u0 + rng.uniform(0, 1, 4)
        lo, hi = -np.ones(3), np.ones(3)
        u_ref = rng.uniform(-3, 3, 3)
        res = proj.solve(u_ref, G, h, lo, hi, np.zeros(3))
        assert res.status == "solved"
        assert np.all(G @ res.u <= h + 1e-6)
        assert np.all(res.u >= lo - 1e-12) and np.all(res.u <= hi + 1e-12)
        # optimality against a brute-force check on random feasible points
        pts = rng.uniform(-1, 1, (400, 3))
        feas = pts[np.all(pts @ G.T <= h, axis=1)]
        if len(feas):
            assert np.linalg.norm(res.u - u_ref) <= np.linalg.norm(feas - u_ref, axis=1).min() + 1e-5


def test_infeasible_qp_falls_back_without_nan():
    proj = SafeProjection(2, 3)
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    h = np.array([-1.0, -1.0])  # u0 ≤ −1 and u0 ≥ 1: empty
    res = proj.solve(np.array([0.3, 0.2]), G, h, -2 * np.ones(2), 2 * np.ones(2), np.zeros(2))
    assert res.status == "fallback"
    assert np.all(np.isfinite(res.u)) and np.all(np.abs(res.u) <= 2)


def _view(robot, p, v=(0.0, 0.0, 0.0), dt=0.05):
    human = HumanEstimate(("h",), np.array([p], float), np.array([v], float), np.array([0.05]), np.zeros(1))
    return ControllerView(np.zeros(robot.nq), np.zeros(robot.nq), human, HumanBounds(max_speed=1.0, max_acceleration=4.0), dt)


@pytest.fixture(scope="module")
def shield():
    return SafeSetAlgorithm(RobotModel.load("planar2link"), d_min=0.1)


def test_inactive_returns_u_ref(shield):
    u_ref = np.array([1.0, -2.0])
    u, diag = shield.filter(_view(shield.robot, [5.0, 5.0, 0.0]), u_ref)
    assert diag.status == "inactive" and not diag.active
    np.testing.assert_array_equal(u, u_ref)
    assert diag.correction == 0.0


def test_active_modifies_and_respects_U_S(shield):
    # hand just above link 2, approaching; reference pushes the arm into it
    u_ref = np.array([8.0, 8.0])
    u, diag = shield.filter(_view(shield.robot, [1.5, 0.45, 0.0], [0.0, -1.0, 0.0]), u_ref)
    assert diag.active and diag.status in ("solved", "fallback")
    G, h = diag.constraint
    if diag.status == "solved":
        assert np.all(G @ u <= h + 1e-6)
    assert np.all(np.abs(u) <= shield.robot.limits.acceleration + 1e-9)
    assert diag.correction > 0


def test_hopeless_state_reports_fallback(shield):
    # hand overlapping link 2 and closing fast: no u in Ω satisfies U_S
    u, diag = shield.filter(_view(shield.robot, [1.5, 0.05, 0.0], [0.0, -1.0, 0.0]), np.zeros(2))
    assert diag.status == "fallback"
    assert np.all(np.isfinite(u))


@pytest.mark.parametrize(
    "u_ref", [np.array([np.nan, 0.0]), np.array([np.inf, 0.0]), np.zeros(3), np.zeros((2, 1)), "ab"]
)
def test_bad_u_ref_raises(shield, u_ref):
    with pytest.raises(ShieldInputError, match=r"shape \(2,\)|finite"):
        shield.filter(_view(shield.robot, [5.0, 5.0, 0.0]), u_ref)


def test_bad_human_raises(shield):
    with pytest.raises(ShieldInputError, match="NaN or inf"):
        shield.filter(_view(shield.robot, [np.nan, 5.0, 0.0]), np.zeros(2))


def test_bad_Q_raises():
    with pytest.raises(ShieldInputError, match="positive definite"):
        SafeProjection(2, 2, Q=np.array([1.0, -1.0]))
