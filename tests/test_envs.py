"""Gymnasium / PettingZoo / SB3 conformance, determinism and bad input of the registered envs."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import agents
import rsis_gym
from rsis_gym.core import RSISActionError, RSISOptionError

ROBOT_IDS = list(rsis_gym.ENV_IDS)
HUMAN_IDS = [i.replace("-v0", "Human-v0") for i in ROBOT_IDS]
TASKS = list(rsis_gym.ENV_IDS.values())


@pytest.mark.parametrize("env_id", ROBOT_IDS + HUMAN_IDS)
def test_gymnasium_check_env(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    # No warnings at all: the observation boxes are finite (rsis_gym.spaces).
    assert [str(w.message) for w in caught] == []
    env.close()


@pytest.mark.parametrize("env_id", ROBOT_IDS + HUMAN_IDS)
def test_sb3_check_env(env_id):
    from stable_baselines3.common import env_checker as sb3_checker

    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env.unwrapped, warn=True)
    messages = [str(w.message) for w in caught]
    assert messages == []


@pytest.mark.parametrize("task", TASKS)
def test_parallel_api(task):
    parallel_api_test(rsis_gym.parallel_env(task), num_cycles=50)


@pytest.mark.parametrize("task", TASKS)
def test_parallel_seed(task):
    parallel_seed_test(lambda: rsis_gym.parallel_env(task), num_cycles=30)


def _rollout(env_id, seed, steps=40, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    traj = [obs]
    for _ in range(steps):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        traj.append(np.append(obs, [reward, info["min_distance"]]))
        if term or trunc:
            break
    return traj


@pytest.mark.parametrize("env_id", ROBOT_IDS)
@pytest.mark.parametrize("human", ["waypoints", "random", "approach"])
def test_same_seed_same_episode(env_id, human):
    a = _rollout(env_id, 3, human=human)
    b = _rollout(env_id, 3, human=human)
    c = _rollout(env_id, 4, human=human)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


@pytest.mark.parametrize("env_id", ROBOT_IDS)
def test_info_keys(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    expected = {"min_distance", "collision", "human_contact", "violation", "is_success"}
    if env_id == "rsis/PickPlace-v0":
        expected.add("phase")
    assert expected <= set(info)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert expected <= set(info)
    assert isinstance(info["human_contact"], bool) and info["human_contact"] >= info["collision"]
    assert info["violation"] == (info["min_distance"] < env.unwrapped.d_min)


def test_render_rgb_array():
    env = gym.make("rsis/PickPlace-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0  # not a blank image
    env.close()


# --- bad input ------------------------------------------------------------------------------------


@pytest.fixture
def planar():
    env = gym.make("rsis/PlanarReach-v0")
    env.reset(seed=0)
    return env


def test_wrong_action_shape(planar):
    with pytest.raises(RSISActionError, match=r"shape \(2,\)"):
        planar.step(np.zeros(3, dtype=np.float32))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action(planar, bad):
    with pytest.raises(RSISActionError, match="NaN or inf"):
        planar.step(np.array([0.0, bad], dtype=np.float32))


def test_out_of_range_action_saturates():
    def final_obs(action):
        env = gym.make("rsis/PlanarReach-v0", human="random")
        env.reset(seed=1)
        for _ in range(3):
            obs, *_ = env.step(action)
        return obs

    np.testing.assert_array_equal(final_obs(np.array([5.0, -7.0])), final_obs(np.array([1.0, -1.0])))


def test_unknown_option():
    with pytest.raises(RSISOptionError, match="expected any of"):
        gym.make("rsis/PlanarReach-v0", contrl_dt=0.1)


def test_unknown_task():
    with pytest.raises(RSISOptionError, match="expected one of"):
        rsis_gym.parallel_env("juggle")


@pytest.mark.parametrize("option, value, pattern", [
    ("control_dt", 0.003, "multiple of the physics timestep"),
    ("control_dt", -1.0, "control_dt must be a finite real number > 0"),
    ("d_min", float("nan"), "d_min"),
    ("human_reward", "spiteful", "expected one of"),
    ("render_mode", "ascii", "render_mode"),
    ("perception", {"delay_steps": -1}, "delay_steps"),
    ("human_bounds", {"max_speed": 0.0}, "max_speed"),
    ("human_bounds", {"keep_out_height": -1.0}, "keep_out_height"),
    ("human_bounds", {"workspace_low": (float("nan"), 0.0, 0.0)}, "workspace_low"),
    ("human_bounds", {"max_acceleration": True}, "max_acceleration"),
])
def test_invalid_option_values(option, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        gym.make("rsis/NeutralHold-v0", **{option: value})


def test_unknown_human_name():
    with pytest.raises(agents.UnknownHumanError, match="expected one of"):
        gym.make("rsis/PlanarReach-v0", human="zombie")


def test_human_object_without_act():
    with pytest.raises(rsis_gym.HumanAgentError, match=r"reset\(seed\) and act\(obs\)"):
        gym.make("rsis/PlanarReach-v0", human=object())


def test_custom_human_object_drives_hands():
    class Still:
        def reset(self, seed=None):
            pass

        def act(self, obs):
            return np.zeros(6, dtype=np.float32)

    env = gym.make("rsis/NeutralHold-v0", human=Still())
    env.reset(seed=0)
    before = env.unwrapped.core.world.hands.position.copy()
    for _ in range(5):
        env.step(np.zeros(6, dtype=np.float32))
    np.testing.assert_array_equal(env.unwrapped.core.world.hands.position, before)


def test_human_wrong_action_shape_is_named():
    class Bad:
        def reset(self, seed=None):
            pass

        def act(self, obs):
            return np.zeros(2)

    env = gym.make("rsis/PlanarReach-v0", human=Bad())
    env.reset(seed=0)
    with pytest.raises(RSISActionError, match=r"human action must have shape \(6,\)"):
        env.step(np.zeros(2, dtype=np.float32))


def test_step_after_end_raises():
    env = rsis_gym.parallel_env("planar_reach", max_episode_steps=1)
    env.reset(seed=0)
    env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"robot": np.zeros(2), "human": np.zeros(6)})


@pytest.mark.parametrize("env_id", ROBOT_IDS)
def test_each_env_documents_its_version_history(env_id):
    """As Gymnasium's v5 envs do: the task's docstring lists what each version changed."""
    import sys

    from rsis_gym import ENV_IDS
    from rsis_gym.tasks import TASKS

    doc = sys.modules[TASKS[ENV_IDS[env_id]].__module__].__doc__ or ""
    version = env_id.rsplit("-", 1)[1]
    assert "Version history" in doc and f"* {version}, rsis-gym " in doc, env_id
