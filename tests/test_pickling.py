"""Pickling and deep copies: the projection, the shield and shielded envs continue as the original.

OSQP's compiled workspace cannot be pickled; a copy sets it up afresh, i.e. the copy is the
original after ``reset()``. So every comparison first resets the original's solver state.
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym
from shields import SafeSetAlgorithm, SafeSetShield
from shields.projection import SafeProjection

COPIES = {
    "pickle": lambda obj: pickle.loads(pickle.dumps(obj)),
    "deepcopy": copy.deepcopy,
}


def _problems(seed: int, count: int):
    """Random feasible and infeasible ``(u_ref, G, h, lo, hi, brake)`` of 3 joints and 6 rows."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        G = rng.normal(size=(6, 3))
        h = G @ rng.uniform(-0.5, 0.5, 3) + rng.uniform(-0.3, 0.3, 6)
        yield rng.uniform(-3, 3, 3), G, h, -np.ones(3), np.ones(3), np.zeros(3)


@pytest.mark.parametrize("how", COPIES)
def test_projection_copy_solves_as_a_fresh_one(how):
    a = np.random.default_rng(1).normal(size=(3, 3))
    Q = a @ a.T + 0.1 * np.eye(3)  # not diagonal: OSQP is called on some problems
    used = SafeProjection(3, 6, Q)
    for problem in _problems(0, 50):  # adapt OSQP's state before copying
        used.solve(*problem)
    clone, fresh = COPIES[how](used), SafeProjection(3, 6, Q)
    paths = []
    for problem in _problems(2, 200):
        got, want = clone.solve(*problem), fresh.solve(*problem)
        np.testing.assert_array_equal(got.u, want.u)
        assert (got.status, got.osqp_status, got.path) == (want.status, want.osqp_status, want.path)
        paths.append(got.path)
    assert paths.count("osqp") >= 5, paths  # the rebuilt workspace did solve


def _approached_views(env_id: str, steps: int, seed: int = 0):
    """Controller views of an unshielded episode whose human approaches the robot."""
    env = gym.make(env_id, human="approach")
    env.reset(seed=seed)
    action = np.full(env.action_space.shape, 0.5)
    views = []
    for _ in range(steps):
        views.append(env.unwrapped.controller_view())
        env.step(action)
    return env.unwrapped, views


@pytest.mark.parametrize("how", COPIES)
def test_shield_copy_filters_as_the_original(how):
    base, views = _approached_views("rsis/NeutralHold-v0", 40)
    shield = SafeSetAlgorithm(base.robot, d_min=base.d_min, max_parts=len(base.core.world.obstacles))
    u_ref = 0.5 * base.action_scale
    for view in views[:10]:  # use it before copying
        shield.filter(view, u_ref)
    clone = COPIES[how](shield)
    shield.reset()
    clone.reset()
    active = 0
    for view in views:
        (u, diag), (u_copy, diag_copy) = shield.filter(view, u_ref), clone.filter(view, u_ref)
        np.testing.assert_array_equal(u_copy, u)
        assert (diag_copy.status, diag_copy.path, diag_copy.phi) == (diag.status, diag.path, diag.phi)
        active += diag.active
    assert active >= 3  # the comparison covers projected inputs, not only passthrough


def _steps(env, actions):
    return [env.step(a) for a in actions]


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("env_id", ["rsis/PlanarReach-v0", "rsis/NeutralHold-v0"])
def test_shielded_env_copy_steps_as_the_original(env_id, how):
    env = SafeSetShield(gym.make(env_id, human="approach"), timing=False)
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    for _ in range(10):
        env.step(rng.uniform(-1, 1, env.action_space.shape))
    clone = COPIES[how](env)
    env.algorithm.reset()  # what the copy's solver state is
    actions = rng.uniform(-1, 1, (25, *env.action_space.shape))
    got, want = _steps(clone, actions), _steps(env, actions)
    for (obs_c, r_c, term_c, trunc_c, info_c), (obs, r, term, trunc, info) in zip(got, want):
        np.testing.assert_array_equal(obs_c, obs)
        assert (r_c, term_c, trunc_c) == (r, term, trunc)
        assert info_c == info
    assert any(info["shield_active"] for *_, info in want)
    # Independent copies: stepping one leaves the other where it was.
    assert clone.unwrapped.core.world.data is not env.unwrapped.core.world.data


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("env_id", sorted(i for i in gym.registry if i.startswith("rsis/")))
def test_registered_env_copy_steps_as_the_original(env_id, how):
    env = gym.make(env_id)
    env.reset(seed=5)
    rng = np.random.default_rng(6)
    for _ in range(3):
        env.step(env.action_space.sample())
    clone = COPIES[how](env)
    actions = rng.uniform(-1, 1, (5, *env.action_space.shape))
    for (obs_c, r_c, *_rest, info_c), (obs, r, *_, info) in zip(_steps(clone, actions), _steps(env, actions)):
        np.testing.assert_array_equal(obs_c, obs)
        assert r_c == r and info_c == info


def test_parallel_env_copy_steps_as_the_original():
    env = rsis_gym.parallel_env("neutral_hold")
    env.reset(seed=7)
    clone = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(8)
    for _ in range(5):
        actions = {a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents}
        (obs_c, *_), (obs, *_) = clone.step(actions), env.step(actions)
        for agent in obs:
            np.testing.assert_array_equal(obs_c[agent], obs[agent])
