"""Closed-loop safety of the SSA shield on the real (MuJoCo) sampled system.

A uniformly random reference policy and a human whose obstacle hand lunges at the robot as fast
as the bounds allow (``"approach"``). The unshielded runs must collide (so the tests
discriminate); in the shielded ones no contact may start while the robot moves, on every env
(the certified stop's claim, ``docs/safety.md``: a hand may still walk into the stopped arm).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401 - registers the envs
from shields import SafeSetShield

ENVS = ["rsis/PlanarReach-v0", "rsis/NeutralHold-v0", "rsis/PickPlace-v0"]


def run(env_id, shielded, seeds, steps=200, **env_kwargs):
    """Independent counts from the raw episodes: contacts, distances, Γ excursions."""
    out = dict(collisions=0, onsets=0, cornered_onsets=0, moving_onsets=0, min_distance=np.inf, q_excess=0.0,
               dq_excess=0.0)
    for seed in seeds:
        env = gym.make(env_id, human="approach", **env_kwargs)
        env = SafeSetShield(env) if shielded else env
        lim = env.unwrapped.robot.limits
        world = env.unwrapped.core.world
        env.action_space.seed(seed)
        env.reset(seed=seed)
        quiet, before, pushed = 0, False, False
        for _ in range(steps):
            q_prev, dq_prev = world.q, world.dq
            *_, term, trunc, info = env.step(env.action_space.sample())
            still = shielded and env.algorithm.max_travel(dq_prev, env.last_diagnostics.u, env.unwrapped.control_dt,
                                                          env.unwrapped.controller_view().payload) <= 2e-3
            q, dq = world.q, world.dq
            out["collisions"] += info["collision"]
            if info["collision"] and not before:  # a contact starts: was the arm at a joint limit?
                out["onsets"] += 1
                out["cornered_onsets"] += bool(np.min(np.minimum(lim.upper - q_prev, q_prev - lim.lower)) < 0.05)
                out["moving_onsets"] += not still and not pushed
            before = info["collision"]
            pushed = world.touched or (pushed and not still)
            out["min_distance"] = min(out["min_distance"], info["min_distance"])
            # Γ is checked away from robot-table/object contacts, which the shield does not model
            # and which jolt joints (a wrist striking the table, say).
            quiet = 0 if (world.robot_env_contact or info["collision"]) else quiet + 1
            if quiet > 5:
                out["q_excess"] = max(out["q_excess"], float(np.max(np.maximum(q - lim.upper, lim.lower - q))))
                out["dq_excess"] = max(out["dq_excess"], float(np.max(np.abs(dq) - lim.velocity)))
            if term or trunc:
                break
    return out


@pytest.mark.parametrize("env_id", ENVS)
def test_unshielded_random_policy_collides_and_leaves_gamma(env_id):
    stats = run(env_id, False, range(3))
    assert stats["collisions"] > 0
    assert stats["dq_excess"] > 0.5  # a random walk in velocity leaves Γ


@pytest.mark.parametrize("env_id", ENVS)
def test_shielded_never_touches_the_human(env_id):
    stats = run(env_id, True, range(4), steps=200)
    assert stats["moving_onsets"] == 0
    # Γ up to the realisation error of the computed-torque servo at the boundary and the after-
    # effects of jolts the shield does not model (a grasped workpiece striking the table, say;
    # unshielded: ≈ 0.25 rad and ≈ 10 rad/s).
    assert stats["q_excess"] < 0.02 and stats["dq_excess"] < 0.25


def test_shielded_with_noisy_delayed_perception():
    # Noise and a one-step delay inflate the estimate's uncertainty radius, which the shield adds.
    perception = {"noise_std": 0.01, "delay_steps": 1}
    assert run("rsis/NeutralHold-v0", False, range(3), perception=perception)["collisions"] > 0
    stats = run("rsis/NeutralHold-v0", True, range(3), perception=perception)
    assert stats["moving_onsets"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENVS)
def test_shielded_many_seeds(env_id):
    stats = run(env_id, True, range(10, 40))
    assert stats["moving_onsets"] == 0
