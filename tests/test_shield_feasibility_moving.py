"""Moving-state feasibility check: the sampler, the joint LP, infeasibility verified independently."""

import itertools
import math

import numpy as np
import pytest

from rsis_gym.robot import RobotModel
from rsis_gym.state import HumanBounds, HumanEstimate
from rsis_gym.tasks.neutral_hold import ARM_BOUNDS
from rsis_gym.tasks.pick_place import PickPlace
from rsis_gym.tasks.planar_reach import PlanarReach
from shields import ShieldConfigError, ShieldParams, check_feasibility, default_params
from shields.feasibility import min_max_slack, sample_joint_state, sample_moving_states
from shields.joint_limits import joint_limit_interval
from shields.keep_out import clip_to_reachable
from shields.safety_index import safety_index

DT = 0.05
TASKS = [
    ("lrmate200id7l", ARM_BOUNDS, 0.2),
    ("lrmate200id7l", PickPlace.config.bounds, 0.05),
    ("planar2link", PlanarReach.config.bounds, 0.1),
]


@pytest.fixture(scope="module")
def robots():
    return {name: RobotModel.load(name) for name in ("planar2link", "lrmate200id7l")}


@pytest.mark.parametrize("name", ["planar2link", "lrmate200id7l"])
@pytest.mark.parametrize("speed", [0.0, 0.3, 1.0])
def test_joint_sampler_stays_in_the_limits_and_viable(robots, name, speed):
    robot = robots[name]
    lim = robot.limits
    rng = np.random.default_rng(3)
    for _ in range(300):
        q, dq = sample_joint_state(rng, robot, speed)
        assert np.all(q >= lim.lower) and np.all(q <= lim.upper)
        assert np.all(np.abs(dq) <= speed * lim.velocity + 1e-12)
        # viable: braking at ū stops before either limit, so Γ's interval is not empty
        assert np.all(q + np.maximum(dq, 0) ** 2 / (2 * lim.acceleration) <= lim.upper + 1e-9)
        assert np.all(q - np.minimum(dq, 0) ** 2 / (2 * lim.acceleration) >= lim.lower - 1e-9)
        lo, hi = joint_limit_interval(q, dq, lim, DT)
        assert np.all(lo <= hi)
    if speed == 0.0:
        assert not dq.any()


@pytest.mark.parametrize("name,bounds,d_min", TASKS)
def test_moving_states_respect_the_bounds_and_lie_on_the_level_set(robots, name, bounds, d_min):
    robot = robots[name]
    p = default_params(name, d_min=d_min)
    states, rejected = sample_moving_states(robot, bounds, DT, p, 60, np.random.default_rng(1), hands=2)
    assert len(states) == 60 and rejected >= 0
    low, high = np.array(bounds.workspace_low), np.array(bounds.workspace_high)
    for s in states:
        x = s.hand_position
        assert np.all(x >= low - 1e-12) and np.all(x <= high + 1e-12)
        assert np.all((np.hypot(x[:, 0], x[:, 1]) >= bounds.keep_out_radius) | (x[:, 2] > bounds.keep_out_height))
        assert np.all(np.linalg.norm(s.hand_velocity, axis=1) <= bounds.max_speed + 1e-12)
        if name == "planar2link":  # hands in the arm's plane
            np.testing.assert_allclose(x[:, 2], 0.0, atol=1e-12)
        lim = robot.limits
        assert np.all(s.q >= lim.lower) and np.all(s.q <= lim.upper) and np.all(np.abs(s.dq) <= lim.velocity)
        # in the safe set, every hand on the level set of one of its pairs, no pair within d_min
        assert s.phi.max() <= 1e-9
        np.testing.assert_allclose(s.phi[list(s.level_set_rows)], 0.0, atol=1e-9)
        assert s.distance.min() >= d_min - 1e-12
        assert [s.row_parts[i] for i in s.level_set_rows] == [0, 1]
        # the rows are those of this state: recompute the pairs independently of the sampler
        index = _index_of(robot, bounds, d_min, s, p.D, p.k_phi)
        np.testing.assert_allclose(index.phi, s.phi, atol=1e-12)
        # the hands approach their level-set pair (nᵀṗ_r ≥ 0) at up to v_max
        approach = index.approach[list(s.level_set_rows)]
        assert np.all(approach >= -1e-12) and np.all(approach <= bounds.max_speed + 1e-12)


def _worst_approach(w, a_max, v_max, dt):
    """Travel and final approach speed of a hand accelerating at a_max from w up to v_max (no prediction)."""
    t1 = (v_max - w) / a_max
    if t1 >= dt:
        return w * dt + 0.5 * a_max * dt * dt, w + a_max * dt
    return w * t1 + 0.5 * a_max * t1 * t1 + v_max * (dt - t1), v_max


def _next_phi(p, bounds, pair, u, dt):
    """Predicted next-sample φ₁ of one pair under u (the model of shields.safe_set, written out again)."""
    d, d_dot, w, nJ, drift = pair
    travel, w1 = _worst_approach(w, bounds.max_acceleration, bounds.max_speed, dt)
    beta = nJ @ u + drift
    r_dot = d_dot + w
    d1 = d + r_dot * dt + 0.5 * beta * dt * dt - travel
    return p.D - d1 * abs(d1) - p.k_phi * (r_dot + beta * dt - w1)


def _index_of(robot, bounds, d_min, s, D=1.0, k_phi=1.0):
    """Safety indices of a sampled state's guarded pairs, recomputed from the state (normals, distances)."""
    kin = robot.kinematics(s.q, s.dq)
    moving = np.array([i for i, c in enumerate(robot.capsule_names) if c not in robot.static_capsules])
    caps = kin.capsules
    a, b, reach = clip_to_reachable(caps.a[moving], caps.b[moving], caps.radius[moving], bounds.keep_out_radius,
                                    bounds.keep_out_height, d_min + 0.05 + 0.05)
    hands = HumanEstimate(tuple(f"h{i}" for i in range(len(s.hand_position))), s.hand_position, s.hand_velocity,
                          np.full(len(s.hand_position), 0.05), np.zeros(len(s.hand_position)))
    return safety_index(kin, moving[reach], hands, D, k_phi, (a[reach], b[reach]))


def _pairs_of(robot, bounds, p, s):
    index = _index_of(robot, bounds, p.d_min, s, p.D, p.k_phi)
    return [(index.d[i], index.d_dot[i], index.approach[i], index.n_jacobian[i], index.n_drift[i])
            for i in range(len(index.d))]


@pytest.mark.parametrize("name,bounds,d_min", TASKS)
def test_tiny_gain_is_reported_infeasible_and_the_worst_state_has_no_safe_input(robots, name, bounds, d_min):
    from scipy.optimize import linprog

    robot = robots[name]
    report = check_feasibility(robot, bounds, DT, d_min=d_min, k_phi=0.01, samples=80, raise_on_failure=False)
    assert not report.feasible  # the rest-state condition fails as well
    assert report.moving and report.n_moving == 80 and report.infeasible_fraction > 0.5
    w = report.worst_state
    assert w is not None and w.infeasible and w.slack == report.worst_slack > 0
    G, h = w.rows
    # 1. LP (HiGHS): no u in [lo, hi] satisfies every row
    res = linprog(np.zeros(robot.nq), A_ub=G, b_ub=h, bounds=list(zip(w.lo, w.hi)), method="highs")
    assert res.status == 2  # infeasible
    # 2. the interval is Γ ∩ Ω of this state
    lo, hi = joint_limit_interval(w.q, w.dq, robot.limits, DT)
    np.testing.assert_array_equal(lo, w.lo)
    np.testing.assert_array_equal(hi, w.hi)
    # 3. exhaustive: the worst pair's exact next-sample φ₁ is affine-then-concave in β = nᵀJ u + nᵀH and
    #    decreasing, so its minimum over the box is at a corner; at every corner it stays above −η t_s.
    p = default_params(name, d_min=d_min, k_phi=0.01)
    k = int(np.argmax(w.row_slack))
    assert w.row_slack[k] > 0
    pair = _pairs_of(robot, bounds, p, w)[k]
    corners = itertools.product(*zip(w.lo, w.hi))
    best = min(_next_phi(p, bounds, pair, np.array(c), DT) for c in corners)
    assert best > -p.eta * DT


@pytest.mark.parametrize("name,bounds,d_min", TASKS)
def test_a_feasible_states_input_keeps_every_pair_safe(robots, name, bounds, d_min):
    robot = robots[name]
    p = default_params(name, d_min=d_min)
    states, _ = sample_moving_states(robot, bounds, DT, p, 60, np.random.default_rng(5), speed_fraction=0.3)
    feasible = [s for s in states if not s.infeasible]
    assert feasible
    for s in feasible:
        assert np.all(s.u >= s.lo) and np.all(s.u <= s.hi)
        G, h = s.rows
        assert np.all(G @ s.u <= h + 1e-9)
        # the rows are sufficient for the exact model: every pair's predicted φ₁ ≤ −η t_s
        for pair in _pairs_of(robot, bounds, p, s):
            assert _next_phi(p, bounds, pair, s.u, DT) <= -p.eta * DT + 1e-9


def test_rows_are_linearised_at_their_threshold(robots):
    """Each binding row is tight where it binds: at nᵀJ u = τ the exact φ₁ equals −η t_s (Newton converged)."""
    robot = robots["lrmate200id7l"]
    p = default_params(robot.name, d_min=0.2)
    states, _ = sample_moving_states(robot, ARM_BOUNDS, DT, p, 40, np.random.default_rng(2))
    checked = 0
    for s in states:
        for i, pair in zip(s.level_set_rows, [_pairs_of(robot, ARM_BOUNDS, p, s)[j] for j in s.level_set_rows]):
            nJ = pair[3]
            G, h = s.rows
            if np.maximum(G[i] * s.lo, G[i] * s.hi).sum() <= h[i]:
                continue  # holds on the whole box: cannot bind, left as linearised at 0
            slope = G[i] @ nJ / (nJ @ nJ)
            u = nJ * (h[i] / slope) / (nJ @ nJ)  # on the row's boundary
            assert _next_phi(p, ARM_BOUNDS, pair, u, DT) == pytest.approx(-p.eta * DT, abs=1e-9)
            checked += 1
    assert checked >= 20


def test_min_max_slack_matches_highs():
    from scipy.optimize import linprog

    rng = np.random.default_rng(0)
    for _ in range(100):
        m, nv = int(rng.integers(1, 8)), int(rng.integers(2, 7))
        G = rng.normal(size=(m, nv)) * rng.uniform(1e-3, 0.1)
        h = rng.normal(size=m) * 0.1
        lo, hi = -rng.uniform(1, 30, nv), rng.uniform(1, 30, nv)
        t, u = min_max_slack(G, h, lo, hi)
        A = np.hstack((G, -np.ones((m, 1))))
        c = np.zeros(nv + 1)
        c[-1] = 1
        ref = linprog(c, A_ub=A, b_ub=h, bounds=list(zip(lo, hi)) + [(None, None)], method="highs")
        assert t == pytest.approx(ref.fun, abs=1e-9)
        assert np.all(u >= lo) and np.all(u <= hi) and np.max(G @ u - h) == pytest.approx(t, abs=1e-12)


def test_report_fields_are_consistent(robots):
    robot = robots["lrmate200id7l"]
    report = check_feasibility(robot, ARM_BOUNDS, DT, d_min=0.2, samples=100)
    assert report.feasible  # the paper's rest-state condition holds for the defaults
    assert 0 <= report.pair_infeasible_fraction <= report.infeasible_fraction <= 1
    assert 0 <= report.n_capable <= report.n_moving == 100
    moving = [c for c in robot.capsule_names if c not in robot.static_capsules]
    assert list(report.capsule_infeasible_fraction) == moving
    assert all(0 <= v <= report.pair_infeasible_fraction for v in report.capsule_infeasible_fraction.values())
    assert report.moving_feasible == (report.infeasible_fraction == 0)
    w = report.worst_state
    assert w is not None and w.pair[0] in moving and w.level_set_capsule[0] in moving
    # rest-only mode: same rest states, no moving fields
    rest = check_feasibility(robot, ARM_BOUNDS, DT, d_min=0.2, samples=100, moving=False)
    assert (rest.worst_continuous, rest.worst_sampled, rest.n_checked) == (
        report.worst_continuous, report.worst_sampled, report.n_checked)
    assert not rest.moving and rest.n_moving == 0 and rest.worst_state is None and rest.infeasible_fraction == 0


def test_speed_fraction_zero_samples_resting_arms(robots):
    robot = robots["planar2link"]
    p = default_params(robot.name, d_min=0.1)
    states, _ = sample_moving_states(robot, PlanarReach.config.bounds, DT, p, 30, np.random.default_rng(0),
                                     speed_fraction=0.0)
    assert all(not s.dq.any() for s in states)


def test_max_infeasible_fraction_raises_naming_the_worst_state(robots):
    with pytest.raises(ShieldConfigError, match="moving states.*worst: θ="):
        check_feasibility(robots["lrmate200id7l"], ARM_BOUNDS, DT, d_min=0.2, samples=50, max_infeasible_fraction=0.0)
    report = check_feasibility(robots["lrmate200id7l"], ARM_BOUNDS, DT, d_min=0.2, samples=50,
                               max_infeasible_fraction=1.0)
    assert report.infeasible_fraction > 0


NAN = float("nan")


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(control_dt=-1.0), "control_dt"),
        (dict(control_dt=0.0), "control_dt"),
        (dict(control_dt=NAN), "control_dt"),
        (dict(control_dt=math.inf), "control_dt"),
        (dict(control_dt="fast"), "control_dt"),
        (dict(samples=0), "samples"),
        (dict(samples=-5), "samples"),
        (dict(samples=2.5), "samples"),
        (dict(samples=True), "samples"),
        (dict(hands=0), "hands"),
        (dict(speed_fraction=-0.1), "speed_fraction"),
        (dict(speed_fraction=1.5), "speed_fraction"),
        (dict(speed_fraction=NAN), "speed_fraction"),
        (dict(part_radius=NAN), "part_radius"),
        (dict(min_capability=NAN), "min_capability"),
        (dict(max_infeasible_fraction=NAN), "max_infeasible_fraction"),
        (dict(keep_out_margin=-1.0), "keep_out_margin"),
        (dict(k_phi=NAN), "k_phi"),
        (dict(eta=NAN), "eta"),
        (dict(d_min=NAN), "d_min"),
        (dict(D=NAN), "D must"),
        (dict(D_offset=NAN), "D_offset"),
        (dict(params=ShieldParams(k_phi=NAN)), "k_phi"),
        (dict(params=ShieldParams(D_offset=NAN)), "D_offset"),
        (dict(params=ShieldParams(eta=math.inf)), "eta"),
        (dict(bounds=None), "bounds"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(robots, kwargs, match):
    args = dict(bounds=HumanBounds(), control_dt=DT, samples=5)
    args.update(kwargs)
    with pytest.raises(ShieldConfigError, match=match):
        check_feasibility(robots["planar2link"], **args)


def test_a_draw_is_the_same_situation_under_any_parameters(robots):
    """Draw k fixes θ, θ̇ and the hand's direction and velocity; the parameters move it along its normal only."""
    robot = robots["lrmate200id7l"]
    runs = []
    for k_phi in (0.5, 1.1):
        p = default_params(robot.name, d_min=0.2, k_phi=k_phi, D_offset=0.05 if k_phi < 1 else 0.2)
        states, rejected = sample_moving_states(robot, ARM_BOUNDS, DT, p, 10**6, np.random.default_rng(4),
                                                max_draws=400)
        assert len(states) + rejected == 400
        runs.append({s.draw: s for s in states})
    common = set(runs[0]) & set(runs[1])
    assert len(common) > 20
    for k in common:
        a, b = runs[0][k], runs[1][k]
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.dq, b.dq)
        np.testing.assert_allclose(a.hand_velocity, b.hand_velocity, atol=1e-12)
        assert a.level_set_capsule == b.level_set_capsule
        # both hands lie on the same normal line of the level-set pair: the step between them is along n
        na, nb = (_index_of(robot, ARM_BOUNDS, 0.2, s).normal[s.level_set_rows[0]] for s in (a, b))
        np.testing.assert_allclose(na, nb, atol=1e-9)
        step = (b.hand_position - a.hand_position)[0]
        np.testing.assert_allclose(np.cross(step, na), 0.0, atol=1e-9)
