"""The trajectory problem of eq. 21/22: the Fig. 7 convex feasible set, derivatives, bad input."""

import numpy as np
import pytest

from planners import (
    CapsuleAbovePlane,
    CapsuleSphereCollision,
    FrameHalfspace,
    HumanPrediction,
    InfeasibleStartError,
    ProblemError,
    TrajectoryProblem,
)
from planners.problem import acceleration_operator
from rsis_gym.geometry import capsule_sphere_distance
from rsis_gym.state import HumanBounds, HumanEstimate, Payload

SQ2 = np.sqrt(2.0) / 2.0




def fig7_problem(robot, reference, **kw):
    """The paper's Fig. 7 danger zone x ≥ 1.7 for the end point of the unit-link planar arm."""
    zone = FrameHalfspace(robot, "robot/ee", (1.0, 0.0, 0.0), 1.7)
    return TrajectoryProblem(robot, reference, 0.1, constraints=(zone,), **kw)


# --- Fig. 7 -----------------------------------------------------------------------------------


def test_fig7_constraint_in_configuration_space(planar):
    # [1 0] p ≤ 1.7  ⇔  cos θ1 + cos(θ1 + θ2) ≤ 1.7 (Section V-C).
    rng = np.random.default_rng(0)
    theta = rng.uniform(planar.limits.lower, planar.limits.upper, size=(3, 2))
    problem = fig7_problem(planar, theta)
    g = problem.linearize(theta).values[:, 0]
    expected = 1.7 - (np.cos(theta[1:, 0]) + np.cos(theta[1:, 0] + theta[1:, 1]))
    np.testing.assert_allclose(g, expected, atol=1e-12)


def test_fig7_convex_feasible_set_is_the_papers(planar):
    # Around r = (π/4, π/4) the paper derives
    #   √2/2 − √2/2 (θ1 − π/4) − (θ1 + θ2 − π/2) ≤ 1.7.
    r = np.full((3, 2), np.pi / 4)
    problem = fig7_problem(planar, r)
    cfs = problem.convex_feasible_set(r)
    A = cfs.A.toarray()
    rng = np.random.default_rng(1)
    for _ in range(20):
        theta = rng.uniform(-2.0, 2.0, size=2)
        paper_lhs = SQ2 - SQ2 * (theta[0] - np.pi / 4) - (theta[0] + theta[1] - np.pi / 2)
        for q in (1, 2):  # rows of steps 1 and 2
            x = r.copy()
            x[q] = theta
            ours = A[q - 1] @ x.reshape(-1) - cfs.lower[q - 1]  # ≥ 0 inside F(r)
            assert ours == pytest.approx(1.7 - paper_lhs, abs=1e-12)
    assert np.all(np.isinf(cfs.upper))


# --- derivatives ------------------------------------------------------------------------------


def _fd_jacobian(problem, x, eps=1e-6):
    base = problem.nonconvex_values(x)
    J = np.zeros((base.size, x.size))
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        J[:, i] = (problem.nonconvex_values(x + d) - problem.nonconvex_values(x - d)) / (2 * eps)
    return J


@pytest.mark.parametrize("with_payload", [False, True])
def test_collision_linearisation_matches_finite_differences(arm, with_payload):
    rng = np.random.default_rng(2)
    h = 3
    lo, hi = arm.limits.lower, arm.limits.upper
    ref = arm.neutral + rng.uniform(-0.6, 0.6, size=(h + 1, arm.nq))
    ref = np.clip(ref, lo, hi)
    centres = np.array([[0.45, 0.1, 0.45], [0.3, -0.3, 0.2]])
    pos = centres[None] + rng.normal(scale=0.05, size=(h + 1, 2, 3))
    payload = Payload(joint=arm.nq, a=np.array([0.14, 0.0, 0.0]), b=np.array([0.17, 0.0, 0.0]), radius=0.035)
    problem = TrajectoryProblem(arm, ref, 0.1, HumanPrediction(pos, np.array([0.06, 0.05])), d_min=0.05,
                                margin=0.02, payload=payload if with_payload else None)
    x = problem.initial_guess()
    lin = problem.linearize(x)
    analytic = problem.nonconvex_jacobian(lin).toarray()
    np.testing.assert_allclose(analytic, _fd_jacobian(problem, x), atol=1e-6)
    # Columns of the fixed start pose θ^0 are structurally zero.
    assert np.all(analytic[:, : arm.nq] == 0.0)
    assert problem.rows_per_step == (7 if with_payload else 6) * 2


@pytest.mark.parametrize("with_payload", [False, True])
def test_capsule_constraints_place_the_capsules_of_robot_kinematics(arm, with_payload):
    """The batched Pinocchio pass puts every capsule (and the payload) where ``RobotModel.kinematics`` does."""
    rng = np.random.default_rng(3)
    h = 4
    theta = np.clip(arm.neutral + rng.uniform(-1.0, 1.0, size=(h, arm.nq)), arm.limits.lower, arm.limits.upper)
    pos = rng.uniform([0.2, -0.5, 0.0], [0.7, 0.5, 0.6], size=(h + 1, 2, 3))
    radius = np.array([0.06, 0.1])
    payload = Payload(joint=arm.nq, a=np.array([0.14, 0.0, 0.0]), b=np.array([0.17, 0.0, 0.02]), radius=0.035)
    payload = payload if with_payload else None
    caps = np.arange(1, arm.n_capsules + with_payload)
    collision = CapsuleSphereCollision(arm, HumanPrediction(pos, radius), 0.07, caps, payload)
    table = CapsuleAbovePlane(arm, caps, 0.1, 0.02, payload)
    values, _ = collision.evaluate(theta)
    above, _ = table.evaluate(theta)
    for q in range(h):
        c = arm.kinematics(theta[q], np.zeros(arm.nq), payload).capsules
        d, _ = capsule_sphere_distance(c.a[caps, None], c.b[caps, None], c.radius[caps, None], pos[q + 1][None], radius)
        np.testing.assert_allclose(values[q], (d - 0.07).reshape(-1), atol=1e-12)
        z = np.stack([c.a[caps, 2], c.b[caps, 2]], axis=1).reshape(-1) - np.repeat(c.radius[caps], 2)
        np.testing.assert_allclose(above[q], z - 0.1 - 0.02, atol=1e-12)


def test_capsule_constraints_share_one_pinocchio_pass_per_iterate(arm, monkeypatch):
    """Both capsule constraints at one iterate cost one pass; a new iterate or another thread gets its own."""
    import threading

    import planners._poses as poses

    calls = []
    real = poses.pin.computeJointJacobians
    monkeypatch.setattr(poses.pin, "computeJointJacobians", lambda *a: calls.append(1) or real(*a))
    h = 3
    theta = arm.neutral + np.random.default_rng(11).uniform(-0.3, 0.3, size=(h, arm.nq))  # not seen before
    caps = np.arange(1, arm.n_capsules)
    pos = np.tile([[[0.5, 0.0, 0.3]]], (h + 1, 1, 1))
    collision = CapsuleSphereCollision(arm, HumanPrediction(pos, np.array([0.1])), 0.07, caps)
    table = CapsuleAbovePlane(arm, caps, 0.1, 0.02)
    first = collision.evaluate(theta)
    table.evaluate(theta)
    assert len(calls) == h
    moved = theta + 0.05
    changed = collision.evaluate(moved)
    table.evaluate(moved)
    assert len(calls) == 2 * h and not np.allclose(changed[0], first[0])
    out = []
    worker = threading.Thread(target=lambda: out.append(poses.JointPoses.of(arm)))
    worker.start()
    worker.join()
    assert out[0] is not poses.JointPoses.of(arm)


def test_cost_is_eq22a_and_its_gradient(arm):
    rng = np.random.default_rng(3)
    h, ts, w1, w2 = 4, 0.1, 2.0, 1e-3
    ref = arm.neutral + rng.uniform(-0.2, 0.2, size=(h + 1, arm.nq))
    ref[0] = arm.neutral
    v0 = rng.uniform(-0.5, 0.5, size=arm.nq)
    S = rng.uniform(0.5, 1.5, size=(h + 1, arm.nq))
    problem = TrajectoryProblem(arm, ref, ts, w1=w1, w2=w2, S=S, velocity0=v0)
    theta = ref + rng.normal(scale=0.05, size=ref.shape)
    acc = (theta[2:] - 2 * theta[1:-1] + theta[:-2]) / ts**2
    acc0 = (theta[1] - theta[0] - ts * v0) / ts**2
    expected = w1 * np.sum(S * (theta - ref) ** 2) + w2 * (np.sum(acc**2) + np.sum(acc0**2))
    assert problem.cost(theta) == pytest.approx(expected, rel=1e-12)
    x = theta.reshape(-1)
    g = problem.cost_gradient(x)
    eps = 1e-6
    fd = np.array([(problem.cost(x + eps * e) - problem.cost(x - eps * e)) / (2 * eps) for e in np.eye(x.size)])
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6)


def test_acceleration_operator_is_second_difference():
    A = acceleration_operator(3, 1, 0.5).toarray()
    np.testing.assert_allclose(A, np.array([[1, -2, 1, 0], [0, 1, -2, 1]]) / 0.25)


def test_velocity_rows_and_bounds(arm):
    h, ts = 3, 0.1
    ref = np.repeat(arm.neutral[None], h + 1, axis=0)
    problem = TrajectoryProblem(arm, ref, ts, fix_end=True)
    A, lo, hi = problem.linear_constraints()
    assert A.shape == (h * arm.nq, (h + 1) * arm.nq)
    np.testing.assert_allclose(hi, np.tile(ts * arm.limits.velocity, h))
    blo, bhi = problem.variable_bounds()
    np.testing.assert_array_equal(blo[: arm.nq], bhi[: arm.nq])  # θ^0 = r^0
    np.testing.assert_array_equal(blo[-arm.nq :], bhi[-arm.nq :])  # θ^h = r^h
    x = ref.copy()
    x[1, 0] += 2 * ts * arm.limits.velocity[0]  # a step twice too fast, in and out
    assert problem.max_violation(x) == pytest.approx(ts * arm.limits.velocity[0], rel=1e-9)
    assert problem.max_violation(ref) == 0.0


def test_constant_velocity_prediction():
    est = HumanEstimate(("human/left_hand", "human/right_hand"), np.array([[0.5, 0.0, 0.5], [0.5, 0.2, 0.5]]),
                        np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -2.0]]), np.array([0.06, 0.05]), np.array([0.01, 0.0]))
    bounds = HumanBounds(workspace_low=(-1.0, -1.0, 0.2), workspace_high=(1.0, 1.0, 1.5))
    pred = HumanPrediction.constant_velocity(est, 4, 0.1, bounds)
    np.testing.assert_allclose(pred.position[:, 0, 1], 0.1 * np.arange(5))
    np.testing.assert_allclose(pred.position[:, 1, 2], np.maximum(0.5 - 0.2 * np.arange(5), 0.2))  # clipped
    np.testing.assert_allclose(pred.radius, [0.07, 0.05])  # + uncertainty
    right = HumanPrediction.constant_velocity(est, 2, 0.1, parts=["human/right_hand"])
    assert right.position.shape == (3, 1, 3) and right.names == ("human/right_hand",)


# --- bad input --------------------------------------------------------------------------------


def test_horizon_below_two_is_rejected(arm):
    with pytest.raises(ProblemError, match="h must be ≥ 2"):
        TrajectoryProblem(arm, np.repeat(arm.neutral[None], 2, axis=0), 0.1)
    with pytest.raises(ProblemError, match="horizon must be an integer ≥ 2"):
        HumanPrediction.static(np.zeros(3), 0.1, horizon=1)


def test_wrong_reference_shape_is_rejected(arm):
    with pytest.raises(ProblemError, match=r"shape \(h\+1, 6\)"):
        TrajectoryProblem(arm, np.zeros((5, 2)), 0.1)


def test_nan_in_prediction_is_rejected(arm):
    pos = np.zeros((4, 1, 3))
    pos[2, 0, 1] = np.nan
    with pytest.raises(ProblemError, match=r"NaN/inf at steps \[2\]"):
        HumanPrediction(pos, np.array([0.05]))
    est = HumanEstimate(("human/right_hand",), np.zeros((1, 3)), np.full((1, 3), np.nan), np.array([0.05]))
    with pytest.raises(ProblemError, match="velocity must be finite"):
        HumanPrediction.constant_velocity(est, 3, 0.1)


def test_prediction_shape_and_horizon_mismatch(arm):
    with pytest.raises(ProblemError, match=r"shape \(h\+1, n_parts, 3\)"):
        HumanPrediction(np.zeros((4, 3)), np.array([0.05]))
    with pytest.raises(ProblemError, match=r"radius must have shape \(1,\)"):
        HumanPrediction(np.zeros((4, 1, 3)), np.array([0.05, 0.05]))
    ref = np.repeat(arm.neutral[None], 4, axis=0)
    with pytest.raises(ProblemError, match="prediction must cover the reference's horizon h = 3"):
        TrajectoryProblem(arm, ref, 0.1, HumanPrediction.static(np.zeros(3), 0.05, horizon=5))


def test_infeasible_start_is_rejected(arm):
    ref = np.repeat(arm.neutral[None], 4, axis=0)
    ref[0, 1] = arm.limits.upper[1] + 0.1
    with pytest.raises(InfeasibleStartError, match=r"r\^0 \(the start pose\) must lie within the joint limits"):
        TrajectoryProblem(arm, ref, 0.1)
    far = np.repeat(arm.neutral[None], 4, axis=0)
    far[-1, 0] += 2.5  # 2.5 rad in 0.3 s
    with pytest.raises(InfeasibleStartError, match="not reachable"):
        TrajectoryProblem(arm, far, 0.1, fix_end=True)
    assert issubclass(InfeasibleStartError, ValueError)


def test_bad_scalars_and_trajectories(arm):
    ref = np.repeat(arm.neutral[None], 4, axis=0)
    with pytest.raises(ProblemError, match="ts must be a positive finite number"):
        TrajectoryProblem(arm, ref, 0.0)
    with pytest.raises(ProblemError, match="w2 must be a finite number ≥ 0"):
        TrajectoryProblem(arm, ref, 0.1, w2=-1.0)
    with pytest.raises(ProblemError, match="velocity0 must be a finite"):
        TrajectoryProblem(arm, ref, 0.1, velocity0=np.zeros(3))
    problem = TrajectoryProblem(arm, ref, 0.1)
    with pytest.raises(ProblemError, match=r"trajectory must have shape \(24,\) or \(4, 6\)"):
        problem.cost(np.zeros(7))
    with pytest.raises(ProblemError, match="trajectory must be finite"):
        problem.cost(np.full(24, np.nan))


def test_upper_triangle_and_structure_match_scipy(arm):
    import scipy.sparse as sp

    ref = np.linspace(arm.neutral, arm.neutral + 0.3, 8)
    pred = HumanPrediction.static(np.array([[0.9, 0.0, 0.5]]), 0.06, 7)
    problem = TrajectoryProblem(arm, ref, 0.1, pred, velocity0=np.full(arm.nq, 0.1))
    upper = problem.quadratic_cost_upper
    expected = sp.triu(problem.quadratic_cost().P, format="csc")
    expected.sort_indices()
    assert upper.has_sorted_indices
    np.testing.assert_array_equal(upper.indptr, expected.indptr)
    np.testing.assert_array_equal(upper.indices, expected.indices)
    np.testing.assert_allclose(upper.data, expected.data)
    again = TrajectoryProblem(arm, ref + 0.01, 0.1, pred, velocity0=np.zeros(arm.nq))
    assert again.structure == problem.structure  # one OSQP workspace serves both
    assert TrajectoryProblem(arm, ref, 0.1, None).structure != problem.structure
