"""Safe-RL costs in info, safety-gymnasium's 6-tuple step and the per-episode safety statistics."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rsis_gym
from rsis_gym import SafetyGymStep, SafetyStatistics
from shields import SafeSetShield

ROBOT_IDS = list(rsis_gym.ENV_IDS)
HUMAN_IDS = [i.replace("-v0", "Human-v0") for i in ROBOT_IDS]

#: An unshielded random policy against the approaching human that makes contact (12 contact
#: steps, 28 d_min steps in its 200 steps, ~0.4 s).
CONTACT_RUN = dict(env_id="rsis/NeutralHold-v0", human="approach", seed=2)


def contact_env(**kwargs):
    env = gym.make(CONTACT_RUN["env_id"], human=CONTACT_RUN["human"], **kwargs)
    env.action_space.seed(CONTACT_RUN["seed"])
    return env


def rollout(env, seed=CONTACT_RUN["seed"]):
    """Step random actions to the episode's end; the infos of every step."""
    env.reset(seed=seed)
    infos = []
    while True:
        *_, terminated, truncated, info = env.step(env.action_space.sample())
        infos.append(info)
        if terminated or truncated:
            return infos


@pytest.mark.parametrize("env_id", ROBOT_IDS + HUMAN_IDS)
def test_every_env_reports_float_costs(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    for _ in range(2):
        assert type(info["cost"]) is float and type(info["cost_d_min"]) is float
        assert info["cost"] == float(info["collision"]) and info["cost_d_min"] == float(info["violation"])
        *_, info = env.step(env.action_space.sample())


def test_parallel_env_robot_infos_carry_costs():
    env = rsis_gym.parallel_env("neutral_hold")
    env.reset(seed=0)
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert infos["robot"]["cost"] == float(infos["robot"]["collision"])
    assert infos["robot"]["cost_d_min"] == float(infos["robot"]["violation"])


def test_cost_is_contact_and_cost_d_min_is_violation_on_a_contact_run():
    infos = rollout(contact_env())
    collision = np.array([i["collision"] for i in infos])
    violation = np.array([i["violation"] for i in infos])
    # The run discriminates: it has contact steps, and d_min steps without contact.
    assert collision.sum() > 0 and (violation & ~collision).sum() > 0
    assert np.array_equal([i["cost"] for i in infos], collision.astype(float))
    assert np.array_equal([i["cost_d_min"] for i in infos], violation.astype(float))


@pytest.mark.parametrize("cost_key", ["cost", "cost_d_min"])
def test_safety_gym_step_returns_six_tuple_with_the_named_cost(cost_key):
    env = SafetyGymStep(contact_env(), cost_key=cost_key)
    obs, info = env.reset(seed=CONTACT_RUN["seed"])
    costs = []
    while True:
        out = env.step(env.action_space.sample())
        assert len(out) == 6
        obs, reward, cost, terminated, truncated, info = out
        assert env.observation_space.contains(obs) and isinstance(reward, float)
        assert type(cost) is float and cost == info[cost_key]
        costs.append(cost)
        if terminated or truncated:
            break
    assert sum(costs) > 0  # the contact run has both kinds of cost


def test_safety_gym_step_rejects_bad_cost_key():
    with pytest.raises(TypeError, match="cost_key"):
        SafetyGymStep(gym.make("rsis/PlanarReach-v0"), cost_key=1)
    env = SafetyGymStep(gym.make("rsis/PlanarReach-v0"), cost_key="no_such_cost")
    env.reset(seed=0)
    with pytest.raises(KeyError, match="no_such_cost"):
        env.step(env.action_space.sample())


def manual_statistics(infos):
    return {
        "cost": sum(i["cost"] for i in infos),
        "cost_d_min": sum(i["cost_d_min"] for i in infos),
        "contact_steps": sum(bool(i["collision"]) for i in infos),
        "d_min_steps": sum(bool(i["violation"]) for i in infos),
        "shield_active_steps": sum(bool(i.get("shield_active")) for i in infos),
        "min_distance": min(i["min_distance"] for i in infos),
        "length": len(infos),
    }


def test_statistics_equal_a_manual_count_on_a_contact_run():
    env = SafetyStatistics(contact_env())
    infos = rollout(env)
    assert all("safety" not in i for i in infos[:-1])
    expected = manual_statistics(infos)
    assert infos[-1]["safety"] == expected
    assert expected["contact_steps"] > 0 and expected["d_min_steps"] > expected["contact_steps"]
    assert expected["length"] == 200 and expected["shield_active_steps"] == 0
    # A second episode starts from zero.
    again = rollout(env, seed=CONTACT_RUN["seed"] + 1)
    assert again[-1]["safety"] == manual_statistics(again)


def test_statistics_count_shield_interventions():
    env = SafetyStatistics(SafeSetShield(contact_env(max_episode_steps=80), timing=False))
    infos = rollout(env)
    stats = infos[-1]["safety"]
    assert stats == manual_statistics(infos)
    assert stats["shield_active_steps"] > 0 and stats["length"] == 80


def test_statistics_do_not_modify_the_wrapped_envs_info():
    class Echo(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.t, self.last = 0, None
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.t += 1
            self.last = {"cost": 0.5, "cost_d_min": 1.0, "collision": self.t == 2, "violation": True,
                         "min_distance": 1.0 / self.t, "shield_active": self.t > 1}
            return np.zeros(1, np.float32), 0.0, self.t == 3, False, self.last

    env = SafetyStatistics(Echo())
    env.reset()
    for _ in range(3):
        *_, info = env.step(np.zeros(1, np.float32))
    assert "safety" not in env.unwrapped.last and info is not env.unwrapped.last
    assert info["safety"] == {"cost": 1.5, "cost_d_min": 3.0, "contact_steps": 1, "d_min_steps": 3,
                              "shield_active_steps": 2, "min_distance": 1.0 / 3, "length": 3}


def test_statistics_name_missing_info_keys():
    env = SafetyStatistics(gym.make("CartPole-v1"))
    env.reset(seed=0)
    with pytest.raises(KeyError, match="cost"):
        env.step(env.action_space.sample())


@pytest.mark.parametrize("shielded", [False, True])
def test_statistics_pass_gymnasium_check_env(shielded):
    env = gym.make("rsis/PlanarReach-v0")
    env = SafetyStatistics(SafeSetShield(env, timing=False) if shielded else env)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # The only accepted warning says check_env was given a wrapped env (as intended here).
    assert [str(w.message) for w in caught if "different from the unwrapped" not in str(w.message)] == []
