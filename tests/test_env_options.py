"""Strict env options and actions: every bad value raises the project's error naming what was expected."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym
from rsis_gym import HumanBounds, PerceptionConfig, RSISActionError, RSISOptionError

MAKERS = {
    "gym.make": lambda **options: gym.make("rsis/PlanarReach-v0", **options),
    "parallel_env": lambda **options: rsis_gym.parallel_env("planar_reach", **options),
}

BAD_OPTIONS = [
    # The cases of issue #15: each was coerced or silently replaced by a default.
    ("control_dt", True, "control_dt must be a finite real number > 0"),
    ("d_min", "0.1", "d_min must be a finite real number ≥ 0"),
    ("human_bounds", 0, "human_bounds must be None, a HumanBounds or a dict"),
    ("perception", 0, "perception must be None, a PerceptionConfig or a dict"),
    ("human_substeps", 0, "human_substeps must be an integer ≥ 1"),
    ("terminate_on_collision", "no", "terminate_on_collision must be a bool"),
    # More of the same kinds.
    ("control_dt", float("inf"), "control_dt must be a finite real number > 0"),
    ("control_dt", 0.0, "control_dt must be a finite real number > 0"),
    ("control_dt", 0.003, "control_dt must be a positive multiple of the physics timestep"),
    ("d_min", -0.1, "d_min must be a finite real number ≥ 0"),
    ("d_min", float("nan"), "d_min must be a finite real number ≥ 0"),
    ("human_substeps", 2.5, "human_substeps must be an integer ≥ 1"),
    ("human_substeps", True, "human_substeps must be an integer ≥ 1"),
    ("max_episode_steps", 0, "max_episode_steps must be an integer ≥ 1"),
    ("max_episode_steps", 10.0, "max_episode_steps must be an integer ≥ 1"),
    ("width", 0, "width must be an integer ≥ 1"),
    ("height", "480", "height must be an integer ≥ 1"),
    ("terminate_on_collision", 1, "terminate_on_collision must be a bool"),
    ("terminate_on_collision", None, "terminate_on_collision must be a bool"),
    ("human_bounds", [], "human_bounds must be None, a HumanBounds or a dict"),
    ("human_bounds", {"max_sped": 1.0}, "human_bounds: unknown field"),
    ("human_bounds", {"max_speed": "1.0"}, "human_bounds: HumanBounds.max_speed must be a real number"),
    ("perception", False, "perception must be None, a PerceptionConfig or a dict"),
    ("perception", {"noise_std": True}, "perception noise_std must be a finite real number"),
    ("perception", {"dropout": "0.1"}, "perception dropout must be a finite real number"),
    ("perception", {"delay_steps": 1.5}, "perception delay_steps must be an integer"),
    ("perception", {"delay": 1}, "perception: unknown field"),
    ("human_reward", None, "unknown human_reward"),
    ("render_mode", 0, "unknown render_mode"),
]


# gym.make reads max_episode_steps (its TimeLimit checks it) and render_mode itself before the env
# sees them; the core sees the others either way.
CASES = [pytest.param(maker, *case, id=f"{maker}-{case[0]}={case[1]!r}") for maker in MAKERS for case in BAD_OPTIONS
         if not (maker == "gym.make" and case[0] in ("max_episode_steps", "render_mode"))]


@pytest.mark.parametrize("maker, option, value, message", CASES)
def test_bad_option_raises_naming_it(maker, option, value, message):
    with pytest.raises(RSISOptionError, match=re.escape(message)) as caught:
        MAKERS[maker](**{option: value})
    # ... and says what it got: the value, or the offending field of a dict.
    received = [*map(repr, value), *map(repr, value.values())] if isinstance(value, dict) else [repr(value)]
    assert any(r in str(caught.value) for r in received), caught.value


def test_bad_task_name_type():
    with pytest.raises(RSISOptionError, match="unknown task"):
        rsis_gym.parallel_env(["planar_reach"])  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def robot_env():
    env = gym.make("rsis/PlanarReach-v0")
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("action", ["abc", {"robot": [0.0, 0.0]}, None, ["0.1", "0.2"], [True, False],
                                    [0.1, None]], ids=repr)
def test_non_numeric_action_raises(robot_env, action):
    with pytest.raises(RSISActionError, match=re.escape("robot action must be a numeric array of shape (2,)")):
        robot_env.step(action)


def test_parallel_env_actions_must_be_a_dict():
    env = rsis_gym.parallel_env("planar_reach")
    env.reset(seed=0)
    with pytest.raises(RSISActionError, match="actions must be a dict with keys"):
        env.step("robot")  # type: ignore[arg-type]
    with pytest.raises(RSISActionError, match=re.escape("human action must be a numeric array of shape (6,)")):
        env.step({"robot": np.zeros(2), "human": "still"})


def test_defaults_construct_and_step(robot_env):
    core = robot_env.unwrapped.core
    opts = core.options
    assert (opts.control_dt, opts.human_substeps, opts.terminate_on_collision) == (0.05, 5, False)
    assert opts.human_bounds == core.task.config.bounds and opts.perception == PerceptionConfig()
    obs, reward, *_ = robot_env.step(np.zeros(2, dtype=np.float32))
    assert robot_env.observation_space.contains(obs) and np.isfinite(reward)


def test_valid_values_construct_and_step():
    env = rsis_gym.parallel_env(
        "planar_reach", control_dt=np.float64(0.1), d_min=0, human_bounds={"max_speed": 1}, human_substeps=np.int64(2),
        perception={"noise_std": np.float64(0.01), "delay_steps": np.int64(1)}, terminate_on_collision=np.True_,
        max_episode_steps=3, human_reward="cooperative", width=32, height=24,
    )
    assert env.control_dt == 0.1 and env.d_min == 0.0 and env.bounds.max_speed == 1.0
    assert env.terminate_on_collision is True and env.options.human_substeps == 2
    assert env.perception.config == PerceptionConfig(noise_std=0.01, delay_steps=1)
    assert rsis_gym.parallel_env("planar_reach", human_bounds=HumanBounds(max_speed=1.0)).bounds.max_speed == 1.0
    env.reset(seed=1)
    for _ in range(3):
        actions = {"robot": [0.1, -0.1], "human": np.zeros(6, dtype=np.int64)}  # lists and ints are numeric
        _, rewards, _, truncations, _ = env.step(actions)
        assert rewards["robot"] == rewards["human"]
    assert truncations == {"robot": True, "human": True}
