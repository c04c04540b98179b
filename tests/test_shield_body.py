"""The shield with the articulated body: every part's rows and reachable set use that part's own bounds."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401 - registers the envs
from rsis_gym.evaluation import EpisodeOnsets
from shields import SafeSetAlgorithm, SafeSetShield
from shields.core import _binding_rows
from shields.safe_set import sampled_set_of_safe_control
from shields.safety_index import safety_index
from shields.stop import verify_trajectory


@pytest.fixture(scope="module")
def body():
    """A NeutralHold env with the body, a few steps in (the arm moving), its shield and view."""
    env = gym.make("rsis/NeutralHold-v0", human_model="body")
    env.reset(seed=3)
    core = env.unwrapped.core
    for _ in range(5):
        env.step(np.full(core.robot.nq, 0.5, dtype=np.float32))
    view = core.controller_view()
    shield = SafeSetAlgorithm(core.robot, d_min=core.d_min, max_parts=core.n_obstacle_parts)
    return env, shield, view


def _with_bounds(view, speed, acceleration):
    human = dataclasses.replace(view.human, max_speed=speed, max_acceleration=acceleration)
    return dataclasses.replace(view, human=human)


def test_the_body_view_carries_bounds_that_differ_between_parts(body):
    _, _, view = body
    est = view.human
    assert len(est.radius) == 33 and est.max_speed.shape == (33,) == est.max_acceleration.shape
    hands = [i for i, n in enumerate(est.names) if n.endswith("_hand")]
    elbows = [i for i, n in enumerate(est.names) if n.endswith("forearm/0")]  # the chain's elbow end
    torso = [i for i, n in enumerate(est.names) if n.startswith("human/torso/")]
    np.testing.assert_allclose(est.max_speed[hands], view.bounds.max_speed)
    assert np.all(est.max_speed[elbows] > view.bounds.max_speed)  # the elbows exceed the hands (IK map)
    assert np.all(est.max_speed[torso] == 0.0) and np.all(est.max_acceleration[torso] == 0.0)  # fixed


def test_per_pair_bounds_give_the_rows_of_each_pairs_own_scalar_bounds(body):
    """sampled_set_of_safe_control with (P,) bounds equals, row by row, the call with that row's scalars."""
    _, shield, view = body
    kin = shield.robot.kinematics(view.q, view.dq)
    index = safety_index(kin, shield._capsules, view.human, D=shield._D, k_phi=shield.params.k_phi)
    P = len(index.d)
    rng = np.random.default_rng(0)
    a_max, v_max = rng.uniform(0.0, 60.0, P), rng.uniform(0.0, 3.0, P)
    u_lin = rng.normal(size=shield.robot.nq)
    p, dt = shield.params, view.control_dt
    G, h = sampled_set_of_safe_control(index, p.k_phi, p.eta, a_max, dt, shield._D, u_lin, v_max)
    for i in range(0, P, 17):
        Gi, hi = sampled_set_of_safe_control(index, p.k_phi, p.eta, float(a_max[i]), dt, shield._D, u_lin,
                                             float(v_max[i]))
        np.testing.assert_array_equal(G[i], Gi[i])
        assert h[i] == hi[i]


def test_faster_bounds_on_one_part_tighten_only_that_parts_rows(body):
    """The filter indexes each pair's part: doubling one part's bounds moves only its rows, and down."""
    _, shield, view = body
    est = view.human
    u_ref = np.zeros(shield.robot.nq)
    _, base = shield.filter(view, u_ref)
    part = est.names.index("human/left_forearm/0")
    speed, acc = est.max_speed.copy(), est.max_acceleration.copy()
    speed[part] *= 2.0
    acc[part] *= 2.0
    _, fast = shield.filter(_with_bounds(view, speed, acc), u_ref)
    n = len(est.radius)
    rows = len(base.constraint.h)
    human_rows = np.arange(rows) < (rows // n) * n  # the humans' rows come first, capsule-major
    of_part = human_rows & (np.arange(rows) % n == part)
    assert of_part.sum() >= 3
    assert np.all(fast.constraint.h[of_part] <= base.constraint.h[of_part])
    assert np.any(fast.constraint.h[of_part] < base.constraint.h[of_part] - 1e-9)
    np.testing.assert_array_equal(fast.constraint.h[~of_part], base.constraint.h[~of_part])


def test_a_fixed_part_has_no_reachable_growth_in_the_stop(body):
    """verify_trajectory: a part with bounds 0 stays where it is; with a hand's bounds it reaches farther."""
    _, shield, view = body
    model = shield._stop_model
    joints, local, radius, lever, tool, _, _, cell = model.arrays(None)
    c = model.chain
    q, dq = view.q, view.dq
    # One part 0.5 m in front of the flange, at rest.
    tip = shield.robot.kinematics(q, dq).capsules.b[-1]
    hp = (tip + np.array([0.5, 0.0, 0.0]))[None]
    args = (q, dq, np.zeros_like(q), view.control_dt, shield.robot.limits.acceleration, 2, c.parent, c.rot, c.trans,
            c.axis, c.dof, joints, local, radius, lever, tool, hp, np.zeros((1, 3)), np.array([0.05]),
            np.zeros(1, dtype=np.bool_))
    rest = (0.4, np.inf, 0.005, np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), 0.02, 0.25, cell, 0.0)
    _, fixed, *_ = verify_trajectory(*args, np.zeros(1), np.zeros(1), np.zeros(1), *rest)
    _, moving, *_ = verify_trajectory(*args, np.array([6.0]), np.array([1.6]), np.zeros(1), *rest)
    _, hand, *_ = verify_trajectory(*args, np.array([6.0]), np.array([1.6]), np.full(1, -np.inf), *rest)
    assert hand >= moving  # at rest, the hand's second ball (its extrapolation) can only add clearance
    assert np.isfinite(fixed) and moving < fixed - 1e-3


@pytest.mark.parametrize("speed, acc", [(np.full(33, np.nan), np.ones(33)), (np.ones(32), np.ones(32)),
                                        (-np.ones(33), np.ones(33))])
def test_malformed_part_bounds_brake(body, speed, acc):
    _, shield, view = body
    u, diag = shield.filter(_with_bounds(view, speed, acc), np.zeros(shield.robot.nq))
    assert diag.status == "stop" and "part bounds" in diag.path
    assert np.all(np.isfinite(u))


def test_rows_no_input_can_violate_are_dropped_and_change_nothing(body):
    """_binding_rows keeps exactly the rows some input of the box violates; the projection's result is the same."""
    rng = np.random.default_rng(2)
    G = rng.normal(size=(40, 6))
    lo, hi = -np.ones(6), np.ones(6)
    h = rng.uniform(-1.0, 8.0, 40)
    G2, h2 = _binding_rows(G, h, lo, hi)
    top = np.maximum(G * lo, G * hi).sum(axis=1)
    np.testing.assert_array_equal(h2, h[top > h])
    np.testing.assert_array_equal(G2, G[top > h])
    assert 0 < len(h2) < len(h)
    # Every dropped row holds at every vertex of the box.
    vertices = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6)).reshape(6, -1).T
    assert np.all(vertices @ G[top <= h].T <= h[top <= h] + 1e-12)


def _run(env, policy, seed, steps):
    """Onsets by kind, shield-active steps and the last info of one episode."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    tracker = EpisodeOnsets(env)
    active = 0
    info: dict = {}
    for _ in range(steps):
        action = policy(obs)
        tracker.before_step()
        obs, _, term, trunc, info = env.step(action)
        tracker.after_step(action, info)
        active += info["shield_active"]
        if term or trunc:
            break
    return tracker.counts, active, info


def test_shielded_body_has_no_contact_with_the_arm_moving():
    """A lunging human with the body against a random policy: no onset (any part) with the arm moving."""
    import agents

    human = agents.make_human("approach", hand="both", approach_time=0.8, retreat_time=0.8)
    env = SafeSetShield(gym.make("rsis/NeutralHold-v0", human=human, human_model="body"))
    for seed in range(2):
        counts, active, _ = _run(env, lambda obs: env.action_space.sample(), seed, 150)
        assert counts["moving"] == 0
        assert active > 20  # the shield had work to do


def test_the_shield_lets_the_expert_do_pick_and_place_next_to_the_body():
    """The task works beside the whole person: the shield, not the body, was the obstacle before per-part profiles."""
    from planners.policies import make_robot_policy

    env = SafeSetShield(gym.make("rsis/PickPlace-v0", human_model="body"))
    policy = make_robot_policy("expert", env)
    counts, active, info = _run(env, lambda obs: policy.predict(obs)[0], 0, 400)
    assert info["is_success"] and counts["moving"] == 0 and active > 0


def test_a_receiving_mask_of_the_wrong_length_is_a_clear_error():
    """ControllerView.receiving must have one flag per entry of view.others."""
    from shields.exceptions import ShieldInputError

    env = SafeSetShield(gym.make("rsis/PickPlace-v0", human_model="body"))
    env.reset(seed=0)
    view = env.unwrapped.core.controller_view()
    assert view.receiving is not None and len(view.receiving) == len(view.others.radius)
    bad = dataclasses.replace(view, receiving=np.ones(len(view.others.radius) + 1, dtype=bool))
    with pytest.raises(ShieldInputError, match=r"view.receiving must be None or \(11,\) bools"):
        env.algorithm.filter(bad, np.full(6, 5.0))
