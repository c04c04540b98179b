"""The world's physics: realised accelerations, contacts vs. the collision flag, hand bounds, suction."""

from __future__ import annotations

import copy

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import agents
import rsis_gym
from rsis_gym.geometry import capsule_sphere_distance
from rsis_gym.state import HumanBounds
from rsis_gym.tasks.pick_place import Phase
from rsis_gym.world import HAND_NAMES, World


@pytest.mark.parametrize("scene, robot", [("planar_reach.xml", "planar2link"), ("neutral_hold.xml", "lrmate200id7l")])
def test_realised_acceleration_equals_command(scene, robot):
    world = World(scene, robot, HumanBounds(keep_out_radius=0.3), control_dt=0.05)
    rng = np.random.default_rng(0)
    lim = world.robot.limits.acceleration
    for k in range(30):
        if k % 3 == 0:  # short bursts from neutral keep the joints away from their (physical) limits
            world.reset(world.robot.neutral, np.array([[1.3, 1.3, 1.0], [1.3, -1.3, 1.0]]))
        u = rng.uniform(-0.5, 0.5, world.robot.nq) * lim
        q0, dq0 = world.q, world.dq
        world.step(u, np.zeros((2, 3)))
        realised = (world.dq - dq0) / world.control_dt
        # Within 2% of the acceleration bound, and the position follows q0 + dq0 t + u t²/2.
        assert np.all(np.abs(realised - u) < 0.02 * lim)
        expected_q = q0 + dq0 * world.control_dt + 0.5 * u * world.control_dt**2
        assert np.all(np.abs(world.q - expected_q) < 0.02 * lim * world.control_dt**2)


def _robot_human_contacts(env, any_hand=False, data=None):
    """Independent count: contacts between a robot/... geom and an obstacle hand's (or any human) geom."""
    u = env.unwrapped
    model, data = u.model, u.data if data is None else data
    obstacles = {HAND_NAMES[i] for i in u.core.world.obstacles}
    n = 0
    for c in data.contact[: data.ncon] if data.ncon else []:
        names = {model.geom(int(c.geom1)).name, model.geom(int(c.geom2)).name}
        human = any(x.startswith("human/") for x in names) if any_hand else bool(names & obstacles)
        n += any(x.startswith("robot/") for x in names) and human
    return n


def _final_state(env) -> mujoco.MjData:
    """A copy of the env's MuJoCo data with everything recomputed from its qpos/qvel/mocap (mj_forward)."""
    u = env.unwrapped
    fresh = copy.copy(u.data)  # a full copy (MuJoCo 3.2 has no mj_copyData)
    mujoco.mj_forward(u.model, fresh)
    return fresh


@pytest.mark.parametrize("env_id", list(rsis_gym.ENV_IDS))
def test_collision_flag_is_mujoco_contact(env_id):
    # With one contact check per period, `collision` and `human_contact` must equal MuJoCo's
    # contacts of the final state (recomputed by mj_forward on a copy, not the world's own data).
    env = gym.make(env_id, human=agents.make_human("approach", hand="both", chase=True), human_substeps=1)
    seen = seen_any = 0
    for seed in range(4):
        env.reset(seed=seed)
        env.action_space.seed(seed)
        for _ in range(120):
            *_, term, trunc, info = env.step(env.action_space.sample())
            final = _final_state(env)
            contacts = _robot_human_contacts(env, data=final)
            assert info["collision"] == (contacts > 0)
            assert info["human_contact"] == (_robot_human_contacts(env, any_hand=True, data=final) > 0)
            assert info["human_contact"] >= info["collision"]
            world = env.unwrapped.core.world
            assert (world.contact_speed > 0) == info["human_contact"]
            seen_any += info["human_contact"] and not info["collision"]
            if info["collision"]:
                seen += 1
                assert info["min_distance"] < 1e-3  # contact means the geometries touch
            elif info["min_distance"] < -1e-2:
                pytest.fail(f"min_distance {info['min_distance']} overlaps without a MuJoCo contact")
            if term or trunc:
                break
    assert seen > 0, "the approaching human never touched the randomly moving arm: test does not discriminate"
    if env_id != "rsis/NeutralHold-v0":  # only reach and pick-and-place have a non-obstacle hand
        assert seen_any > 0, "the receiving hand never touched the arm: human_contact is not discriminated"


def test_collision_flag_catches_contacts_between_samples():
    env = gym.make("rsis/PlanarReach-v0", human="approach")
    env.reset(seed=0)
    for _ in range(200):
        *_, term, trunc, info = env.step(env.action_space.sample())
        if _robot_human_contacts(env):
            assert info["collision"]
        if term or trunc:
            env.reset()


@pytest.mark.parametrize("human", ["waypoints", "random", "approach", "handover"])
@pytest.mark.parametrize("env_id", list(rsis_gym.ENV_IDS))
def test_hands_obey_bounds(env_id, human):
    env = gym.make(env_id, human=human)
    b = env.unwrapped.core.bounds
    world = env.unwrapped.core.world
    for seed in range(2):
        env.reset(seed=seed)
        prev = world.hands.velocity.copy()
        env.action_space.seed(seed)
        for _ in range(100):
            *_, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                break
            p, v = world.hands.position, world.hands.velocity
            assert np.all(np.linalg.norm(v, axis=1) <= b.max_speed + 1e-9)
            assert np.all(np.hypot(p[:, 0], p[:, 1]) >= b.keep_out_radius - 1e-9)
            assert np.all(p >= np.array(b.workspace_low) - 1e-9) and np.all(p <= np.array(b.workspace_high) + 1e-9)
            # Acceleration bound (boundary projections only remove velocity, never add it).
            dv = np.linalg.norm(v - prev, axis=1) / env.unwrapped.control_dt
            assert np.all((dv <= b.max_acceleration + 1e-6) | (np.linalg.norm(v, axis=1) <= np.linalg.norm(prev, axis=1)))
            prev = v.copy()


def test_mocap_hands_follow_dynamics():
    env = gym.make("rsis/NeutralHold-v0", human="waypoints")
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    u = env.unwrapped
    mocap = u.data.mocap_pos[u.model.body_mocapid[u.core.world.hand_bodies]]
    np.testing.assert_allclose(mocap, u.core.world.hands.position)


def test_min_distance_matches_mj_geom_distance():
    env = gym.make("rsis/NeutralHold-v0", human="random")
    env.reset(seed=2)
    u = env.unwrapped
    world = u.core.world
    for _ in range(10):
        env.step(env.action_space.sample())
        ours = world.hand_distances()
        for i, cap in enumerate(world.robot.capsule_names):
            for j, hand in enumerate(("human/left_hand", "human/right_hand")):
                ref = mujoco.mj_geomDistance(u.model, u.data, u.model.geom(cap).id, u.model.geom(hand).id, 10.0, None)
                assert ours[i, j] == pytest.approx(ref, abs=1e-6)


def test_suction_grasps_only_at_the_workpiece():
    env = gym.make("rsis/PickPlace-v0", human="handover")
    env.reset(seed=0)
    world = env.unwrapped.core.world
    world.set_suction(True)  # tool far above the workpiece: nothing happens
    assert not world.grasped


def test_suction_seals_only_on_a_nearly_still_tool():
    """At the workpiece's top, a tool tip sweeping past does not grasp; a still one does."""
    from planners.expert import PickPlaceExpert
    from rsis_gym.world import GRASP_SPEED

    env = gym.make("rsis/PickPlace-v0", human="handover")
    obs, _ = env.reset(seed=0)
    world = env.unwrapped.core.world
    expert = PickPlaceExpert(env)
    for _ in range(400):  # the expert descends to the workpiece and grasps
        obs, *_ = env.step(expert.predict(obs)[0])
        if world.grasped:
            break
    assert world.grasped
    data = world.data
    world.set_suction(False)
    qvel = data.qvel.copy()
    data.qvel[:] = 0.0
    data.qvel[0] = 2.0  # the base joint sweeps the tip sideways at ~1 m/s
    mujoco.mj_forward(world.model, data)
    speed = np.zeros(6)
    mujoco.mj_objectVelocity(world.model, data, mujoco.mjtObj.mjOBJ_SITE, world._tcp, speed, 0)
    assert np.linalg.norm(speed[3:]) > GRASP_SPEED
    world.set_suction(True)
    assert not world.grasped
    data.qvel[:] = 0.0
    mujoco.mj_forward(world.model, data)
    world.set_suction(True)
    assert world.grasped
    data.qvel[:] = qvel


def test_scripted_expert_completes_pick_and_place():
    from planners.expert import PickPlaceExpert

    env = gym.make("rsis/PickPlace-v0", human="handover")
    expert = PickPlaceExpert(env)
    successes = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        expert.reset()
        phases = {info["phase"]}
        for _ in range(400):
            action, _ = expert.predict(obs)
            obs, _, term, trunc, info = env.step(action)
            phases.add(info["phase"])
            if term or trunc:
                break
        assert not info["collision"]
        successes += info["is_success"]
        assert phases == set(range(1, 9)) if info["is_success"] else True
    assert successes == 3
    assert env.unwrapped.task.phase == Phase.RETREAT


# --- any-hand contact -------------------------------------------------------------------------------


def test_human_contact_sees_the_receiving_hand_on_the_arm():
    # PlanarReach: the left hand is the goal, not an obstacle. Laid on link 2 it is a human contact
    # (and a robot_env contact) but not a collision.
    env = rsis_gym.parallel_env("planar_reach")
    env.reset(seed=0)
    world = env.world
    world.reset(world.robot.neutral, np.array([[1.5, 0.0, 0.0], [1.0, -2.0, 0.0]]))  # arm along +x
    assert world.human_contact and world.robot_env_contact and not world.collision
    assert world.contact_speed == 0.0  # at rest after reset
    _, _, _, _, infos = env.step({"robot": np.zeros(2), "human": np.zeros(6)})
    info = infos["robot"]
    assert info["human_contact"] and not info["collision"]
    # Moved away: no contact of any kind, and no contact speed.
    world.reset(world.robot.neutral, np.array([[1.5, 1.0, 0.0], [1.0, -2.0, 0.0]]))
    _, _, _, _, infos = env.step({"robot": np.zeros(2), "human": np.zeros(6)})
    assert not infos["robot"]["human_contact"] and world.contact_speed == 0.0


def test_human_contact_includes_obstacle_hands():
    env = rsis_gym.parallel_env("neutral_hold")
    env.reset(seed=0)
    world = env.world
    tcp = world.tcp
    world.reset(world.robot.neutral, np.array([[0.5, 1.0, 1.0], tcp]))  # right hand on the tool tip
    _, _, _, _, infos = env.step({"robot": np.zeros(6), "human": np.zeros(6)})
    assert infos["robot"]["collision"] and infos["robot"]["human_contact"]


def test_contact_speed_is_the_arm_speed_at_the_contact():
    # The planar arm swings link 2 into the (fixed) left hand at full acceleration.
    from rsis_gym.tasks import TASKS

    cfg = TASKS["planar_reach"].config
    world = World(cfg.scene, cfg.robot, cfg.bounds, control_dt=0.05, planar=True, obstacles=cfg.obstacles)
    world.reset(np.array([-0.3, 0.0]), np.array([[1.5, 0.0, 0.0], [1.0, -2.0, 0.0]]))
    u = np.array([world.robot.limits.acceleration[0], 0.0])
    speeds = []
    for _ in range(10):
        before = np.abs(world.dq).max()
        world.step(u, np.zeros((2, 3)))
        if world.human_contact:
            speeds.append(world.contact_speed)
            # A sample of |θ̇| inside the period: at least the slower end, and not below 1 rad/s here.
            assert world.contact_speed >= min(before, np.abs(world.dq).max()) - 1e-9
        else:
            assert world.contact_speed == 0.0
    assert speeds and min(speeds) > 1.0


# --- the state obs describes ------------------------------------------------------------------------


@pytest.mark.parametrize("task", ["planar_reach", "neutral_hold", "pick_place"])
def test_measurements_describe_the_final_state(task):
    # min_distance, capsule segments and the tool tip after a step with the arm moving fast, against
    # the controller-side Pinocchio kinematics of the final q and the hand positions (independent
    # of MuJoCo's geom poses). mj_step alone leaves the geoms one timestep behind: ~1.5 mm here.
    from rsis_gym.tasks import TASKS

    cfg = TASKS[task].config
    world = World(cfg.scene, cfg.robot, cfg.bounds, control_dt=0.05, planar=cfg.planar, obstacles=cfg.obstacles)
    robot = world.robot
    hands = np.array([[0.9, 1.0, 0.0], [0.9, -1.0, 0.0]]) if cfg.planar else np.array([[0.6, 0.6, 0.8],
                                                                                       [0.6, -0.6, 0.8]])
    world.reset(robot.neutral, hands)
    u = robot.limits.acceleration * np.where(np.arange(robot.nq) % 2, -1.0, 1.0)
    if robot.nq == 6:
        u[1] = u[2] = 0.0  # shoulder and elbow still: the arm stays above the table
    fastest = 0.0
    for _ in range(4):
        world.step(u, np.full((2, 3), 2.0) * np.array([1.0, 1.0, 0.0 if cfg.planar else 1.0]))
        kin = robot.kinematics(world.q, world.dq)
        a, b = world.capsule_segments()
        # Same segments; MuJoCo's axis of a fromto capsule runs to → from, Pinocchio's from → to.
        same = np.maximum(np.abs(a - kin.capsules.a).max(axis=1), np.abs(b - kin.capsules.b).max(axis=1))
        swapped = np.maximum(np.abs(a - kin.capsules.b).max(axis=1), np.abs(b - kin.capsules.a).max(axis=1))
        assert np.minimum(same, swapped).max() < 1e-9
        dist, _ = capsule_sphere_distance(kin.capsules.a[:, None], kin.capsules.b[:, None],
                                          kin.capsules.radius[:, None], world.hands.position[None],
                                          world.hand_radius[None])
        np.testing.assert_allclose(world.hand_distances(), dist, rtol=0, atol=1e-9)
        assert abs(world.min_distance() - dist[:, list(world.obstacles)].min()) < 1e-9
        tip = "robot/tcp" if robot.nq == 6 else "robot/ee"
        np.testing.assert_allclose(world.tcp, robot.frame_position(world.q, tip), rtol=0, atol=1e-9)
        fastest = max(fastest, float(np.abs(world.dq).max()))
    assert fastest > 0.5 * robot.limits.velocity.min()  # the lag would show at this speed


def test_final_state_matches_mj_forward_and_leaves_physics_alone(monkeypatch):
    # After a step the world's geom poses and contacts are those mj_forward computes from the final
    # qpos; the extra kinematics/collision pass does not change the trajectory (reference: the same
    # steps with that pass switched off).
    def run(check: bool):
        env = gym.make("rsis/PickPlace-v0")
        env.reset(seed=4)
        rng = np.random.default_rng(4)
        u = env.unwrapped
        world = u.core.world
        qs, contacts = [], 0
        for _ in range(60):
            action = rng.uniform(-1.0, 1.0, world.robot.nq) * u.core.action_scale
            world.step(action, rng.uniform(-6.0, 6.0, (2, 3)))
            if check:
                final = _final_state(env)
                np.testing.assert_array_equal(u.data.geom_xpos, final.geom_xpos)
                np.testing.assert_array_equal(u.data.site_xpos, final.site_xpos)
                assert u.data.ncon == final.ncon
                np.testing.assert_array_equal(u.data.contact.geom[: u.data.ncon], final.contact.geom[: final.ncon])
                contacts += u.data.ncon > 0
            qs.append(np.concatenate([u.data.qpos, u.data.qvel]))
        return np.array(qs), contacts

    with_pass, contacts = run(True)
    assert contacts > 0  # the arm touched the table or a hand: contacts were compared
    monkeypatch.setattr(mujoco, "mj_kinematics", lambda m, d: None)
    monkeypatch.setattr(mujoco, "mj_collision", lambda m, d: None)
    without_pass, _ = run(False)
    np.testing.assert_array_equal(with_pass, without_pass)


def test_mass_diagonal_of_a_pendulum_is_its_analytic_inertia():
    # One hinge about y carrying a sphere of mass m, radius r at distance l: M = m l² + 2/5 m r².
    from rsis_gym.world import _mass_diagonal

    mass, r, arm = 2.0, 0.05, 0.4
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody><body><joint type="hinge" axis="0 1 0"/>'
        f'<geom type="sphere" size="{r}" pos="{arm} 0 0" mass="{mass}"/></body></worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(_mass_diagonal(model, data), [mass * arm * arm + 0.4 * mass * r * r], rtol=1e-9)
