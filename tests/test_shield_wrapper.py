"""SafeSetShield against a stub env that echoes its action, and on the real rsis envs."""

import gymnasium as gym
import numpy as np
import pytest

from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate
from shields import SafeSetShield, ShieldInputError


class EchoEnv(gym.Env):
    """Planar-arm stub: a hand at ``hand``, action echoed into info."""

    def __init__(self, hand=(5.0, 5.0, 0.0), extra=0):
        self.robot = RobotModel.load("planar2link")
        self.action_scale = self.robot.limits.acceleration
        self.d_min = 0.1
        self.action_space = gym.spaces.Box(-1, 1, (2 + extra,), np.float32)
        self.observation_space = gym.spaces.Box(-1, 1, (1,), np.float32)
        self.hand = np.array([hand], float)

    def controller_view(self):
        human = HumanEstimate(("h",), self.hand, np.array([[0.0, -1.0, 0.0]]), np.array([0.05]), np.zeros(1))
        return ControllerView(np.zeros(2), np.zeros(2), human, HumanBounds(max_speed=1.0, max_acceleration=4.0), 0.05)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        return np.zeros(1, np.float32), 0.0, False, False, {"action": np.array(action)}


KEYS = ("shield_active", "shield_phi", "shield_correction", "shield_status", "shield_time")


def test_passthrough_far_from_human():
    env = SafeSetShield(EchoEnv(extra=1))
    env.reset(seed=0)
    a = np.array([0.3, -0.2, 1.0], np.float32)
    *_, info = env.step(a)
    np.testing.assert_allclose(info["action"], a, atol=1e-7)
    assert all(k in info for k in KEYS) and info["shield_status"] == "inactive"


def test_modifies_near_human_and_keeps_extra_entry():
    env = SafeSetShield(EchoEnv(hand=(1.5, 0.45, 0.0), extra=1))
    env.reset(seed=0)
    a = np.array([1.0, 1.0, -1.0], np.float32)
    *_, info = env.step(a)
    assert info["shield_active"] and info["shield_correction"] > 0
    assert info["action"][2] == -1.0 and np.all(np.abs(info["action"]) <= 1)
    assert not np.allclose(info["action"][:2], a[:2])


def test_env_without_controller_view_is_type_error():
    with pytest.raises(TypeError, match="controller_view"):
        SafeSetShield(gym.make("CartPole-v1"))


@pytest.mark.parametrize("action", [np.zeros(3), np.array([np.nan, 0.0]), np.array([np.inf, 0.0]), "x"])
def test_bad_action_is_value_error(action):
    env = SafeSetShield(EchoEnv())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(action)
    assert issubclass(ShieldInputError, ValueError)


def test_reset_gives_the_filter_fresh_solver_state():
    """After env.reset() the shield filters exactly as a newly built one: no OSQP state (ρ) carries over."""
    from shields import SafeSetAlgorithm

    env = SafeSetShield(gym.make("rsis/NeutralHold-v0", human="approach"))
    env.reset(seed=0)
    env.action_space.seed(0)
    recorded = []
    for _ in range(120):
        a = env.action_space.sample()
        recorded.append((env.unwrapped.controller_view(), np.asarray(a[:6], float) * env.unwrapped.action_scale[:6]))
        env.step(a)
    assert sum(env.algorithm.filter(v, u)[1].active for v, u in recorded) > 10  # the QP was exercised
    used = env.algorithm._projection
    env.reset(seed=1)
    assert env.algorithm._projection is not used  # new OSQP workspaces
    fresh = SafeSetAlgorithm(env.algorithm.robot, d_min=env.unwrapped.d_min, max_parts=env.algorithm.params.max_parts)
    for view, u_ref in recorded:
        np.testing.assert_array_equal(env.algorithm.filter(view, u_ref)[0], fresh.filter(view, u_ref)[0])


@pytest.mark.parametrize("env_id", ["rsis/PlanarReach-v0", "rsis/PickPlace-v0"])
def test_shielded_env_passes_gymnasium_check_env_without_timing(env_id):
    from gymnasium.utils.env_checker import check_env

    # With timing, two runs of the same seed differ in their wall time, and check_env says so.
    with pytest.raises(AssertionError, match="info"):
        check_env(SafeSetShield(gym.make(env_id)), skip_render_check=True)
    env = SafeSetShield(gym.make(env_id), timing=False)
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    *_, info = env.step(env.action_space.sample())
    assert "shield_time" not in info and set(KEYS) - {"shield_time"} <= set(info)


def test_spec_rebuilds_the_shield_with_its_own_predictor():
    from planners.prediction import ConstantVelocityPredictor

    base = gym.make("rsis/NeutralHold-v0", human="approach")
    template = ConstantVelocityPredictor(base.unwrapped.control_dt, base.unwrapped.core.bounds)
    env = SafeSetShield(base, predictor=template, k_phi=0.9, timing=False)
    rebuilt = gym.make(env.spec)
    assert isinstance(rebuilt, SafeSetShield) and rebuilt.algorithm.params.k_phi == 0.9 and not rebuilt.timing
    assert len({id(template), id(env.predictor), id(rebuilt.predictor)}) == 3  # nothing shared
    phis = []
    for e in (env, rebuilt):
        e.reset(seed=3)
        e.action_space.seed(3)
        phis.append([])
        for _ in range(60):
            *_, term, trunc, info = e.step(e.action_space.sample())
            phis[-1].append(info["shield_phi"])
            if term or trunc:
                break
    assert phis[0] == phis[1] and len(phis[0]) > 10 and max(phis[0]) > -np.inf
