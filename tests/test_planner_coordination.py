"""The two layers agree: the planner's model of the shield's standoff, per-step clearances, the cone
constraint, and a tracker that does not brake when a new plan arrives."""

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401  (registers the envs)
from planners import CFS, FrameCone, HumanPrediction, Plan, ProblemError, RSISPolicy, TrajectoryProblem
from planners.coordination import PartBounds, ShieldStandoff
from planners.problem import CapsuleSphereCollision
from rsis_gym.geometry import segment_point
from rsis_gym.state import ControllerView, HumanEstimate

#: A conservative index (the 6-DOF arm's defaults before the certified stop): its 0.5 m standoff
#: from a hand at rest is what the geometry of these tests is laid out for, and where the
#: planner's model of the shield matters most. ``test_defaults_*`` check the default index.
CONSERVATIVE = dict(k_phi=0.8, D_offset=0.1, eta=0.1)


@pytest.fixture(scope="module")
def shielded():
    import shields

    return shields.SafeSetShield(gym.make("rsis/PickPlace-v0", human="waypoints"), **CONSERVATIVE)


def test_defaults_standoff_is_the_default_shields():
    import shields

    env = shields.SafeSetShield(gym.make("rsis/PickPlace-v0", human="waypoints"))
    standoff = ShieldStandoff.from_env(env)
    p, bounds, dt = env.algorithm.params, env.unwrapped.core.bounds, env.unwrapped.control_dt
    travel, w1 = bounds.max_acceleration * dt * dt / 2, bounds.max_acceleration * dt  # a lunge from rest
    rest = float(standoff.distance(0.0))
    # At rest the next-sample row holds with equality: D − (d − travel)² + k_φ w₁ = −η t_s.
    assert p.D - (rest - travel) ** 2 + p.k_phi * w1 == pytest.approx(-p.eta * dt, abs=1e-9)
    assert rest < 0.3  # the permissive default: 0.24 m on PickPlace


def test_per_part_standoff_is_what_the_shields_rows_assume_for_each_part():
    """With the body's part bounds the planner's standoff follows each part, as the shield's rows do."""
    import shields

    env = shields.SafeSetShield(gym.make("rsis/PickPlace-v0", human_model="body"))
    env.reset(seed=0)
    standoff = ShieldStandoff.from_env(env)
    est = env.unwrapped.core.controller_view().human
    parts = PartBounds.from_estimate(est)
    assert parts is not None and len(parts.max_speed) == len(est.names)
    w = np.zeros((3, len(est.names)))
    d = standoff.distance(w, 0.0, parts)
    hand = est.names.index("human/right_hand")
    elbow = est.names.index("human/right_forearm/0")
    torso = est.names.index("human/torso/0")
    np.testing.assert_allclose(d[:, hand], standoff.distance(0.0))  # a hand at rest: the hands' standoff
    assert np.all(d[:, elbow] > d[:, hand])  # the elbow may move faster than its hand
    p, dt = env.algorithm.params, env.unwrapped.control_dt
    np.testing.assert_allclose(d[:, torso], np.sqrt(p.D + p.eta * dt))  # a fixed part: no travel, no lunge
    # Uniform hand bounds and no speed profile are the hands' standoff, exactly.
    n = len(est.names)
    b = env.unwrapped.core.bounds
    uniform = PartBounds(np.full(n, b.max_speed), np.full(n, b.max_acceleration), np.full(n, -np.inf))
    w = np.linspace(-2.0, 2.0, 3 * n).reshape(3, n)
    np.testing.assert_array_equal(standoff.distance(w, 0.1, uniform), standoff.distance(w, 0.1))
    np.testing.assert_array_equal(standoff.approach_speed(0.4, w, uniform), standoff.approach_speed(0.4, w))
    hands = gym.make("rsis/PickPlace-v0")
    hands.reset(seed=0)
    assert PartBounds.from_estimate(hands.unwrapped.core.controller_view().human) is None


def test_standoff_is_read_from_the_shield_in_the_wrapper_chain(shielded):
    standoff = ShieldStandoff.from_env(shielded)
    params = shielded.algorithm.params
    assert standoff is not None and standoff.D == pytest.approx(params.D) and standoff.k_phi == params.k_phi
    assert standoff.control_dt == shielded.unwrapped.control_dt
    assert ShieldStandoff.from_env(gym.make("rsis/PickPlace-v0")) is None  # no shield: nothing to respect
    assert RSISPolicy(shielded).standoff == standoff
    assert RSISPolicy(shielded, shield_standoff=False).standoff is None
    # Monotone in both approach speeds; a receding hand may be followed closely.
    d = standoff.distance(np.array([-0.5, 0.0, 0.5]))
    assert d[0] < d[1] < d[2] and 0.4 < d[1] < 0.7
    assert standoff.distance(0.0, 0.2) > d[1]


@pytest.mark.parametrize("approach", [0.0, 0.4])
def test_shield_accepts_rest_outside_the_standoff_and_acts_inside(shielded, arm, approach):
    """The planner's ``d_s(w, 0)`` is where the sampled shield starts to act on an arm at rest."""
    alg = shielded.algorithm
    bounds = shielded.unwrapped.core.bounds
    dt = shielded.unwrapped.control_dt
    standoff = ShieldStandoff.from_env(shielded)
    q = arm.neutral.copy()
    kin = arm.kinematics(q, np.zeros(arm.nq))
    caps = [i for i, n in enumerate(arm.capsule_names) if n not in arm.static_capsules]
    radius = 0.06

    def surface(p):
        sp = segment_point(kin.capsules.a[caps], kin.capsules.b[caps], p)
        return float((sp.distance - kin.capsules.radius[caps] - radius).min())

    def hand_at(d):  # in front of the wrist, at the surface distance d
        lo, hi = 0.5, 2.0
        for _ in range(60):
            x = 0.5 * (lo + hi)
            lo, hi = (x, hi) if surface(np.array([x, 0.0, 0.76])) < d else (lo, x)
        return np.array([0.5 * (lo + hi), 0.0, 0.76])

    target = float(standoff.distance(approach))
    for offset, active in ((0.01, False), (-0.01, True)):
        p = hand_at(target + offset)
        velocity = np.array([-approach, 0.0, 0.0])  # towards the arm
        human = HumanEstimate(("human/right_hand",), p[None], velocity[None], np.array([radius]))
        view = ControllerView(q, np.zeros(arm.nq), human, bounds, dt)
        _, diag = alg.filter(view, np.zeros(arm.nq))
        assert diag.active is active, (approach, offset, diag)


def test_approach_speed_inverts_the_standoff(shielded):
    standoff = ShieldStandoff.from_env(shielded)
    for w in (-0.5, 0.0, 0.3):
        rest = float(standoff.distance(w))
        for d in (rest + 0.02, rest + 0.1, rest + 0.4):
            s = float(standoff.approach_speed(d, w))
            assert s > 0 and float(standoff.distance(w, s)) == pytest.approx(d, abs=1e-9)
        assert float(standoff.approach_speed(max(rest - 0.01, 0.0), w)) == 0.0  # inside: not even at rest
    speeds = standoff.approach_speed(np.array([0.6, 0.7, 0.9]))
    assert np.all(np.diff(speeds) > 0)


@pytest.mark.parametrize("factor, active", [(0.9, False), (1.1, True)])
def test_shield_accepts_an_approach_below_the_approach_speed_and_acts_above(shielded, arm, factor, active):
    """An arm closing in on a hand at rest at ``factor`` × ``approach_speed(d)``: accepted below, modified above."""
    alg = shielded.algorithm
    bounds = shielded.unwrapped.core.bounds
    dt = shielded.unwrapped.control_dt
    standoff = ShieldStandoff.from_env(shielded)
    q = arm.neutral.copy()
    hand = np.array([[1.25, 0.0, 0.76]])  # in front of the wrist, ~0.2 m outside the standoff
    human = HumanEstimate(("human/right_hand",), hand, np.zeros((1, 3)), np.array([0.06]))

    def index(dq):
        return alg._index(ControllerView(q, dq, human, bounds, dt), q, dq)

    rest = index(np.zeros(arm.nq))
    pair = int(np.argmin(rest.d))
    d = float(rest.d[pair])
    assert d > float(standoff.distance(0.0)) + 0.05
    unit = np.zeros(arm.nq)
    unit[1] = 1.0  # the shoulder swings the arm forward, towards the hand
    closing = -float(index(unit).d_dot[pair])
    assert closing > 0
    dq = unit * factor * float(standoff.approach_speed(d)) / closing
    _, diag = alg.filter(ControllerView(q, dq, human, bounds, dt), np.zeros(arm.nq))
    assert diag.active is active


def test_the_approach_envelope_creeps_towards_the_standoff(shielded):
    standoff = ShieldStandoff.from_env(shielded)
    rest = float(standoff.distance(0.0))
    start = np.array([0.6, 0.8, 1.5])
    env_ = standoff.approach_envelope(np.repeat(start[None], 20, axis=0), np.zeros((20, 3)), 0.1)
    assert np.all(np.diff(env_, axis=0) < 0) and np.all(env_ > rest)  # always closing in, never inside
    assert env_[-1, 0] - rest < 0.5 * (start[0] - rest)  # it gets most of the way within 2 s ...
    assert env_[0, 2] < start[2] - 0.1  # ... and a far hand does not slow the arm much
    # A hand that approaches: the envelope follows it in (the current pose's distance falls).
    falling = np.linspace(0.9, 0.7, 5)[:, None]
    assert np.all(standoff.approach_envelope(falling, np.full((5, 1), 0.4), 0.1) <= falling)


def test_per_step_clearance_and_prediction_duration(arm):
    human = HumanEstimate(("h",), np.array([[0.9, 0.0, 0.5]]), np.array([[-0.5, 0.0, 0.0]]), np.array([0.06]))
    pred = HumanPrediction.constant_velocity(human, 10, 0.1, duration=0.3)
    np.testing.assert_allclose(pred.position[3:, 0, 0], 0.9 - 0.15)  # stopped after 0.3 s
    ref = np.repeat(arm.neutral[None], 11, axis=0)
    k = 4
    clearance = np.full((10, 1), 0.1)
    clearance[3] = 0.5
    problem = TrajectoryProblem(arm, ref, 0.1, pred, clearance=clearance)
    plain = TrajectoryProblem(arm, ref, 0.1, pred, d_min=0.1)
    g, g0 = problem.linearize(problem.initial_guess()).values, plain.linearize(plain.initial_guess()).values
    np.testing.assert_allclose(np.delete(g, k - 1, axis=0), np.delete(g0, k - 1, axis=0))
    np.testing.assert_allclose(g[k - 1], g0[k - 1] - 0.4)
    per_capsule = CapsuleSphereCollision(arm, pred, np.zeros((10, 2, 1)), capsules=(3, 4))
    assert per_capsule.clearance.shape == (10, 2, 1)
    with pytest.raises(ProblemError, match="clearance must"):
        CapsuleSphereCollision(arm, pred, np.zeros((9, 1)))
    with pytest.raises(ProblemError, match="duration"):
        HumanPrediction.constant_velocity(human, 10, 0.1, duration=-1.0)


def test_frame_cone_gradient_and_cfs_keeps_the_tool_in_it(arm):
    from planners.ik import solve_ik

    top = np.array([0.5, -0.3, 0.05])
    q_goal = solve_ik(arm, top, arm.neutral)
    q_side = solve_ik(arm, top + np.array([0.0, 0.15, 0.02]), q_goal)  # beside the object, low
    cone = FrameCone(arm, "robot/tcp", top, radius=0.03, slope=0.5)
    theta = np.linspace(q_goal, q_side, 5)
    values, grads = cone.evaluate(theta)
    eps = 1e-6
    for q in range(5):
        for j in range(arm.nq):
            up, down = theta[q:q + 1].copy(), theta[q:q + 1].copy()
            up[0, j] += eps
            down[0, j] -= eps
            numeric = (cone.evaluate(up)[0][0, 0] - cone.evaluate(down)[0][0, 0]) / (2 * eps)
            assert grads[q, 0, j] == pytest.approx(numeric, abs=1e-4)
    assert values[0, 0] > 0 > values[-1, 0]
    # Descending onto the object with a hand coming from the side: without the cone the plan slides
    # the tool sideways at the object's height; with it, the tool backs off upwards.
    q_hover = solve_ik(arm, top + np.array([0.0, 0.0, 0.12]), q_goal)
    ref = np.linspace(q_hover, q_goal, 11)
    hand = HumanPrediction.static(np.array([[0.62, -0.3, 0.1]]), 0.06, 10)

    def tips(constraints):
        result = CFS().solve(TrajectoryProblem(arm, ref, 0.1, hand, d_min=0.05, margin=0.05, constraints=constraints))
        assert result.feasible
        p = np.array([arm.frame_position(q, "robot/tcp") for q in result.trajectory])
        inside = np.linalg.norm(p[:, :2] - top[:2], axis=1) <= 0.03 + 0.5 * np.maximum(p[:, 2] - top[2], 0) + 1e-3
        return p, inside

    free, free_inside = tips(())
    coned, coned_inside = tips((cone,))
    assert not free_inside.all() and free[-1, 2] < top[2] + 0.02
    assert coned_inside.all() and coned[-1, 2] > top[2] + 0.05


def test_a_new_plan_continues_the_motion():
    """At its first sample a plan's desired velocity is the state it was made from, not rest."""
    v0 = np.array([1.0, -0.5])
    traj = np.array([[0.0, 0.0], [0.11, -0.05], [0.23, -0.1], [0.35, -0.15]])
    plan = Plan(2.0, 0.1, traj, velocity0=v0)
    pos, vel, acc = plan.sample(2.0)
    np.testing.assert_allclose(pos, traj[0])
    np.testing.assert_allclose(vel, v0)
    np.testing.assert_allclose(acc, ((traj[1] - traj[0]) / 0.1 - v0) / 0.05)
    _, vel_mid, _ = plan.sample(2.05)
    np.testing.assert_allclose(vel_mid, (traj[1] - traj[0]) / 0.1)
    _, vel_before, _ = plan.sample(1.99)
    np.testing.assert_allclose(vel_before, 0.0)  # strictly before its start the plan holds θ^0
    _, vel_plain, _ = Plan(2.0, 0.1, traj).sample(2.0)
    np.testing.assert_allclose(vel_plain, (traj[1] - traj[0]) / 0.1)  # without θ̇^0: the first segment's
    with pytest.raises(ProblemError, match="velocity0"):
        Plan(0.0, 0.1, traj, velocity0=np.zeros(3))


def test_capsules_above_plane_values_and_gradient(arm):
    from planners import CapsuleAbovePlane

    caps = [2, 3, 4, 5]
    plane = CapsuleAbovePlane(arm, caps, height=0.0, clearance=0.01)
    theta = np.linspace(arm.neutral, arm.neutral + np.array([0.3, 0.9, -0.4, 0.2, 0.3, 0.1]), 4)
    values, grads = plane.evaluate(theta)
    assert values.shape == (4, 8) and grads.shape == (4, 8, arm.nq)
    kin = arm.kinematics(theta[0], np.zeros(arm.nq))
    lowest = np.minimum(kin.capsules.a[caps, 2], kin.capsules.b[caps, 2]) - kin.capsules.radius[caps]
    np.testing.assert_allclose(values[0].reshape(4, 2).min(axis=1), lowest - 0.01)
    eps = 1e-6
    for j in range(arm.nq):
        up, down = theta.copy(), theta.copy()
        up[:, j] += eps
        down[:, j] -= eps
        numeric = (plane.evaluate(up)[0] - plane.evaluate(down)[0]) / (2 * eps)
        np.testing.assert_allclose(grads[:, :, j], numeric, atol=1e-6)


def test_an_infeasible_plan_is_not_followed_into_the_hand():
    """Without a feasible trajectory RSIS holds the pose instead of tracking CFS's last iterate."""
    from dataclasses import replace

    class NeverFeasible(CFS):
        def solve(self, problem, x0=None):
            return replace(super().solve(problem, x0), feasible=False, status="infeasible")

    env = gym.make("rsis/PickPlace-v0", human="waypoints")
    for mode, held in (("hold", True), ("follow", False)):
        env.reset(seed=0)
        policy = RSISPolicy(env, infeasible=mode)
        policy.cfs = NeverFeasible()
        policy.predict(None)
        assert policy.records and not policy.records[-1].feasible
        assert np.allclose(policy.plan.trajectory, policy.plan.trajectory[0]) is held, mode
    with pytest.raises(ProblemError, match="infeasible must be"):
        RSISPolicy(env, infeasible="ignore")


def test_the_envelope_raises_the_clearance_while_the_arm_closes_in(shielded, arm):
    """A hand at rest ~0.2 m outside the standoff: the plan may not take that gap at once, only creep in."""
    shielded.reset(seed=0)
    policy = RSISPolicy(shielded)
    plain = RSISPolicy(shielded, approach_envelope=False)
    q = arm.neutral.copy()
    pred = HumanPrediction.static(np.array([[1.25, 0.0, 0.76]]), 0.06, 20)
    caps, with_envelope = policy._clearance(q, None, pred)
    _, without = plain._clearance(q, None, pred)
    assert with_envelope.shape == without.shape == (20, len(caps), 1)
    assert np.all(with_envelope >= without - 1e-12)
    kin = arm.kinematics(q, np.zeros(arm.nq))
    sp = segment_point(kin.capsules.a[list(caps)], kin.capsules.b[list(caps)], pred.position[0, 0])
    closest = int(np.argmin(sp.distance - kin.capsules.radius[list(caps)]))
    gap = with_envelope[:, closest, 0] - without[:, closest, 0]
    assert gap[0] > 0.08 and np.all(np.diff(gap) <= 1e-12)  # starts near the current distance, then falls
    assert gap[-1] < 0.1 * gap[0]  # ... towards the standoff, about 0.8 s per e-fold


def test_plans_that_close_in_at_the_accepted_speed_are_overridden_less(shielded):
    """With the approach envelope the shield modifies far fewer of the plan's steps."""
    active = {}
    for envelope in (False, True):
        policy = RSISPolicy(shielded, approach_envelope=envelope)
        obs, _ = shielded.reset(seed=0)
        policy.reset()
        steps = 0
        active[envelope] = 0
        for _ in range(300):
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, info = shielded.step(action)
            assert not info["collision"]
            active[envelope] += bool(info["shield_active"])
            steps += 1
            if terminated or truncated:
                break
        active[envelope] /= steps
    assert active[True] < 0.6 * active[False], active
