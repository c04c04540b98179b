"""The perception model: exact by default; noise, delay and dropout stay inside the reported uncertainty."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rsis_gym.perception import PerceptionConfig


def test_exact_by_default():
    env = gym.make("rsis/NeutralHold-v0", human="random")
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
        view = env.unwrapped.controller_view()
        np.testing.assert_array_equal(view.human.position, env.unwrapped.core.world.hands.position)
        assert np.all(view.human.uncertainty == 0)


@pytest.mark.parametrize("config", [
    {"noise_std": 0.01},
    {"delay_steps": 2},
    {"dropout": 0.3},
    {"noise_std": 0.005, "delay_steps": 1, "dropout": 0.1},
])
def test_error_within_reported_uncertainty(config):
    env = gym.make("rsis/NeutralHold-v0", human="random", perception=config)
    env.reset(seed=1)
    errors = []
    for _ in range(150):
        env.step(env.action_space.sample())
        view = env.unwrapped.controller_view()
        err = np.linalg.norm(view.human.position - env.unwrapped.core.world.hands.position, axis=1)
        assert np.all(err <= view.human.uncertainty + 1e-9)
        errors.append(err.max())
    assert max(errors) > 0  # the estimate really is imperfect


def test_delay_reports_old_positions():
    env = gym.make("rsis/NeutralHold-v0", human="waypoints", perception={"delay_steps": 3})
    env.reset(seed=0)
    history = []
    for _ in range(10):
        env.step(env.action_space.sample())
        history.append(env.unwrapped.core.world.hands.position.copy())
    np.testing.assert_array_equal(env.unwrapped.controller_view().human.position, history[-4])


@pytest.mark.parametrize("kwargs, pattern", [
    ({"noise_std": -0.1}, "noise_std"),
    ({"dropout": 1.0}, "dropout"),
    ({"delay_steps": 1.5}, "delay_steps"),
])
def test_bad_config(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        PerceptionConfig(**kwargs)
