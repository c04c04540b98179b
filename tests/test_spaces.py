"""Finite observation bounds, their containment on random rollouts, and PettingZoo's global state."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, state_test
from pettingzoo.utils.conversions import parallel_to_aec

import rsis_gym
from rsis_gym.robot import RobotModel
from rsis_gym.spaces import interval, reach_box

ROBOT_IDS = list(rsis_gym.ENV_IDS)
HUMAN_IDS = [i.replace("-v0", "Human-v0") for i in ROBOT_IDS]
TASKS = list(rsis_gym.ENV_IDS.values())
NOISY = dict(noise_std=0.05, velocity_noise_std=0.3, dropout=0.2)


def raw_rows(env):
    """The core's unclipped float64 observation rows for its current estimate."""
    core = env.unwrapped.core
    return core._raw_observations(core._estimate)


def roll(env_id, seeds, steps, **kwargs):
    """Yield (env, obs, info) for every step of random-action episodes."""
    env = gym.make(env_id, max_episode_steps=steps, **kwargs)
    for seed in seeds:
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        yield env, obs, info
        while True:
            obs, _, terminated, truncated, info = env.step(env.action_space.sample())
            yield env, obs, info
            if terminated or truncated:
                break


@pytest.mark.parametrize("env_id", ROBOT_IDS + HUMAN_IDS)
def test_observation_spaces_are_finite_boxes(env_id):
    env = gym.make(env_id)
    for space in (env.observation_space, env.unwrapped.human_observation_space if "Human" not in env_id else None):
        if space is None:
            continue
        assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
        assert (space.low < space.high).all()


@pytest.mark.parametrize("env_id", ROBOT_IDS)
@pytest.mark.parametrize("human", ["random", "approach"])
def test_true_state_lies_in_the_bounds_unless_the_arm_is_pushed(env_id, human):
    # Exact perception: every entry is the true state. The bounds are derived for an arm no hand
    # presses (rsis_gym.spaces), so untouched steps must need no clipping; the observation itself
    # is in the space on every step.
    touched = untouched = 0
    for env, obs, _ in roll(env_id, range(3), 200, human=human):
        core = env.unwrapped.core
        assert env.observation_space.contains(obs)
        assert core.observation_space("human").contains(env.unwrapped._human_obs)
        if core.world.touched:
            touched += 1
            continue
        untouched += 1
        for agent, row in raw_rows(env).items():
            space = core.observation_space(agent)
            assert space.contains(row.astype(np.float32)), (agent, np.flatnonzero(~((row >= space.low) &
                                                                                    (row <= space.high))))
    assert untouched > 400


@pytest.mark.parametrize("env_id", HUMAN_IDS)
def test_human_view_observations_lie_in_the_bounds(env_id):
    for env, obs, _ in roll(env_id, range(2), 200):
        assert env.observation_space.contains(obs)
        assert env.unwrapped.core.observation_space("robot").contains(env.unwrapped._robot_obs)


@pytest.mark.parametrize("env_id", ROBOT_IDS)
def test_noisy_perception_is_clipped_into_the_bounds(env_id):
    clipped = 0
    n = gym.make(env_id).unwrapped.robot.nq
    for env, obs, _ in roll(env_id, range(2), 200, human="random", perception=NOISY):
        assert env.observation_space.contains(obs)
        raw = raw_rows(env)["robot"]
        clipped += not np.array_equal(obs, raw.astype(np.float32))
        if not env.unwrapped.core.world.touched:  # the true joint state and tool tip are not clipped
            assert np.array_equal(obs[: 2 * n + 3], raw[: 2 * n + 3].astype(np.float32))
    assert clipped > 0  # the noise does leave the box, so the clipping is exercised


def test_hand_entries_are_the_workspace_box_and_the_speed_bound():
    # The hands' entries are the human bounds' workspace box and ±max_speed, exactly.
    env = gym.make("rsis/PlanarReach-v0")
    core = env.unwrapped.core
    b, n = core.bounds, core.robot.nq
    space = env.observation_space
    hands = slice(2 * n + 3, 2 * n + 9)
    assert np.allclose(space.low[hands], np.tile(b.workspace_low, 2))
    assert np.allclose(space.high[hands], np.tile(b.workspace_high, 2))
    assert np.allclose(space.high[2 * n + 9 : 2 * n + 15], b.max_speed)


# --- the reach box -----------------------------------------------------------------------------

PRISMATIC = """
<mujoco model="slider_arm">
  <compiler angle="radian" autolimits="true"/>
  <custom>
    <numeric name="rsis/velocity_limit" data="1 1"/>
    <numeric name="rsis/acceleration_limit" data="1 1"/>
    <numeric name="rsis/neutral" data="0 0"/>
  </custom>
  <worldbody>
    <body name="robot/carriage" pos="0 0 1">
      <joint name="slide" type="slide" axis="1 0 0" range="-0.5 2"/>
      <geom name="robot/carriage" type="capsule" fromto="0 0 0 0 0 0.2" size="0.05" mass="1"/>
      <body name="robot/link" pos="0 0 0.2">
        <joint name="hinge" type="hinge" axis="0 0 1" range="-3 3"/>
        <geom name="robot/link" type="capsule" fromto="0 0 0 0.7 0 0" size="0.05" mass="1"/>
        <site name="robot/tcp" pos="0.7 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("name", ["planar2link", "lrmate200id7l", "slider"])
def test_reach_box_holds_the_capsules_of_sampled_configurations(name, tmp_path):
    if name == "slider":
        path = tmp_path / "slider.xml"
        path.write_text(PRISMATIC)
        robot = RobotModel(path)
    else:
        robot = RobotModel.load(name)
    box = reach_box(robot)
    lim = robot.limits
    rng = np.random.default_rng(0)
    extremes = [lim.lower, lim.upper]
    points = []
    for q in [*extremes, *rng.uniform(lim.lower, lim.upper, size=(500, robot.nq))]:
        caps = robot.kinematics(q, np.zeros(robot.nq)).capsules
        points += [caps.a, caps.b]
    points = np.concatenate(points)
    assert (points >= box.low - 1e-9).all() and (points <= box.high + 1e-9).all()
    if name == "slider":  # the stroke counts: the carriage reaches x = 2, the link 0.7 beyond
        assert box.high[0] >= 2.7 - 1e-9 and points[:, 0].max() > 2.6


def test_interval_algebra():
    a, b = interval([0.0, 1.0], [1.0, 2.0]), interval([-1.0, 0.0], [0.5, 0.5])
    assert np.array_equal(a.minus(b).low, [-0.5, 0.5]) and np.array_equal(a.minus(b).high, [2.0, 2.0])
    assert np.array_equal(a.union(b).low, [-1.0, 0.0]) and np.array_equal(a.union(b).high, [1.0, 2.0])
    assert a.norm_bound() == pytest.approx(np.sqrt(5.0))


# --- PettingZoo: spaces dicts, state() and state_space -----------------------------------------


@pytest.mark.parametrize("task", TASKS)
def test_parallel_env_spaces_dicts_and_state(task):
    env = rsis_gym.parallel_env(task, human_reward="adversarial")
    assert env.observation_spaces == {a: env.observation_space(a) for a in env.possible_agents}
    assert env.action_spaces == {a: env.action_space(a) for a in env.possible_agents}
    with pytest.raises(RuntimeError, match="reset"):
        env.state()
    observations, _ = env.reset(seed=1)
    n = env.robot.nq
    for _ in range(100):
        state = env.state()
        assert state.dtype == np.float32 and env.state_space.contains(state)
        # Exact perception: the state is the robot's observation, built from the true hands.
        assert np.array_equal(state, observations["robot"])
        hands = env.world.hands
        assert np.allclose(state[2 * n + 3 : 2 * n + 15], np.concatenate([hands.position.ravel(),
                                                                            hands.velocity.ravel()]), atol=1e-6)
        observations, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
        if not env.agents:
            break


def test_state_has_the_true_hands_under_noisy_perception():
    env = rsis_gym.parallel_env("neutral_hold", perception=NOISY)
    observations, _ = env.reset(seed=0)
    n = env.robot.nq
    hands = slice(2 * n + 3, 2 * n + 15)
    state = env.state()
    assert not np.allclose(state[hands], observations["robot"][hands])  # the robot perceives noise
    assert np.allclose(state[hands], observations["human"][:12])  # the human observes the truth


@pytest.mark.parametrize("task", TASKS)
def test_pettingzoo_checkers(task):
    parallel_api_test(rsis_gym.parallel_env(task), num_cycles=30)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        state_test(parallel_to_aec(rsis_gym.parallel_env(task)), rsis_gym.parallel_env(task), num_cycles=30)
    assert [str(w.message) for w in caught] == []
