"""The world's physics: realised accelerations, contacts vs. the collision flag, hand bounds, suction."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import agents
import rsis_gym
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


def _robot_human_contacts(env):
    """Independent count: contacts between a robot/... geom and an obstacle hand's geom."""
    u = env.unwrapped
    model, data = u.model, u.data
    obstacles = {HAND_NAMES[i] for i in u.core.world.obstacles}
    n = 0
    for c in data.contact[: data.ncon] if data.ncon else []:
        names = {model.geom(int(c.geom1)).name, model.geom(int(c.geom2)).name}
        n += any(x.startswith("robot/") for x in names) and bool(names & obstacles)
    return n


@pytest.mark.parametrize("env_id", list(rsis_gym.ENV_IDS))
def test_collision_flag_is_mujoco_contact(env_id):
    # With one contact check per period, `collision` must equal MuJoCo's end-of-step contacts.
    env = gym.make(env_id, human=agents.make_human("approach", hand="both", chase=True), human_substeps=1)
    seen = 0
    for seed in range(4):
        env.reset(seed=seed)
        env.action_space.seed(seed)
        for _ in range(120):
            *_, term, trunc, info = env.step(env.action_space.sample())
            contacts = _robot_human_contacts(env)
            assert info["collision"] == (contacts > 0)
            if info["collision"]:
                seen += 1
                assert info["min_distance"] < 1e-3  # contact means the geometries touch
            elif info["min_distance"] < -1e-2:
                pytest.fail(f"min_distance {info['min_distance']} overlaps without a MuJoCo contact")
            if term or trunc:
                break
    assert seen > 0, "the approaching human never touched the randomly moving arm: test does not discriminate"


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
