"""The name registries: humans (string entry points in rsis_gym), robot policies and shields (planners)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import rsis_gym  # noqa: F401  (registers the envs)
from planners.expert import NeutralPD
from planners.policies import (
    ROBOT_POLICIES,
    PolicySpecError,
    RandomPolicy,
    ZeroPolicy,
    check_spec,
    make_robot_policy,
    register_robot_policy,
)
from planners.shielding import robot_shield
from rsis_gym import human_registry
from rsis_gym.human_registry import EntryPointError, load_entry_point, register_human
from shields import SafeSetAlgorithm


def test_every_registered_human_entry_point_names_a_human_class():
    for name, entry in human_registry.HUMANS.items():
        cls = load_entry_point(entry) if isinstance(entry, str) else entry
        assert issubclass(cls, agents.HumanAgent), name
    assert human_registry.HUMANS is agents.HUMANS
    assert agents.ADVERSARY_MODES == human_registry.ADVERSARY_MODES


def test_a_user_human_registered_by_entry_point_drives_the_env(monkeypatch):
    monkeypatch.setitem(human_registry.HUMANS, "still", "agents.scripted:RandomHuman")  # removed afterwards
    register_human("still", "agents.scripted:ApproachHuman")  # replaces it
    env = gym.make("rsis/PlanarReach-v0", human="still")
    assert type(env.unwrapped.human).__name__ == "ApproachHuman"
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))


@pytest.mark.parametrize(("entry", "pattern"), [
    ("agents.scripted.WaypointHuman", "is 'package.module:attribute'"),
    ("agents.nowhere:Human", "cannot import 'agents.nowhere'"),
    ("agents.scripted:Nobody", "has no attribute 'Nobody'"),
])
def test_bad_entry_points_are_clear_errors(entry, pattern, monkeypatch):
    monkeypatch.setitem(human_registry.HUMANS, "broken", entry)
    with pytest.raises(EntryPointError, match=pattern):
        agents.make_human("broken")


def test_register_human_checks_its_arguments():
    with pytest.raises(TypeError, match="non-empty string"):
        register_human("", "agents.scripted:WaypointHuman")
    with pytest.raises(TypeError, match="'module:Class' or a class"):
        register_human("x", 3)


def test_robot_policies_by_name_for_either_view():
    robot_env, human_env = gym.make("rsis/PickPlace-v0"), gym.make("rsis/NeutralHoldHuman-v0")
    zero = make_robot_policy("zero", robot_env)
    assert isinstance(zero, ZeroPolicy) and zero.predict(None)[0][-1] == -1.0  # suction off
    assert isinstance(make_robot_policy("expert", human_env), NeutralPD)
    a = make_robot_policy("random", human_env, seed=4).predict(None)[0]
    b = make_robot_policy("random", human_env, seed=4).predict(None)[0]
    assert isinstance(make_robot_policy("random", human_env), RandomPolicy)
    assert a.shape == human_env.unwrapped.core.action_space("robot").shape and np.array_equal(a, b)


def test_a_registered_robot_policy_is_built_with_its_options():
    register_robot_policy("slow-pd", lambda env, kp: NeutralPD(env, kp=kp, kd=1.0))
    try:
        policy = make_robot_policy("slow-pd", gym.make("rsis/NeutralHold-v0"), kp=2.0)
        assert isinstance(policy, NeutralPD)
        check_spec("slow-pd")
    finally:
        ROBOT_POLICIES.pop("slow-pd")
    with pytest.raises(TypeError, match="without ':'"):
        register_robot_policy("sb3:x", ZeroPolicy)
    with pytest.raises(PolicySpecError, match="unknown policy 'slow-pd'"):
        check_spec("slow-pd")
    with pytest.raises(PolicySpecError, match="residual:BASE:PATH"):
        check_spec("residual:expert")
    with pytest.raises(PolicySpecError, match="unknown policy 'sb3:'"):
        check_spec("sb3:")


def test_robot_shield_builds_the_filter_form_of_a_shield_name():
    env = gym.make("rsis/NeutralHoldHuman-v0")
    assert robot_shield("none", env) is None
    shield = robot_shield("ssa", env, k_phi=0.5)
    assert isinstance(shield, SafeSetAlgorithm) and shield.params.k_phi == 0.5
    assert shield.params.d_min == env.unwrapped.core.d_min
    with pytest.raises(ValueError, match=r"unknown shield 'ssa-predicted'; expected one of \('none', 'ssa'\)"):
        robot_shield("ssa-predicted", env)
    with pytest.raises(ValueError, match="takes no shield parameters"):
        robot_shield("none", env, k_phi=0.5)
