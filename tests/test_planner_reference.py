"""Pick-and-place references (Section VII-B) and the tracking controller."""

import numpy as np
import pytest

from planners import Plan, ProblemError, TrajectoryTracker, linear_reference, pick_place_reference
from rsis_gym.tasks.pick_place import SUCTION, Phase


def test_linear_reference_horizon_is_T_over_ts():
    q0, q1 = np.zeros(2), np.array([1.0, -2.0])
    r, reaches = linear_reference(q0, q1, duration=1.0, ts=0.1)
    assert r.shape == (11, 2) and reaches
    np.testing.assert_allclose(r[0], q0)
    np.testing.assert_allclose(r[-1], q1)
    np.testing.assert_allclose(np.diff(r, axis=0), np.full((10, 2), [0.1, -0.2]))
    # A long motion is truncated (rolling horizon); a tiny one still gets h = 2.
    r, reaches = linear_reference(q0, q1, duration=5.0, ts=0.1, max_horizon=20)
    assert r.shape == (21, 2) and not reaches
    np.testing.assert_allclose(r[-1], 0.4 * q1)
    r, reaches = linear_reference(q0, q0, duration=0.0, ts=0.1)
    assert r.shape == (3, 2) and reaches


def test_pick_place_reference_ends_at_the_ik_pose(arm):
    q = arm.neutral.copy()
    goal = np.array([0.5, -0.3, 0.17])
    ref = pick_place_reference(arm, q, Phase.APPROACH, goal, ts=0.1, speed=0.25, max_horizon=100)
    np.testing.assert_allclose(ref.trajectory[0], q)
    assert ref.reaches_goal
    np.testing.assert_allclose(ref.trajectory[-1], ref.goal_q)
    tip = arm.frame_position(ref.goal_q, "robot/tcp")
    assert np.linalg.norm(tip - goal) < 1e-3
    distance = np.linalg.norm(goal - arm.frame_position(q, "robot/tcp"))
    assert ref.duration >= distance / 0.25 - 1e-9
    assert ref.horizon == int(np.ceil(ref.duration / 0.1 - 1e-9))
    assert ref.suction is bool(SUCTION[Phase.APPROACH])
    assert pick_place_reference(arm, q, Phase.LIFT, goal).suction is True


def test_reference_bad_input(arm):
    with pytest.raises(ProblemError, match="pick-and-place phase in 1…8"):
        pick_place_reference(arm, arm.neutral, 9, np.zeros(3))
    with pytest.raises(ProblemError, match="goal_position must be a finite"):
        pick_place_reference(arm, arm.neutral, 1, np.array([np.nan, 0, 0]))
    with pytest.raises(ProblemError, match=r"q must be a finite \(6,\) joint vector"):
        pick_place_reference(arm, np.zeros(2), 1, np.zeros(3))
    with pytest.raises(ProblemError, match="speed must be a positive"):
        pick_place_reference(arm, arm.neutral, 1, np.array([0.5, 0.0, 0.3]), speed=0.0)


def test_plan_sampling_uses_finite_differences():
    traj = np.array([[0.0], [0.1], [0.3], [0.6]])
    plan = Plan(start_time=1.0, ts=0.1, trajectory=traj)
    pos, vel, acc = plan.sample(1.2)  # at knot 2
    assert pos[0] == pytest.approx(0.3)
    assert vel[0] == pytest.approx(2.5)  # between segment velocities 2 and 3
    assert acc[0] == pytest.approx(10.0)  # (0.6 − 2·0.3 + 0.1)/0.01
    for t, expected in ((0.5, 0.0), (2.0, 0.6)):  # before the start / after the end: hold
        pos, vel, acc = plan.sample(t)
        assert pos[0] == expected and vel[0] == 0.0 and acc[0] == 0.0


def test_tracker_follows_a_plan():
    # Double integrator θ̈ = u, started off the plan: the tracking error decays.
    ts, dt = 0.1, 0.005
    t_knots = np.arange(31) * ts
    traj = np.stack([np.sin(t_knots), 0.5 * t_knots], axis=1)
    plan = Plan(0.0, ts, traj)
    tracker = TrajectoryTracker(kp=100.0, kd=20.0)
    q, dq = np.array([0.1, -0.1]), np.zeros(2)
    for k in range(int(2.5 / dt)):
        u = tracker.acceleration(plan, k * dt, q, dq)
        q, dq = q + dt * dq + 0.5 * dt**2 * u, dq + dt * u
    pos, _, _ = plan.sample(2.5)
    assert np.abs(q - pos).max() < 5e-3
    action = tracker.action(plan, 0.0, np.array([5.0, 5.0]), np.zeros(2), np.array([10.0, 10.0]))
    np.testing.assert_array_equal(action, [-1.0, -1.0])  # saturated to the box


def test_plan_and_tracker_bad_input():
    with pytest.raises(ProblemError, match="finite"):
        Plan(0.0, 0.1, np.array([[0.0], [np.nan]]))
    with pytest.raises(ProblemError, match="ts must be a positive"):
        Plan(0.0, 0.0, np.zeros((3, 1)))
    with pytest.raises(ProblemError, match="kp and kd must be finite"):
        TrajectoryTracker(kp=-1.0)
