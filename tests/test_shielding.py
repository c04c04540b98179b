"""planners.shielding: the shield configurations the scripts offer, built in one place."""

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401  (registers the envs)
from planners.prediction import ConstantVelocityPredictor
from planners.shielding import SHIELDS, shield_env
from shields import SafeSetShield


def test_names_build_the_documented_wrappers():
    env = gym.make("rsis/PlanarReach-v0")
    assert shield_env(env, "none") is env
    plain = shield_env(gym.make("rsis/PlanarReach-v0"), "ssa")
    assert isinstance(plain, SafeSetShield) and plain.predictor is None
    predicted = shield_env(gym.make("rsis/PlanarReach-v0"), "ssa-predicted")
    assert isinstance(predicted, SafeSetShield)
    assert isinstance(predicted.predictor, ConstantVelocityPredictor)
    assert predicted.predictor.dt == predicted.unwrapped.control_dt


def test_unknown_name_is_refused_with_the_choices():
    with pytest.raises(ValueError, match=r"unknown shield 'cbf'.*'ssa-predicted'"):
        shield_env(gym.make("rsis/PlanarReach-v0"), "cbf")
    assert SHIELDS == ("none", "ssa", "ssa-predicted")


def test_predicted_shield_uses_the_predictors_set_and_stays_safe():
    """Same seeds and actions: the predictor's set changes the rows (it caps the approach), and no contact occurs."""
    out = {}
    for name in ("ssa", "ssa-predicted"):
        env = shield_env(gym.make("rsis/NeutralHold-v0", human="approach"), name)
        env.reset(seed=3)
        env.action_space.seed(3)
        bounds, contacts = [], 0
        for _ in range(60):
            _, _, _, _, info = env.step(env.action_space.sample())
            constraint = env.last_diagnostics.constraint
            bounds.append(np.sort(constraint.h)[:2] if constraint is not None and len(constraint.h) >= 2 else [0, 0])
            contacts += info["collision"]
        out[name] = (np.array(bounds), contacts)
    assert out["ssa"][1] == out["ssa-predicted"][1] == 0
    assert not np.allclose(out["ssa"][0], out["ssa-predicted"][0])


def test_shield_parameters_are_passed_on_and_refused_without_a_shield():
    env = shield_env(gym.make("rsis/PlanarReach-v0"), "ssa", discretization="paper", k_phi=0.5)
    assert env.algorithm.params.discretization == "paper" and env.algorithm.params.k_phi == 0.5
    with pytest.raises(ValueError, match=r"shield 'none' takes no shield parameters, got \['k_phi'\]"):
        shield_env(gym.make("rsis/PlanarReach-v0"), "none", k_phi=0.5)
