"""The articulated human (``human_model="body"``): dimensions, arm IK, world contacts, perception, options."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rsis_gym
from rsis_gym.human_body import FACING, FLEXION_MAX, FLEXION_MIN, FRONT_CONE, JOINTS, LIMBS
from rsis_gym.options import RSISOptionError
from rsis_gym.tasks.neutral_hold import NeutralHold
from rsis_gym.world import HAND_NAMES, World

FLOOR = -0.8  # the scenes' floor height [m]
CFG = NeutralHold.config


@pytest.fixture(scope="module")
def world():
    return World(CFG.scene, CFG.robot, CFG.bounds, 0.05, obstacles=CFG.obstacles, human_model="body")


def _random_hands(rng, n):
    """Hand targets around the person, many of them out of the arms' reach."""
    return rng.uniform((0.4, -1.0, 0.05), (1.4, 1.0, 1.4), size=(n, 2, 3))


def _flexion(ik, hands, elbows):
    upper = elbows - ik.shoulder
    lower = hands - elbows
    cos = (upper * lower).sum(-1) / (np.linalg.norm(upper, axis=-1) * np.linalg.norm(lower, axis=-1))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def test_dimensions_within_anthropometric_ranges(world):
    # Winter's segment fractions of stature over 1.60-1.90 m (5th-percentile woman to 95th-percentile man).
    body, m = world.body, world.model
    lo, hi = 1.60, 1.90
    ik = body.ik
    assert 0.186 * lo <= ik.upper <= 0.186 * hi
    assert 0.146 * lo <= body.forearm <= 0.146 * hi
    assert 0.259 * lo <= np.linalg.norm(ik.shoulder[0] - ik.shoulder[1]) <= 0.259 * hi
    assert np.all((0.818 * lo <= ik.shoulder[:, 2] - FLOOR) & (ik.shoulder[:, 2] - FLOOR <= 0.818 * hi))
    head = body.fixed[JOINTS.index("head")]
    assert 0.93 * lo <= head[2] - FLOOR <= 0.95 * hi
    assert 0.08 <= m.geom("human/head").size[0] <= 0.12
    assert 0.04 <= m.geom("human/left_upper_arm").size[0] <= 0.06
    assert 0.03 <= m.geom("human/left_forearm").size[0] <= 0.05
    # Elbow to hand centre: forearm plus part of a hand (0.108 H long).
    assert body.forearm < ik.lower < body.forearm + 0.108 * hi
    # Standing across the table from the robot (table edge at x = 1.2), shoulders level and symmetric.
    torso = m.geom("human/torso")
    assert body.fixed[JOINTS.index("spine_base")][0] - torso.size[0] > 1.2
    np.testing.assert_allclose(ik.shoulder[0] * (1, -1, 1), ik.shoulder[1])


def test_ik_reaches_reachable_targets_exactly(world):
    ik, hands = world.body.ik, world.hands
    rng = np.random.default_rng(0)
    targets = hands.project(_random_hands(rng, 300).reshape(-1, 3)).reshape(-1, 2, 3)
    for target in targets[:40]:  # reachable by construction: the world puts the hand at it
        world.reset(world.robot.neutral, target)
        np.testing.assert_allclose(hands.position, target, atol=1e-6)
        elbows = ik.elbows(target)
        for i, arm in enumerate(("left", "right")):  # the MJCF's hand site of the posed forearm
            site = world.data.site_xpos[world.model.site(f"human/{arm}_forearm/hand").id]
            np.testing.assert_allclose(site, target[i], atol=1e-6)
            g = world.model.geom(f"human/{arm}_upper_arm")  # the posed upper arm ends at the elbow
            end = world.data.geom_xpos[g.id] - world.data.geom_xmat[g.id].reshape(3, 3)[:, 2] * g.size[1]
            np.testing.assert_allclose(end, elbows[i], atol=1e-6)
    elbows = ik.elbows(targets)
    np.testing.assert_allclose(np.linalg.norm(elbows - ik.shoulder, axis=-1), ik.upper, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(targets - elbows, axis=-1), ik.lower, atol=1e-9)
    # The plain-Python hot path agrees with the vectorised IK, its velocity with e(h ± v τ).
    for _ in range(50):  # inside the reach, around the forward reach direction
        u = ik.forward + 0.5 * rng.normal(size=(2, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        target = ik.shoulder + rng.uniform(ik.r_min + 0.01, ik.r_max - 0.01, (2, 1)) * u
        v = rng.normal(size=(2, 3))
        e, de = ik.elbow_state(target, v)
        np.testing.assert_allclose(e, ik.elbows(target), atol=1e-12)
        tau = 1e-6
        np.testing.assert_allclose(de, (ik.elbows(target + tau * v) - ik.elbows(target - tau * v)) / (2 * tau),
                                   atol=1e-6)


def test_ik_respects_joint_limits_and_clips_unreachable_targets(world):
    ik, hands = world.body.ik, world.hands
    rng = np.random.default_rng(1)
    raw = _random_hands(rng, 500)
    clipped = hands.project(raw.reshape(-1, 3)).reshape(-1, 2, 3)
    flexion = _flexion(ik, clipped, ik.elbows(clipped))
    assert flexion.min() >= FLEXION_MIN - 1e-6 and flexion.max() <= FLEXION_MAX + 1e-6
    reach = np.linalg.norm(raw - ik.shoulder, axis=-1)
    assert (reach > ik.r_max).mean() > 0.3  # the sample does test clipping
    r = np.linalg.norm(clipped - ik.shoulder, axis=-1)
    assert r.max() <= ik.r_max + 1e-9 and r.min() >= ik.r_min - 1e-9
    u = (clipped - ik.shoulder) / r[..., None]
    assert (u @ FACING).min() >= math.cos(FRONT_CONE) - 1e-9
    # Too far: onto the reach along the same ray; at the shoulder: the least reach.
    far = ik.shoulder[0] + 1.5 * ik.forward[0]
    np.testing.assert_allclose(ik.project(0, far.tolist()), ik.shoulder[0] + ik.r_max * ik.forward[0], atol=1e-12)
    near = ik.project(0, (ik.shoulder[0] + 0.05 * ik.forward[0]).tolist())
    assert np.linalg.norm(near - ik.shoulder[0]) == pytest.approx(ik.r_min)
    # A stepped hand pushed outward ends inside the reach, its arm within the limits.
    world.reset(world.robot.neutral, np.array([[0.9, 0.3, 0.5], [0.9, -0.3, 0.5]]))
    for _ in range(40):
        world.step(np.zeros(world.robot.nq), np.array([[-6.0, 0.0, 0.0], [-6.0, 0.0, 0.0]]))
        r = np.linalg.norm(world.hands.position - ik.shoulder, axis=1)
        assert r.max() <= ik.r_max + 1e-9


def test_elbow_below_or_outside_the_shoulder_hand_line(world):
    ik, hands = world.body.ik, world.hands
    rng = np.random.default_rng(2)
    targets = np.array([[r.sample(rng) for r in CFG.hand_regions] for _ in range(500)])
    targets = hands.project(targets.reshape(-1, 3)).reshape(-1, 2, 3)
    elbows = ik.elbows(targets)
    u = (targets - ik.shoulder) / np.linalg.norm(targets - ik.shoulder, axis=-1, keepdims=True)
    on_line = ik.shoulder + ((elbows - ik.shoulder) * u).sum(-1, keepdims=True) * u
    off = elbows - on_line
    outward = np.sign(ik.shoulder[:, 1])  # +y for the left arm, −y for the right
    assert np.all((off[..., 2] < 0) | (off[..., 1] * outward > 0))
    # A reach in front at shoulder height bends the elbow down and out, as a person's.
    front = np.array([[0.85, 0.3, 0.6], [0.85, -0.3, 0.6]])
    off = ik.elbows(front) - (ik.shoulder + front) / 2
    assert np.all(off[:, 2] < 0) and np.all(off[:, 1] * outward > 0)


def _contact_on_forearm(human_model):
    """A world whose robot tool sits on the right forearm of the body's pose (robot base shifted there)."""
    w = World(CFG.scene, CFG.robot, CFG.bounds, 0.05, obstacles=CFG.obstacles, human_model=human_model)
    hands = np.array([[1.1, 0.45, 0.3], [0.9, -0.6, 0.4]])
    body = World(CFG.scene, CFG.robot, CFG.bounds, 0.05, human_model="body")
    body.reset(body.robot.neutral, hands)
    fore = body.data.geom_xpos[body.model.geom("human/right_forearm").id].copy()
    w.reset(w.robot.neutral, hands)
    tool = w.data.geom_xpos[w.model.geom("robot/tool").id].copy()
    w.model.body_pos[w.model.body("robot/base").id] += fore - tool  # the compiled model, this world only
    w.reset(w.robot.neutral, hands)
    w.step(np.zeros(w.robot.nq), np.zeros((2, 3)))
    return w


def test_forearm_contact_counts_with_the_body_only():
    body = _contact_on_forearm("body")
    geoms = {body.model.geom(int(g)).name for c in body.data.contact[: body.data.ncon] for g in c.geom}
    assert "human/right_forearm" in geoms and not geoms & set(HAND_NAMES)
    assert body.collision and body.unsafe_contact and body.touched and body.human_contact
    assert body.min_distance() < 0
    assert body.hand_distances().min() > 0.02  # the hands are clear: it is the forearm
    hands = _contact_on_forearm("hands")
    assert not hands.collision and not hands.human_contact
    assert hands.min_distance() > 0.02


def test_receiving_hand_is_no_obstacle_but_the_rest_of_the_body_is():
    """Contacts count every part but the receiving hand; the controller works next to its whole arm."""
    env = rsis_gym.parallel_env("pick_place", human_model="body")
    env.reset(seed=0)
    world = env.world
    kind = world._geom_kind
    assert kind[world.model.geom("human/left_hand").id] == 4
    for name in ("right_hand", "left_forearm", "left_upper_arm", "torso", "head"):
        assert kind[world.model.geom(f"human/{name}").id] == 2, name
    view = env.controller_view()
    assert view.others.names[0] == "human/left_hand"
    assert {n.rsplit("/", 1)[0] for n in view.others.names[1:]} == {"human/left_forearm", "human/left_upper_arm"}
    assert view.receiving.tolist() == [True] + [False] * (len(view.others.names) - 1)  # only the hand meets the tool
    assert view.human.names[0] == "human/right_hand"
    assert not any(n.startswith("human/left_") for n in view.human.names)
    assert len(view.human.names) + len(view.others.names) == len(env.perception.names)
    assert view.human.max_speed.shape == (len(view.human.names),)
    assert view.others.max_speed.shape == (len(view.others.names),)


def test_perception_reports_every_part_and_the_spheres_cover_the_capsules():
    env = rsis_gym.parallel_env("neutral_hold", human_model="body")
    env.reset(seed=3)
    for _ in range(5):
        env.step({"robot": np.zeros(6), "human": env.action_space("human").sample()})
    world, est = env.world, env.controller_view().human
    assert est.names[:2] == HAND_NAMES  # hand-only consumers keep working
    np.testing.assert_allclose(est.position[:2], world.hands.position)
    np.testing.assert_allclose(est.velocity[:2], world.hands.velocity)
    parts = {n.rsplit("/", 1)[0] if n.count("/") > 1 else n for n in est.names}
    collision = {world.model.geom(g).name for g in world.human_geoms if world.model.geom_contype[g]}
    assert parts == collision
    rng = np.random.default_rng(4)
    m, d = world.model, world.data
    for name, *_ in LIMBS:
        g = m.geom(f"human/{name}").id
        centre, axis, (radius, half) = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2], m.geom_size[g, :2]
        t = rng.uniform(-half - radius, half + radius, 2000)
        direction = rng.normal(size=(2000, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        points = centre + t[:, None] * axis + rng.uniform(0, 1, (2000, 1)) ** (1 / 3) * radius * direction
        on_axis = centre + np.clip(t, -half, half)[:, None] * axis
        inside = np.linalg.norm(points - on_axis, axis=1) <= radius  # the capsule's points
        chain = [i for i, n in enumerate(est.names) if n.startswith(f"human/{name}/")]
        gap = np.linalg.norm(points[inside, None, :] - est.position[chain][None], axis=2) - est.radius[chain]
        assert inside.sum() > 500 and np.all(gap.min(axis=1) <= 1e-9), name
    # Limb velocities are the joints' (exact perception of a rigid forearm: its spheres move with it).
    elbow = world.skeleton()[1][JOINTS.index("right_elbow")]
    np.testing.assert_allclose(est.velocity[est.names.index("human/right_forearm/0")], elbow)


def test_skeleton_noise_delay_and_per_joint_dropout():
    cfg = {"noise_std": 0.0, "delay_steps": 2, "dropout": 0.3}
    env = rsis_gym.parallel_env("neutral_hold", human_model="body", perception=cfg)
    env.reset(seed=5)
    percep = env.perception
    speed, static = percep._joint_speed, percep._static
    moving = speed > 0  # hands, elbows, wrists
    history, mixed = [env.world.skeleton()[0].copy()], 0
    for _ in range(30):
        last = percep._last
        env.step({"robot": np.zeros(6), "human": np.ones(6)})
        history.append(env.world.skeleton()[0].copy())
        p, _, unc = percep._last
        lost = unc > static + 1e-12
        delayed = history[max(len(history) - 3, 0)]  # two periods old
        np.testing.assert_allclose(p[~lost], delayed[~lost])
        np.testing.assert_allclose(p[lost], last[0][lost] + last[1][lost] * env.control_dt)  # extrapolated
        np.testing.assert_allclose(unc[lost], last[2][lost] + speed[lost] * env.control_dt)
        if 0 < lost[moving].sum() < moving.sum():
            mixed += 1
    assert mixed > 10  # joints drop out on their own, not the whole frame
    # The delay term uses each joint's own speed bound: the elbows' exceed the hands'.
    assert speed[JOINTS.index("left_elbow")] > speed[0] == env.bounds.max_speed
    assert speed[JOINTS.index("head")] == 0.0
    np.testing.assert_allclose(static, speed * 2 * env.control_dt)


def test_part_speed_profiles_hold_along_random_hand_motions(world):
    """‖q̇ⱼ‖ ≤ kⱼ ‖ḣ‖ at every instant, so the joints' travel is at most kⱼ times their hand's (module doc)."""
    gain, side = world.body.joint_gains(world.bounds), world.body.joint_sides()
    body, dt = world.body, 0.002
    rng = np.random.default_rng(6)
    worst = 0.0
    for _ in range(20):
        world.reset(world.robot.neutral, np.array([r.sample(rng) for r in CFG.hand_regions]))
        hands = world.hands
        joints = [body.skeleton(hands.position, hands.velocity)[0]]
        hand_path = np.zeros(2)
        for _ in range(150):
            before = hands.position.copy()
            hands.step(rng.uniform(-1, 1, (2, 3)) * world.bounds.max_acceleration, dt)
            hand_path += np.linalg.norm(hands.position - before, axis=1)
            joints.append(body.skeleton(hands.position, hands.velocity)[0])
            pos, vel = body.skeleton(hands.position, hands.velocity)
            speed = np.linalg.norm(vel, axis=1)
            hand_speed = np.linalg.norm(hands.velocity, axis=1)
            driven = side >= 0
            assert np.all(speed[driven] <= gain[driven] * hand_speed[side[driven]] + 1e-9)
            assert np.all(speed[~driven] == 0.0)
        travel = np.linalg.norm(joints[-1] - joints[0], axis=1)
        driven = side >= 0
        assert np.all(travel[driven] <= gain[driven] * hand_path[side[driven]] + 1e-9)
        worst = max(worst, float((speed[driven] / np.maximum(gain[driven] * hand_speed[side[driven]], 1e-12)).max()))
    assert worst > 0.3  # the motions do exercise the bound
    speed_bound, rate = world.body.joint_bounds(world.bounds)
    np.testing.assert_allclose(speed_bound, gain * world.bounds.max_speed)
    np.testing.assert_allclose(rate, gain * world.bounds.max_acceleration)


def test_the_estimate_carries_each_parts_speed_profile():
    """speed_bound = gain × the perceived hand speed, per entry; max_speed and the rate scale the hand bounds alike."""
    env = rsis_gym.parallel_env("neutral_hold", human_model="body")
    env.reset(seed=1)
    for _ in range(8):
        env.step({"robot": np.zeros(6), "human": np.ones(6)})
    est, body, bounds = env.controller_view().human, env.world.body, env.bounds
    gain = body.entry_bounds(body.joint_gains(bounds))
    np.testing.assert_allclose(est.max_speed, gain * bounds.max_speed)
    np.testing.assert_allclose(est.max_acceleration, gain * bounds.max_acceleration)
    hand_speed = np.linalg.norm(est.velocity[:2], axis=1)
    assert hand_speed.min() > 0.05
    np.testing.assert_allclose(est.speed_bound[:2], hand_speed)  # a hand's gain is 1
    assert np.all(est.speed_bound >= np.linalg.norm(est.velocity, axis=1) - 1e-9)  # it bounds every entry's speed
    fixed = [i for i, n in enumerate(est.names) if n.startswith(("human/torso/", "human/head", "human/neck/"))]
    assert np.all(est.speed_bound[fixed] == 0.0)


def test_robot_observation_and_spaces_are_those_of_the_hands_model():
    hands = rsis_gym.parallel_env("pick_place")
    body = rsis_gym.parallel_env("pick_place", human_model="body")
    for agent in ("robot", "human"):
        assert hands.observation_space(agent) == body.observation_space(agent)
        assert hands.action_space(agent) == body.action_space(agent)
    obs, _ = body.reset(seed=0)
    assert body.observation_space("robot").contains(obs["robot"])


@pytest.mark.parametrize("value", ["Body", "", 1, None, True])
def test_unknown_human_model_is_refused(value):
    with pytest.raises(RSISOptionError, match="human_model"):
        rsis_gym.parallel_env("neutral_hold", human_model=value)


def test_planar_task_refuses_the_body():
    with pytest.raises(RSISOptionError, match="human_model='body' needs a 3-D task"):
        gym.make("rsis/PlanarReach-v0", human_model="body")
    with pytest.raises(RSISOptionError, match="human_model"):
        World("planar_reach.xml", "planar2link", CFG.bounds, 0.05, planar=True, human_model="body")


def test_hands_model_is_the_default():
    env = rsis_gym.parallel_env("neutral_hold")
    assert env.world.body is None and env.options.human_model == "hands"
    assert env.perception.names == HAND_NAMES


def test_gymnasium_check_env_with_the_body():
    env = gym.make("rsis/PickPlace-v0", human_model="body")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def test_same_seed_same_episode_with_the_body():
    def run():
        env = gym.make("rsis/NeutralHold-v0", human_model="body",
                       perception={"noise_std": 0.01, "delay_steps": 1, "dropout": 0.2})
        env.action_space.seed(7)
        env.reset(seed=7)
        out = []
        for _ in range(25):
            obs, _, _, _, info = env.step(env.action_space.sample())
            out.append((obs, info["min_distance"], env.unwrapped.controller_view().human.position))
        return out

    for (o1, d1, p1), (o2, d2, p2) in zip(run(), run()):
        np.testing.assert_array_equal(o1, o2)
        assert d1 == d2
        np.testing.assert_array_equal(p1, p2)


def test_the_body_is_drawn_from_the_default_camera():
    env = gym.make("rsis/NeutralHold-v0", human_model="body", render_mode="rgb_array", width=160,
                   height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3)
    core = env.unwrapped.core
    model = core.world.model
    renderer = mujoco.Renderer(model, height=120, width=160)
    renderer.enable_segmentation_rendering()
    renderer.update_scene(core.world.data, camera=core._camera)
    seen = renderer.render()[..., 0]  # geom id per pixel (−1: none)
    renderer.close()
    names = {model.geom(int(g)).name for g in np.unique(seen) if g >= 0}
    for part in ("torso", "head", "left_upper_arm", "right_forearm", "left_leg", "hair"):
        assert f"human/{part}" in names, part
    person = np.isin(seen, [g for g in range(model.ngeom) if model.geom(g).name.startswith("human/")])
    assert person.mean() > 0.05  # a person, not two balls
    np.testing.assert_allclose(model.geom_rgba[model.geom("human/left_hand").id], (0.90, 0.72, 0.60, 1.0))
    env.close()


def test_part_distances_match_the_general_closest_points():
    from rsis_gym.geometry import segment_point, segment_segment

    env = gym.make("rsis/PickPlace-v0", human_model="body")
    env.action_space.seed(8)
    env.reset(seed=8)
    world = env.unwrapped.core.world
    m, d = world.model, world.data
    for _ in range(60):
        env.step(env.action_space.sample())
        a, b = world.capsule_segments()
        got = world.part_distances()
        for j, name in enumerate(world.part_names):
            g = m.geom(name).id
            r = m.geom_size[g, 0] + np.array([m.geom(n).size[0] for n in world.robot.capsule_names])
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                want = segment_point(a, b, d.geom_xpos[g]).distance - r
            else:
                off = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
                want = segment_segment(a, b, d.geom_xpos[g] - off, d.geom_xpos[g] + off).distance - r
            np.testing.assert_allclose(got[:, j], want, atol=1e-12)
        assert world.min_distance() == got[:, 1:].min()  # every part but the receiving left hand
    np.testing.assert_allclose(world.hand_distances(), got[:, :2])


def test_numerical_bounds_hold_on_a_finer_grid(world):
    from rsis_gym.human_body import BOUND_MARGIN, arm_motion_bounds

    ik, b = world.body.ik, world.bounds
    key = (tuple(map(tuple, ik.shoulder.tolist())), ik.upper, ik.lower, b.workspace_low, b.workspace_high)
    j, h = arm_motion_bounds(*key)
    j_fine, h_fine = arm_motion_bounds(*key, samples=4000, radii=32)
    assert j_fine / BOUND_MARGIN <= j and h_fine / BOUND_MARGIN <= h


def test_hand_brakes_at_the_reach_within_the_acceleration_bound(world):
    ik, hands, b = world.body.ik, world.hands, world.bounds
    start = ik.shoulder[1] + 0.35 * ik.forward[1]
    hands.reset(np.array([[0.9, 0.3, 0.5], start]))
    dt, pushed = 0.01, 0
    for _ in range(200):  # full acceleration straight out along the arm
        v0 = hands.velocity[1].copy()
        hands.step(np.array([np.zeros(3), b.max_acceleration * ik.forward[1]]), dt)
        assert np.linalg.norm(hands.velocity[1] - v0) <= b.max_acceleration * dt * (1 + 1e-9)
        r = np.linalg.norm(hands.position[1] - ik.shoulder[1])
        assert r <= ik.r_max + 1e-9
        pushed += r > ik.r_max - 1e-3
    assert pushed > 100  # it got to the reach and stayed there
    assert np.linalg.norm(hands.velocity[1]) < 0.05  # braked, not clipped at speed


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_body_env_copy_steps_as_the_original(how):
    import copy
    import pickle

    env = gym.make("rsis/PickPlace-v0", human_model="body")
    env.reset(seed=9)
    rng = np.random.default_rng(10)
    for _ in range(3):
        env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    for action in rng.uniform(-1, 1, (5, *env.action_space.shape)):
        obs_c, r_c, *_, info_c = clone.step(action)
        obs, r, *_, info = env.step(action)
        np.testing.assert_array_equal(obs_c, obs)
        assert r_c == r and info_c == info
    np.testing.assert_array_equal(clone.unwrapped.core.world.data.mocap_pos, env.unwrapped.core.world.data.mocap_pos)


def test_arm_quaternions_point_the_bodies_along_their_segments():
    from rsis_gym.human_body import arm_quaternions

    rng = np.random.default_rng(11)
    segments = np.vstack([rng.normal(size=(50, 3)), [[0, 0, -1.0], [0, 0, 1.0], [1e-9, 0, -0.3]]])
    for segment, q in zip(segments, arm_quaternions(segments)):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, q)
        np.testing.assert_allclose(np.linalg.norm(q), 1.0)
        np.testing.assert_allclose(rot.reshape(3, 3)[:, 2], segment / np.linalg.norm(segment), atol=1e-8)


def test_body_stance_moves_the_whole_person_and_refuses_what_the_shield_cannot_cover():
    far = rsis_gym.parallel_env("neutral_hold", human_model="body")
    near = rsis_gym.parallel_env("neutral_hold", human_model="body", body_stance=0.2)
    np.testing.assert_allclose(near.world.body.ik.shoulder - far.world.body.ik.shoulder, [[-0.2, 0, 0]] * 2,
                               atol=1e-12)
    fixed = [JOINTS.index(j) for j in ("head", "neck", "spine_base", "spine_mid", "left_shoulder", "right_shoulder")]
    np.testing.assert_allclose(near.world.body.fixed[fixed] - far.world.body.fixed[fixed], [[-0.2, 0, 0]] * 6,
                               atol=1e-12)
    g = far.world.model.geom("human/head").id
    far.reset(seed=0)
    near.reset(seed=0)
    np.testing.assert_allclose(near.world.data.geom_xpos[g] - far.world.data.geom_xpos[g], [-0.2, 0, 0], atol=1e-12)
    with pytest.raises(rsis_gym.RSISOptionError, match="keep-out cylinder"):
        rsis_gym.parallel_env("neutral_hold", human_model="body", body_stance=0.3)
    with pytest.raises(rsis_gym.RSISOptionError, match="needs human_model='body'"):
        rsis_gym.parallel_env("neutral_hold", body_stance=0.1)
    with pytest.raises(rsis_gym.RSISOptionError, match="body_stance"):
        rsis_gym.parallel_env("neutral_hold", human_model="body", body_stance=-0.1)
