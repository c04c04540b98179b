"""planners.residual.ResidualAction: zero residual is the base policy, spaces, check_env, bad input, shield order."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rsis_gym  # noqa: F401
from planners.expert import PickPlaceExpert
from planners.residual import ResidualAction, ResidualActionError, make_residual_env
from shields import SafeSetShield

ENV = "rsis/PickPlace-v0"
STEPS = 25


def _rollout(env, policy, seed, steps=STEPS):
    """Actions and observations of ``policy`` on ``env`` for ``steps`` steps from ``reset(seed)``."""
    obs, _ = env.reset(seed=seed)
    if callable(getattr(policy, "reset", None)):
        policy.reset()
    actions, observations = [], [obs]
    for i in range(steps):
        action = policy(obs, i == 0)
        obs, _, term, trunc, info = env.step(action)
        actions.append(info.get("residual_action", action))
        observations.append(obs)
        if term or trunc:
            break
    return np.array(actions), observations


@pytest.mark.parametrize("shielded", [False, True])
def test_zero_residual_reproduces_the_base_policy_exactly(shielded):
    plain = gym.make(ENV, human="waypoints")
    if shielded:
        plain = SafeSetShield(plain)
    expert = PickPlaceExpert(plain)
    base_actions, base_obs = _rollout(
        plain, lambda obs, start: expert.predict(obs, episode_start=np.array([start]))[0], seed=3)

    env = make_residual_env(gym.make(ENV, human="waypoints"), "expert", scale=0.3, shield=shielded)
    zero = np.zeros(env.action_space.shape, np.float32)
    actions, obs = _rollout(env, lambda obs, start: zero, seed=3)
    assert actions.shape == base_actions.shape == (STEPS, 7)
    np.testing.assert_array_equal(actions, base_actions)
    n = plain.observation_space.shape[0]
    for mine, theirs in zip(obs, base_obs, strict=True):
        np.testing.assert_array_equal(mine[:n], theirs)  # same trajectory
    # The appended entries are the base action of the next step (before the shield).
    np.testing.assert_array_equal(np.array([o[n:] for o in obs[:STEPS]]), base_actions)


def test_spaces_and_the_summed_action():
    inner = gym.make(ENV)
    env = ResidualAction(inner, "expert", scale=0.25)
    n_obs, n_act = inner.observation_space.shape[0], inner.action_space.shape[0]
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (n_act,), np.float32)
    assert env.observation_space.shape == (n_obs + n_act,) and env.observation_space.dtype == np.float32
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    residual = np.linspace(-1.0, 1.0, n_act).astype(np.float32)
    expected = np.clip(env.base_action + 0.25 * residual, -1.0, 1.0)
    np.testing.assert_allclose(env.action(residual), expected, rtol=0, atol=1e-7)
    np.testing.assert_allclose(env.action(10 * residual), np.clip(env.base_action + 0.25 * np.sign(residual), -1, 1),
                               atol=1e-7)  # residual saturates at ±1 before scaling
    # The suction command (last entry, ±1 from the base) cannot be flipped by a residual of scale < 1.
    assert np.sign(env.action(-np.sign(env.base_action))[-1]) == np.sign(env.base_action[-1])
    plain = ResidualAction(gym.make(ENV), "zero", observe_base=False)
    assert plain.observation_space == inner.observation_space
    assert plain.reset(seed=0)[0].shape == (n_obs,)


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
@pytest.mark.filterwarnings("ignore:.*observation space (minimum|maximum) value is")
def test_passes_gymnasium_check_env():
    env = ResidualAction(gym.make(ENV), "expert")
    check_env(env, skip_render_check=True)  # includes rebuilding the wrapper from env.spec
    assert env.spec.make().spec == env.spec
    check_env(ResidualAction(gym.make("rsis/NeutralHold-v0"), "expert", scale=0.5), skip_render_check=True)
    # Not over SafeSetShield: its info carries the wall time shield_time, so check_env's determinism
    # check fails on the shield alone (and it does not record its constructor arguments for env.spec).


def test_bad_input_raises_clear_errors():
    env = ResidualAction(gym.make(ENV), "expert")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))
    env.reset(seed=0)
    with pytest.raises(ResidualActionError, match=r"shape \(7,\), got \(6,\)"):
        env.step(np.zeros(6))
    with pytest.raises(ResidualActionError, match="must be finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(ResidualActionError, match="must be finite"):
        env.step(np.full(7, np.inf))
    with pytest.raises(ResidualActionError, match="numeric array"):
        env.step(object())
    with pytest.raises(ValueError, match="scale must be a positive"):
        ResidualAction(gym.make(ENV), "expert", scale=0.0)
    with pytest.raises(ValueError, match="scale must be a positive"):
        ResidualAction(gym.make(ENV), "expert", scale=float("nan"))
    with pytest.raises(ValueError, match="unknown base policy 'smart'"):
        ResidualAction(gym.make(ENV), "smart")
    with pytest.raises(ValueError, match="no expert policy for task 'planar_reach'"):
        ResidualAction(gym.make("rsis/PlanarReach-v0"), "expert")
    with pytest.raises(TypeError, match="predict"):
        ResidualAction(gym.make(ENV), base=object())


def test_the_shield_filters_base_plus_residual():
    """Residual outside the shield: the shield sees (and may change) the summed action, and says so."""
    env = make_residual_env(gym.make(ENV, human="approach"), "zero", scale=1.0, shield=True)
    assert isinstance(env.env, SafeSetShield)
    env.reset(seed=0)
    push = np.zeros(7, np.float32)
    push[:6] = 1.0  # full acceleration on every joint: the shield must act sooner or later
    active = False
    for _ in range(60):
        _, _, term, trunc, info = env.step(push)
        np.testing.assert_array_equal(info["residual_action"][:6], np.ones(6, np.float32))
        active |= info["shield_active"]
        assert not info["collision"]
        if term or trunc:
            break
    assert active
