"""U_S of the paper (Section IV-D) and the sampled-time promise."""

import numpy as np
import pytest

from rsis_gym.geometry import segment_point
from rsis_gym.human import HandDynamics
from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate
from shields import SafeSetAlgorithm
from shields.safe_set import set_of_safe_control
from shields.safety_index import safety_index

D, K, ETA, AMAX = 0.09, 1.0, 0.1, 4.0




def _hand(p, v, r=0.05):
    return HumanEstimate(("h",), np.atleast_2d(p), np.atleast_2d(v), np.array([r]), np.zeros(1))


def _random_state(robot, rng):
    q = rng.uniform(0.8 * robot.limits.lower, 0.8 * robot.limits.upper)
    dq = rng.uniform(-1, 1, robot.nq)
    p = np.array([*rng.uniform(-0.5, 2.0, 2), 0.0])
    v = np.array([*rng.uniform(-1, 1, 2), 0.0])
    return q, dq, p, v


def _phi_planar_independent(robot, q, dq, p, v, radius=0.05):
    """The paper's formulas for link 2 of the planar arm, computed from scratch (Section IV-D)."""
    l1 = l2 = 1.0
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
    elbow = np.array([l1 * c1, l1 * s1, 0.0])
    tip = elbow + np.array([l2 * c12, l2 * s12, 0.0])
    sp = segment_point(elbow, tip, p)
    t = float(sp.t)
    s = t * l2  # arc position of c along link 2
    # c = elbow + s·(cos(q1+q2), sin(q1+q2)); J_c and H_c = J̇_c θ̇ by hand
    J = np.array([[-l1 * s1 - s * s12, -s * s12], [l1 * c1 + s * c12, s * c12], [0.0, 0.0]])
    w1, w12 = dq[0], dq[0] + dq[1]
    H = np.array([-l1 * c1 * w1**2 - s * c12 * w12**2, -l1 * s1 * w1**2 - s * s12 * w12**2, 0.0])
    c = sp.closest
    dvec = c - p
    dist = np.linalg.norm(dvec)
    rel_v = J @ dq - v
    d = dist - 2 * radius  # surface distance (capsule radius 0.05, hand radius 0.05)
    d_dot = dvec @ rel_v / dist
    L = -K * dvec @ J / dist
    S = -ETA + 2 * d * d_dot + K * (dvec @ H - dvec @ np.array([0, 0, 0]) + rel_v @ rel_v - (dvec @ rel_v) ** 2 / dist**2) / dist
    # worst-case human acceleration ‖p̈‖ ≤ a_max: −dᵀp̈/d ≥ −a_max
    S_worst = S - K * AMAX
    return D - d**2 - K * d_dot, L, S_worst, d


def test_L_and_S_equal_paper_formulas(planar):
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        q, dq, p, v = _random_state(planar, rng)
        phi_ref, L_ref, S_ref, d = _phi_planar_independent(planar, q, dq, p, v)
        if d < 0.02:
            continue
        kin = planar.kinematics(q, dq)
        idx = safety_index(kin, np.array([1]), _hand(p, v), D, K)
        L, S = set_of_safe_control(idx, K, ETA, AMAX, switch=False)
        np.testing.assert_allclose(idx.phi[0], phi_ref, atol=1e-9)
        np.testing.assert_allclose(L[0, :2], L_ref[:2], atol=1e-9)
        np.testing.assert_allclose(S[0], S_ref, atol=1e-8)
        checked += 1
    assert checked > 100


def test_switch_13b_drops_rows_with_negative_phi(planar):
    kin = planar.kinematics(np.zeros(2), np.zeros(2))
    far = safety_index(kin, np.array([1]), _hand([5.0, 5.0, 0.0], [0, 0, 0]), D, K)
    assert far.phi[0] < 0
    assert np.isinf(set_of_safe_control(far, K, ETA, AMAX).h[0])


def test_phi_dot_matches_finite_differences(planar):
    """φ̇ = L u − [2|d|ḋ + k_φ(nᵀH − nᵀp̈ + curvature)] along random trajectories."""
    rng = np.random.default_rng(1)
    eps, checked = 1e-6, 0
    for _ in range(100):
        q, dq, p, v = _random_state(planar, rng)
        u = rng.uniform(-8, 8, 2)
        acc = np.array([*rng.uniform(-AMAX, AMAX, 2), 0.0])
        idx0 = safety_index(planar.kinematics(q, dq), np.array([0, 1]), _hand(p, v), D, K)
        if idx0.d.min() < 0.02:
            continue
        L, S = set_of_safe_control(idx0, K, 0.0, 0.0, switch=False)  # η = 0, a_max = 0: S has p̈ = 0
        n_acc = idx0.normal @ acc
        predicted = L @ u - S + K * n_acc  # add back the actual −k_φ(−nᵀp̈) term
        def phi_at(h):
            qh, dqh = q + dq * h + 0.5 * u * h * h, dq + u * h
            ph, vh = p + v * h + 0.5 * acc * h * h, v + acc * h
            return safety_index(planar.kinematics(qh, dqh), np.array([0, 1]), _hand(ph, vh), D, K).phi
        fd = (phi_at(eps) - phi_at(-eps)) / (2 * eps)
        t = segment_point(planar.kinematics(q, dq).capsules.a[[0, 1]], planar.kinematics(q, dq).capsules.b[[0, 1]], p).t
        interior = (t > 1e-3) & (t < 1 - 1e-3)
        np.testing.assert_allclose(predicted[~interior], fd[~interior], rtol=1e-4, atol=1e-4)
        # interior closest points slide along the link; the paper's formula holds for the material point
        checked += 1
    assert checked > 50


def _simulate_period(robot, q, dq, p, v, u, acc, dt, n=40, bounds=None):
    """Exact joint double integrator; the hand under the world's own bounded dynamics."""
    hands = HandDynamics(bounds or HumanBounds(max_speed=1.6, max_acceleration=6.0), n_hands=1)
    hands.position, hands.velocity = p[None].copy(), v[None].copy()
    out = []
    h = dt / n
    for _ in range(n):
        q, dq = q + dq * h + 0.5 * u * h * h, dq + u * h
        hands.step(acc[None], h)
        p, v = hands.position[0], hands.velocity[0]
        out.append((q.copy(), dq.copy(), p.copy(), v.copy()))
    return out


@pytest.mark.parametrize("name", ["planar2link", "lrmate200id7l"])
@pytest.mark.parametrize("dt", [0.05, 0.1])
def test_sampled_promise_holds_between_samples(name, dt):
    """From φ_k ≤ 0, d ≥ d_min and a solved QP: d ≥ d_min for the whole held period, whatever the
    human does within its bounds (toward the robot, sideways, at random)."""
    robot = RobotModel.load(name)
    bounds = HumanBounds(max_speed=1.6, max_acceleration=6.0, workspace_low=(-5, -5, -5), workspace_high=(5, 5, 5))
    d_min = 0.1
    shield = SafeSetAlgorithm(robot, d_min=d_min, stop=False)  # SSA's own promise, without the stop's veto
    D_ = shield.params.D
    moving = np.array([i for i, c in enumerate(robot.capsule_names) if c not in robot.static_capsules])
    rng = np.random.default_rng(2)
    tested = 0
    for _ in range(600):
        q = rng.uniform(0.6 * robot.limits.lower, 0.6 * robot.limits.upper)
        dq = rng.uniform(-0.5, 0.5, robot.nq)
        kin = robot.kinematics(q, dq)
        k = rng.choice(moving)
        c = kin.capsules.a[k] + rng.uniform() * (kin.capsules.b[k] - kin.capsules.a[k])
        n = rng.normal(size=3)
        if robot.nq == 2:
            n[2] = 0
        n /= np.linalg.norm(n)
        p = c + n * rng.uniform(0.3, 1.2)
        if np.linalg.norm(p[:2]) < bounds.keep_out_radius:
            continue
        v = -n * rng.uniform(0, bounds.max_speed)
        hand = _hand(p, v)
        view = ControllerView(q, dq, hand, bounds, dt)
        u, diag = shield.filter(view, rng.uniform(-1, 1, robot.nq) * robot.limits.acceleration)
        if diag.phi > 0 or diag.min_distance < d_min or diag.status == "fallback":
            continue
        for strategy in range(3):  # toward the robot, random, sideways
            acc = {0: -n, 1: rng.normal(size=3), 2: np.cross(n, [0, 0, 1.0]) + 1e-9}[strategy]
            if robot.nq == 2:
                acc[2] = 0
            acc = bounds.max_acceleration * acc / np.linalg.norm(acc)
            for qs, dqs, ps, vs in _simulate_period(robot, q, dq, p, v, u, acc, dt, bounds=bounds):
                idx = safety_index(robot.kinematics(qs, dqs), moving, _hand(ps, vs), D_, shield.params.k_phi)
                assert idx.d.min() >= d_min  # the promise, on the whole capsules
        tested += 1
    assert tested >= 10


@pytest.mark.parametrize("env_id", ["rsis/NeutralHold-v0", "rsis/PickPlace-v0"])
def test_filter_builds_the_public_functions_constraint(env_id):
    # The filter's compiled build stage chains the modules' kernels; it must equal the public
    # functions composed step by step (keep-out clipping, φ of the guarded pairs, sampled rows
    # at the clipped reference, approach caps of a velocity set), on states of a real rollout.
    import gymnasium as gym

    import rsis_gym  # noqa: F401 - registers the envs
    from shields.joint_limits import joint_limit_interval
    from shields.keep_out import clip_to_reachable
    from shields.safe_set import sampled_set_of_safe_control

    env = gym.make(env_id, human="approach")
    base = env.unwrapped
    shield = SafeSetAlgorithm(base.robot, d_min=base.d_min, max_parts=len(base.core.world.obstacles))
    robot, p, rng = shield.robot, shield.params, np.random.default_rng(2)
    env.reset(seed=1)
    env.action_space.seed(1)
    compared = 0
    for step in range(150):
        view = base.controller_view()
        n_parts = len(view.human.radius)
        u_ref = rng.uniform(-1, 1, robot.nq) * base.action_scale[: robot.nq]
        balls = None if step % 2 else (rng.normal(size=(n_parts, 3)), rng.uniform(0, 1, n_parts))
        _, diag = shield.filter(view, u_ref, balls)
        lo, hi = joint_limit_interval(view.q, view.dq, shield._braking_limits(view.control_dt), view.control_dt)
        kin = robot.kinematics(view.q, view.dq, view.payload)
        caps = shield._capsules if view.payload is None else shield._capsules_payload
        radius = view.human.radius + view.human.uncertainty
        a, b, reach = clip_to_reachable(kin.capsules.a[caps], kin.capsules.b[caps], kin.capsules.radius[caps],
                                        view.bounds.keep_out_radius, view.bounds.keep_out_height,
                                        p.d_min + radius.max() + shield.keep_out_margin
                                        + shield._stop_model.sweep(view.dq, view.control_dt, view.payload))
        if not reach.any():
            assert diag.constraint is None and diag.phi == -np.inf
        else:
            index = safety_index(kin, caps[reach], view.human, p.D, p.k_phi, (a[reach], b[reach]))
            cap = None if balls is None else (index.normal * balls[0][index.part]).sum(axis=1) + balls[1][index.part]
            G, h = sampled_set_of_safe_control(index, p.k_phi, p.eta, view.bounds.max_acceleration, view.control_dt,
                                               p.D, np.clip(u_ref, lo, hi), view.bounds.max_speed, cap)
            # The humans' rows come first; the workcell's follow (tests/test_shield_sources.py).
            np.testing.assert_allclose(diag.constraint.G[: len(h)], G, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(diag.constraint.h[: len(h)], h, rtol=1e-12, atol=1e-12)
            assert diag.phi >= index.phi.max() - 1e-12
            assert diag.min_distance <= index.d.min() + 1e-12
            compared += 1
        *_, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    assert compared >= 30


def test_filter_follows_a_change_of_bounds_and_period():
    # The build kernel's scalars are cached per (bounds, period); a new bounds object or
    # period must give the constraint a fresh shield computes.
    robot = RobotModel.load("planar2link")
    shield = SafeSetAlgorithm(robot, d_min=0.1)
    q, dq = np.array([0.3, 0.4]), np.array([0.5, -0.2])
    human = _hand([1.2, 0.9, 0.0], [0.0, -0.8, 0.0])
    views = [ControllerView(q, dq, human, HumanBounds(max_speed=s, max_acceleration=a), dt)
             for s, a, dt in ((1.0, 4.0, 0.05), (1.5, 8.0, 0.05), (1.5, 8.0, 0.02), (1.0, 4.0, 0.05))]
    for view in views:
        _, diag = shield.filter(view, np.zeros(2))
        _, fresh = SafeSetAlgorithm(robot, d_min=0.1).filter(view, np.zeros(2))
        np.testing.assert_array_equal(diag.constraint.h, fresh.constraint.h)
    hs = [shield.filter(v, np.zeros(2))[1].constraint.h for v in views[:3]]
    assert not np.allclose(hs[0], hs[1]) and not np.allclose(hs[1], hs[2])


@pytest.mark.parametrize("lookahead", [False, True])
def test_lookahead_rows_catch_a_link_end_turning_towards_the_hand(lookahead):
    # Traced from a PPO training episode on PlanarReach (seed 2, 174k steps): both joints near
    # their 3 rad/s limit, the hand at the outside of the elbow. Link 2's closest point is its
    # elbow end, which moves away from the hand; within the period link 2 turns towards it and
    # its closest point moves inside the link. The rows that extrapolate the current closest
    # point accept an input after which the true φ of link 2 is positive; the look-ahead rows
    # (evaluated at the closest points of the predicted next state) keep it below −η t_s.
    from rsis_gym.tasks.planar_reach import PlanarReach

    robot = RobotModel.load("planar2link")
    shield = SafeSetAlgorithm(robot, d_min=0.1, lookahead=lookahead)
    q, dq = np.array([0.00156, -1.86942]), np.array([2.67722, 1.88525])
    hand = HumanEstimate(("h",), np.array([[1.51113, -0.13305, 0.0]]), np.array([[0.38026, 0.01923, 0.0]]),
                         np.array([0.06]), np.zeros(1))
    dt = 0.05
    view = ControllerView(q, dq, hand, PlanarReach.config.bounds, dt)
    u, diag = shield.filter(view, np.array([15.0, 15.0]))
    assert diag.status == "solved"
    q1, dq1 = q + dq * dt + 0.5 * u * dt**2, dq + u * dt  # the double integrator over the period
    moved = HumanEstimate(("h",), hand.position + hand.velocity * dt, hand.velocity, hand.radius, hand.uncertainty)
    index = shield._index(ControllerView(q1, dq1, moved, view.bounds, dt), q1, dq1)
    link2 = index.phi[list(index.capsule).index(robot.capsule_names.index("robot/link2"))]
    if lookahead:
        assert link2 <= -shield.params.eta * dt
    else:
        assert link2 > 0.0  # the gap the look-ahead rows close
