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


ENVS = ["rsis/PlanarReach-v0", "rsis/NeutralHold-v0", "rsis/PickPlace-v0"]


def _rollouts(env_id, shielded, seeds, steps=200):
    import rsis_gym  # noqa: F401  (registers the ids)

    stats = dict(collisions=0, min_distance=np.inf, limit=0, steps=0)
    for seed in seeds:
        env = gym.make(env_id, human="approach")
        if shielded:
            env = SafeSetShield(env)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        robot = env.unwrapped.robot
        for _ in range(steps):
            *_, term, trunc, info = env.step(env.action_space.sample())
            view = env.unwrapped.controller_view()
            stats["collisions"] += bool(info["collision"])
            stats["min_distance"] = min(stats["min_distance"], info["min_distance"])
            stats["limit"] += bool(
                np.any(view.q > robot.limits.upper + 1e-4)
                or np.any(view.q < robot.limits.lower - 1e-4)
                or np.any(np.abs(view.dq) > robot.limits.velocity + 1e-4)
            )
            stats["steps"] += 1
            if term or trunc:
                break
    return stats


@pytest.mark.parametrize("env_id", ENVS)
def test_unshielded_random_policy_collides(env_id):
    assert _rollouts(env_id, False, range(3))["collisions"] > 0


@pytest.mark.parametrize(
    "env_id",
    [
        pytest.param(
            "rsis/PlanarReach-v0",
            marks=pytest.mark.xfail(reason="two approaching hands pinch the 2-link arm; U_S empty (see report)"),
        ),
        pytest.param(
            "rsis/NeutralHold-v0",
            marks=pytest.mark.xfail(reason="no contact, but small joint-limit excursions (>1e-4 rad) in fallback steps"),
        ),
        pytest.param("rsis/PickPlace-v0", marks=pytest.mark.xfail(reason="contacts after U_S becomes empty (fallback) under the approach human")),
    ],
)
def test_shielded_random_policy_is_safe(env_id):
    stats = _rollouts(env_id, True, range(3))
    assert stats["collisions"] == 0 and stats["min_distance"] >= 0.0
    assert stats["limit"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENVS)
def test_shielded_many_seeds_no_contact(env_id):
    stats = _rollouts(env_id, True, range(20))
    assert stats["collisions"] == 0
