"""The certified stop (shields.stop) and the compiled kinematics it runs on (shields._fk)."""

import numpy as np
import pytest

from rsis_gym.geometry import segment_point
from rsis_gym.robot import RobotModel
from rsis_gym.state import HumanBounds, HumanEstimate
from shields._fk import capsule_axes, chain_from_pinocchio, joint_frames, lever_arms, origin_jacobian, robot_kinematics
from shields.core import SafeSetAlgorithm
from shields.stop import braking_input, verify_trajectory

ROBOTS = ["planar2link", "lrmate200id7l"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return RobotModel.load(request.param)


def _table(robot):
    table = robot._capsule_table(None)
    local = np.ascontiguousarray(np.transpose(table.local[:, :3, :], (0, 2, 1)))
    return np.array(table.joints, dtype=np.int64), local, table.support


def test_compiled_kinematics_equal_pinocchio(robot):
    chain = chain_from_pinocchio(robot.pin_model)
    joints, local, _ = _table(robot)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(robot.limits.lower, robot.limits.upper)
        dq = rng.uniform(-robot.limits.velocity, robot.limits.velocity)
        kin = robot.kinematics(q, dq)
        R, o, z = joint_frames(q, *chain)
        a, b = capsule_axes(R, o, joints, local)
        np.testing.assert_allclose(a, kin.capsules.a, atol=1e-12)
        np.testing.assert_allclose(b, kin.capsules.b, atol=1e-12)
        J = origin_jacobian(o, z, chain.dof, robot.nq)
        np.testing.assert_allclose(J[:6], kin.jacobians[:6], atol=1e-12)
        assert not J[6:].any()
        # With J̇ (the shield's per-step kinematics): Pinocchio's computeJointJacobiansTimeVariation.
        a2, b2, J2 = robot_kinematics(q, dq, *chain, joints, local, robot.nq)
        np.testing.assert_array_equal(a2, a)
        np.testing.assert_array_equal(b2, b)
        np.testing.assert_allclose(J2, kin.jacobians, atol=1e-12)


def test_lever_arms_bound_every_point_speed(robot):
    chain = chain_from_pinocchio(robot.pin_model)
    joints, local, support = _table(robot)
    lever = lever_arms(chain, joints, local, support)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(robot.limits.lower, robot.limits.upper)
        dq = rng.uniform(-robot.limits.velocity, robot.limits.velocity)
        kin = robot.kinematics(q, dq)
        cap = rng.integers(0, robot.n_capsules)
        s = rng.uniform()
        x = kin.capsules.a[cap] + s * (kin.capsules.b[cap] - kin.capsules.a[cap])
        speed = np.linalg.norm(kin.point_velocity(np.array(cap), x))
        bound = np.abs(dq) @ lever[cap]
        assert speed <= bound + 1e-12
        worst = max(worst, speed / max(bound, 1e-12))
    assert worst > 0.3  # the bound is not vacuous


def test_braking_law_stops_and_is_time_consistent():
    u_bar, dt = np.array([25.0, 21.0, 28.0]), 0.05
    dq = np.array([6.0, -3.0, 0.2])
    trace = [dq]
    for _ in range(20):
        dq = dq + dt * braking_input(dq, u_bar, dt)
        dq[np.abs(dq) < 1e-12] = 0.0
        trace.append(dq)
    assert not trace[-1].any()
    assert all(np.all(np.abs(b) <= np.abs(a) + 1e-12) for a, b in zip(trace, trace[1:]))  # monotone
    assert np.all(np.abs(braking_input(np.array([6.0, -3.0, 0.2]), u_bar, dt)) <= u_bar)


def _verify(shield, q, dq, u, hands, velocity=None, dt=0.05, goal=None, bounds=None):
    bounds = bounds or HumanBounds(keep_out_radius=0.3)
    model = shield._stop_model
    joints, local, radius, lever, tool, _, _, links = model.arrays(None)
    c = shield._chain
    hands = np.atleast_2d(np.asarray(hands, dtype=float))
    vel = np.zeros_like(hands) if velocity is None else np.atleast_2d(np.asarray(velocity, dtype=float))
    goal = np.zeros(len(hands), dtype=bool) if goal is None else np.asarray(goal)
    return verify_trajectory(
        np.asarray(q, float), np.asarray(dq, float), np.asarray(u, float), dt, shield.robot.limits.acceleration, 2,
        c.parent, c.rot, c.trans, c.axis, c.dof, joints, local, radius, lever, tool, hands, vel,
        np.full(len(hands), 0.06), goal, np.full(len(hands), bounds.max_acceleration),
        np.full(len(hands), bounds.max_speed), np.full(len(hands), -np.inf), bounds.keep_out_radius,
        bounds.keep_out_height, 0.005, np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), 0.02, 0.25, links,
        float(shield.params.stop_creep))


@pytest.fixture(scope="module")
def arm_shield():
    return SafeSetAlgorithm(RobotModel.load("lrmate200id7l"), d_min=0.05)


def test_stop_verifies_a_far_hand_and_refuses_a_near_one(arm_shield):
    robot = arm_shield.robot
    q, dq = robot.neutral, np.full(robot.nq, 2.0)
    u = np.zeros(robot.nq)
    tcp = robot.frame_position(q, "robot/tcp")
    ok, clearance, *_ = _verify(arm_shield, q, dq, u, tcp + [3.0, 0, 0])
    assert ok and clearance > 1.0
    ok, clearance, *_ = _verify(arm_shield, q, dq, u, tcp + [0.2, 0, 0])
    assert not ok and clearance < 0


def test_robot_at_rest_is_never_refused(arm_shield):
    """Contact with a robot at standstill is the guarantee's allowed case: nothing moves, nothing to verify."""
    robot = arm_shield.robot
    q = robot.neutral
    tcp = robot.frame_position(q, "robot/tcp")
    ok, clearance, *_ = _verify(arm_shield, q, np.zeros(robot.nq), np.zeros(robot.nq), tcp)
    assert ok and clearance == np.inf


def test_goal_hand_may_meet_the_tool_only(arm_shield):
    robot = arm_shield.robot
    q, dq = robot.neutral, np.zeros(robot.nq)
    u = np.zeros(robot.nq)
    u[0] = 1.0  # a slow turn of the base joint
    tcp = robot.frame_position(q, "robot/tcp")
    below = tcp + [0.0, 0.0, -0.07]  # the tool points down at neutral
    assert not _verify(arm_shield, q, dq, u, below)[0]
    assert _verify(arm_shield, q, dq, u, below, goal=[True])[0]
    assert not _verify(arm_shield, q, np.full(robot.nq, 1.0), u, below, goal=[True])[0]  # but not fast
    kin = robot.kinematics(q, dq)
    k = robot.capsule_names.index("robot/link4")
    forearm = 0.25 * kin.capsules.a[k] + 0.75 * kin.capsules.b[k]  # outside the keep-out cylinder
    assert not _verify(arm_shield, q, dq, u, forearm + [0, 0, 0.12], goal=[True])[0]


def test_verified_trajectory_keeps_clear_of_sampled_reachable_sets(arm_shield):
    """Dense-time check: along a verified trajectory, no capsule comes within reach of the hand's reachable ball."""
    robot = arm_shield.robot
    rng = np.random.default_rng(3)
    bounds = HumanBounds(keep_out_radius=1e-3)  # no keep-out clipping: every capsule point is guarded
    a_max, v_max = bounds.max_acceleration, bounds.max_speed
    t_top = v_max / a_max
    dt, checked = 0.05, 0
    lim = robot.limits
    for _ in range(150):
        q = rng.uniform(0.5 * lim.lower, 0.5 * lim.upper)
        dq = rng.uniform(-0.5, 0.5, robot.nq) * lim.velocity
        u = rng.uniform(-1, 1, robot.nq) * lim.acceleration
        u = np.clip(u, (-lim.velocity - dq) / dt, (lim.velocity - dq) / dt)
        kin = robot.kinematics(q, dq)
        hand = kin.capsules.b[-1] + rng.normal(size=3) * 0.6
        ok, *_ = _verify(arm_shield, q, dq, u, hand, bounds=bounds)
        if not ok:
            continue
        checked += 1
        # Integrate the same trajectory finely and compare with the hand's reach.
        theta, vel, t = q.copy(), dq.copy(), 0.0
        acc = u
        fine = dt / 40
        while True:
            for _ in range(40):
                a, b = robot.kinematics(theta, vel).capsules[:2]
                moving = np.arange(1, robot.n_capsules)
                d = segment_point(a[moving], b[moving], hand).distance - robot.capsule_radius[moving] - 0.06
                reach = 0.5 * a_max * t * t if t < t_top else v_max * t - 0.5 * v_max * t_top
                assert np.all(d > reach - 1e-9)
                theta = theta + vel * fine + 0.5 * acc * fine**2
                vel = vel + acc * fine
                t += fine
            acc = braking_input(vel, lim.acceleration, dt)
            if not np.abs(vel).max() > 1e-9:
                break
    assert checked > 15


def test_fail_closed_on_a_bad_human_estimate(arm_shield):
    from rsis_gym.state import ControllerView

    robot = arm_shield.robot
    dq = np.full(robot.nq, 0.5)
    good = dict(names=("h",), position=np.array([[2.0, 0, 0.5]]), velocity=np.zeros((1, 3)), radius=np.array([0.06]))
    for bad in (dict(radius=np.array([-0.06])), dict(uncertainty=np.array([np.nan])),
                dict(position=np.array([[np.nan, 0, 0]])), dict(velocity=np.array([[np.inf, 0, 0]])),
                dict(uncertainty=np.array([-0.1]))):
        human = HumanEstimate(**{**good, **bad})
        view = ControllerView(robot.neutral, dq, human, HumanBounds(keep_out_radius=0.3), 0.05)
        u, diag = arm_shield.filter(view, np.ones(robot.nq))
        assert diag.status == "stop", bad
        np.testing.assert_allclose(u, braking_input(dq, robot.limits.acceleration, 0.05))


def test_braking_from_any_admissible_input_stays_within_the_joint_limits(arm_shield):
    """The interval the shield projects into (Γ pulled in by ū t_s²/8) leaves the held braking law room to stop."""
    from shields.joint_limits import joint_limit_interval

    robot = arm_shield.robot
    lim, dt = robot.limits, 0.05
    rng = np.random.default_rng(5)
    worst = np.inf
    for _ in range(400):
        q = rng.uniform(lim.lower, lim.upper)
        dq = rng.uniform(-1, 1, robot.nq) * lim.velocity
        lo, hi = joint_limit_interval(q, dq, arm_shield._braking_limits(dt), dt)
        if np.any(lo == hi):  # not viable (the hardest braking is returned): nothing to promise
            continue
        u = rng.uniform(lo, hi)
        theta, vel, acc = q.copy(), dq.copy(), u
        for _ in range(200):
            for tau in np.linspace(0, dt, 11)[1:]:
                worst = min(worst, np.min(theta + vel * tau + 0.5 * acc * tau**2 - lim.lower),
                            np.min(lim.upper - (theta + vel * tau + 0.5 * acc * tau**2)))
            theta, vel = theta + vel * dt + 0.5 * acc * dt * dt, vel + acc * dt
            vel[np.abs(vel) < 1e-12] = 0.0
            acc = braking_input(vel, lim.acceleration, dt)
            if not vel.any():
                break
    assert worst >= -1e-9


def test_window_speed_is_the_tools_top_point_speed_at_the_sample(arm_shield):
    from shields.stop import _window_speed

    robot = arm_shield.robot
    chain = arm_shield._chain
    joints, local, _, lever, tool, *_ = arm_shield._stop_model.arrays(None)
    c = int(np.flatnonzero(tool)[0])
    k = robot.capsule_names.index("robot/tool")
    rng = np.random.default_rng(7)
    lim = robot.limits
    for _ in range(50):
        q = rng.uniform(lim.lower, lim.upper)
        dq = rng.uniform(-1, 1, robot.nq) * lim.velocity
        R, o, z = joint_frames(q, *chain)
        a, b = capsule_axes(R, o, joints, local)
        speed = _window_speed(a[c], b[c], dq, np.zeros(robot.nq), 0.0, 0.025, chain.parent, o, z, chain.dof, joints[c])
        kin = robot.kinematics(q, dq)
        points = np.linspace(kin.capsules.a[k], kin.capsules.b[k], 7)
        exact = max(np.linalg.norm(kin.point_velocity(np.array(k), p)) for p in points)
        assert speed == pytest.approx(exact, rel=1e-9)


def test_a_refused_input_is_scaled_down_before_braking():
    """The stop executes the largest verified fraction of a refused input; a robot at rest is not kept there."""
    from rsis_gym.state import ControllerView

    shield = SafeSetAlgorithm(RobotModel.load("lrmate200id7l"), d_min=0.05, sources=[])  # the stop alone
    robot = shield.robot
    q, dq = robot.neutral, np.zeros(robot.nq)
    u = robot.limits.acceleration.copy()  # every joint at full acceleration
    tcp = robot.frame_position(q, "robot/tcp")
    bounds = HumanBounds(keep_out_radius=0.3)
    for gap in np.linspace(0.05, 0.8, 76):  # a hand at rest that the full input's sweep reaches, a quarter's not
        hand = tcp + [gap, 0.0, 0.0]
        if not _verify(shield, q, dq, u, hand, bounds=bounds)[0] and _verify(shield, q, dq, 0.25 * u, hand,
                                                                               bounds=bounds)[0]:
            break
    else:
        pytest.fail("no hand position separates the full input from a quarter of it")
    view = ControllerView(q, dq, HumanEstimate(("h",), hand[None], np.zeros((1, 3)), np.array([0.06])), bounds, 0.05)
    out, diag = shield.filter(view, u)
    assert diag.ssa_status == "inactive" and diag.status == "stop" and "of SSA's input" in diag.path
    assert 0 < np.abs(out).max() < np.abs(u).max()  # it moves, gentler
    np.testing.assert_allclose(out / u, out[0] / u[0])  # along the refused input (braking at rest is 0)
    assert _verify(shield, q, dq, out, hand, bounds=bounds)[0]  # what runs is verified
    close = ControllerView(q, dq, HumanEstimate(("h",), (tcp + [0.02, 0, 0])[None], np.zeros((1, 3)),
                                                np.array([0.06])), bounds, 0.05)
    out, diag = shield.filter(close, u)  # nothing verified: brake (at rest, stay)
    assert diag.status == "stop" and diag.path == "certified stop" and not out.any()


def test_the_stop_allows_for_a_residual_creep_after_braking(arm_shield):
    """A hand that could reach the arm just after it stops in the model refuses the input when A3's creep is allowed."""
    robot = arm_shield.robot
    q, dq = robot.neutral, np.zeros(robot.nq)
    u = np.zeros(robot.nq)
    u[0] = 10.0  # one period of base rotation, then braking
    tcp = robot.frame_position(q, "robot/tcp")
    results = []
    for gap in np.linspace(0.05, 0.6, 56):
        hand = tcp + [gap, 0.0, 0.0]
        plain = SafeSetAlgorithm(robot, d_min=0.05, stop_creep=0.0)
        results.append((_verify(plain, q, dq, u, hand)[0], _verify(arm_shield, q, dq, u, hand)[0]))
    assert all(plain or not creep for plain, creep in results)  # the creep period only adds checks
    assert any(plain and not creep for plain, creep in results)  # and it matters somewhere
