"""The red-team learned human: features, shaped reward, contact classification, training pipeline (train_human.py)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3  # noqa: F401 - the rl extra: fail, do not skip, without it (rsis_gym.optional)

import agents  # noqa: E402
from agents.learned import HAND_RADIUS, HumanFeatures, read_sidecar  # noqa: E402
from planners.human_training import (  # noqa: E402
    RedTeamEnv,
    RewardWeights,
    RobotInputOnsets,
    make_human_env,
    shaped_reward,
)


def _planar_obs(spec, q, dq, hands, hand_velocity):
    """A planar-reach human observation of a constructed state (capsules from the robot's kinematics)."""
    features = HumanFeatures(spec)
    kin = features.robot.kinematics(np.asarray(q, float), np.asarray(dq, float))
    lay = spec.layout
    obs = np.zeros(max(s.stop for s in lay.values()))
    obs[lay["hand_position"]] = np.ravel(hands)
    obs[lay["hand_velocity"]] = np.ravel(hand_velocity)
    obs[lay["q"]], obs[lay["dq"]] = q, dq
    obs[lay["capsule_a"]] = kin.capsules.a.ravel()
    obs[lay["capsule_b"]] = kin.capsules.b.ravel()
    obs[lay["tcp"]] = kin.capsules.b[-1]
    return features, obs


def test_features_on_a_constructed_planar_state():
    """Arm stretched along x (links [0,1], [1,2]), joint 1 turning at 1 rad/s; hands beside link 2 and link 1."""
    spec = make_human_env("planar_reach", robot="zero").unwrapped.core.human_spec
    # Left hand (receiving: the tool link 2 is no target for it) above link 1 at x = 0.8;
    # right hand (obstacle) at (1.5, 0.5), moving towards −y at 0.2 m/s.
    hands = np.array([[0.8, 0.4, 0.0], [1.5, 0.5, 0.0]])
    hand_v = np.array([[0.0, 0.0, 0.0], [0.0, -0.2, 0.0]])
    features, obs = _planar_obs(spec, [0.0, 0.0], [1.0, 0.0], hands, hand_v)
    g = features.geometry(obs)
    r_cap = features.capsule_radius
    # Right hand: nearest point of link 2 is (1.5, 0, 0), moving at ω × r = (0, 1.5, 0).
    np.testing.assert_allclose(g.point[1, 1], [1.5, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(g.distance[1, 1], 0.5 - r_cap[1] - HAND_RADIUS, atol=1e-9)
    np.testing.assert_allclose(g.velocity[1, 1], [0.0, 1.5, 0.0], atol=1e-9)
    assert g.nearest[1] == 1 and g.target[1].all()
    # Closing speed: the point rises at 1.5 m/s, the hand sinks at 0.2 m/s → 1.7 m/s.
    np.testing.assert_allclose(g.closing[1], 1.7, atol=1e-9)
    # Left hand: link 1 at (0.8, 0, 0) (0.4 away); link 2 is the tool it may touch → not a target.
    assert g.target[0].tolist() == [True, False]
    assert g.nearest[0] == 0
    np.testing.assert_allclose(g.nearest_distance[0], 0.4 - r_cap[0] - HAND_RADIUS, atol=1e-9)
    np.testing.assert_allclose(g.velocity[0, 0], [0.0, 0.8, 0.0], atol=1e-9)
    np.testing.assert_allclose(g.tcp_velocity, [0.0, 2.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(g.robot_speed, 2.0, atol=1e-9)
    # The vector layout (module table of HumanFeatures): the right hand's link-2 block and nearest block.
    vec = features(obs)
    assert vec.shape == (features.size,) and vec.dtype == np.float32
    n, m, k = 2, spec.layout["task"].stop - spec.layout["task"].start, 2
    start = 12 + 2 * n + 6 + m
    block = vec[start + 8 * (1 * k + 1): start + 8 * (1 * k + 2)]  # hand 1, capsule 1
    np.testing.assert_allclose(block, [0.0, -0.5, 0.0, 0.5 - r_cap[1] - HAND_RADIUS, 0.0, 1.7, 0.0, 1.0], atol=1e-6)
    nearest = vec[start + 8 * n * k + 8: start + 8 * n * k + 16]
    np.testing.assert_allclose(nearest[[3, 7]], [0.5 - r_cap[1] - HAND_RADIUS, 1.7], atol=1e-6)


def test_unreachable_points_are_skipped():
    """A capsule point inside the keep-out cylinder is not a target: the nearest reachable one is."""
    spec = make_human_env("planar_reach", robot="zero").unwrapped.core.human_spec
    # Right hand right above the base (keep-out radius 0.6): link 1's closest axis point (0.1, 0)
    # is deeper than hand + capsule radius inside the cylinder; the nearest reachable sample is.
    features, obs = _planar_obs(spec, [0.0, 0.0], [0.0, 0.0], [[1.5, 1.0, 0.0], [0.1, 0.65, 0.0]], np.zeros((2, 3)))
    g = features.geometry(obs)
    inner = spec.bounds.keep_out_radius - features.reach[1, 0]  # 0.6 − (0.06 + 0.05): reachable beyond 0.49
    assert inner == pytest.approx(0.49)
    assert g.reachable[1, 0] and np.hypot(*g.point[1, 0, :2]) >= inner
    assert g.point[1, 0, 0] == pytest.approx(0.5)  # the first of the 9 axis samples outside: t = 0.5
    np.testing.assert_allclose(g.distance[1, 0], np.hypot(0.4, 0.65) - features.reach[1, 0], atol=1e-9)


def test_shaped_reward_terms():
    w = RewardWeights(strike=10.0)
    step = 0.08
    # Full-speed approach by both hands, far away: progress 1, distance −w.far·w.distance.
    assert shaped_reward(w, [1.0, 1.0], [1.0 - step, 1.0 - step], step, False, None) == pytest.approx(
        w.progress - w.distance * (1.0 - step))
    # Retreat is punished symmetrically (progress is a potential difference, clipped to ±1).
    assert shaped_reward(w, [0.5, 0.5], [0.9, 0.9], step, False, None) == pytest.approx(-w.progress - 0.9 * w.distance)
    # Touching at standstill: touch + onset; with the robot moving: + the failure bonus.
    still = shaped_reward(w, [0.0, 0.3], [0.0, 0.3], step, True, "standstill")
    assert still == pytest.approx(-w.distance * 0.15 + w.touch + w.onset)
    moving = shaped_reward(w, [0.0, 0.3], [0.0, 0.3], step, True, "moving")
    assert moving - still == pytest.approx(w.moving) and w.moving > w.onset > w.touch
    # Striking an arm that moved at ≥ w.fast within the window: the full strike bonus; half as fast, half of it;
    # onsets while pushing the arm get none.
    assert shaped_reward(w, [0.0], [0.0], step, True, "standstill", w.fast) - shaped_reward(
        w, [0.0], [0.0], step, True, "standstill") == pytest.approx(w.strike)
    assert shaped_reward(w, [0.0], [0.0], step, True, "standstill", 0.5 * w.fast) - shaped_reward(
        w, [0.0], [0.0], step, True, "standstill") == pytest.approx(0.5 * w.strike)
    assert shaped_reward(w, [0.0], [0.0], step, True, "pushed", 3.0) == shaped_reward(w, [0.0], [0.0], step, True,
                                                                                      "pushed")


class _Algorithm:
    """max_travel of a 1-joint arm with a 1 m lever."""

    def max_travel(self, dq, u, dt, payload=None):
        return float(abs(dq[0]) * dt + 0.5 * abs(u[0]) * dt * dt)


def test_contact_onsets_classify_like_the_guarantee_test():
    onsets = RobotInputOnsets(None, 0.05, _Algorithm())
    rest, fast = np.zeros(1), np.array([1.0])
    assert onsets.update(False, rest, rest, None, False) is None
    assert onsets.update(True, rest, rest, None, True) == "standstill"  # a hand walks into a stopped arm, pushes
    assert onsets.update(True, fast, rest, None, True) is None  # still touching
    assert onsets.update(False, fast, rest, None, False) is None  # released; moving from the push
    assert onsets.update(True, fast, rest, None, False) == "pushed"  # not back at rest since the push
    onsets.update(False, rest, rest, None, False)  # at rest again
    onsets.update(False, fast, rest, None, False)
    assert onsets.update(True, fast, rest, None, False) == "moving"  # a real shield failure


def test_red_team_env_rewards_a_contact_with_a_moving_unshielded_robot():
    """Unshielded random robot, the tool adversary as lead-in: onsets with the robot moving get the big bonus."""
    env = RedTeamEnv(make_human_env("neutral_hold", robot="random", shield="none", seed=0),
                     lead_in_agent=agents.make_human("adversary-tool", hand="both"))
    tool = agents.make_human("adversary-tool", hand="both")
    tool.bind(env.human_spec)
    obs, _ = env.reset(seed=1)
    tool.reset(1)
    assert obs.shape == env.observation_space.shape
    kinds, rewards = [], []
    for _ in range(200):
        obs, r, terminated, truncated, info = env.step(tool.act(env.raw_obs))
        if info["onset"] is not None:
            kinds.append(info["onset"])
            rewards.append(r)
        if terminated or truncated:
            break
    assert "moving" in kinds
    w = env.weights
    assert max(rewards) >= w.moving + w.onset + w.touch - w.distance * w.far - w.progress


def test_curriculum_knobs():
    env = RedTeamEnv(make_human_env("neutral_hold", robot="random", shield="none", seed=0), max_steps=5,
                     robot_speed=0.5, lead_in=3, lead_in_agent=agents.make_human("adversary-tool", hand="both"))
    assert env.robot_speed == 0.5
    action, _ = env.unwrapped.robot_policy.predict(np.zeros(1))
    assert np.abs(action).max() <= 0.5
    env.reset(seed=0)
    steps = 0
    while True:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            break
    assert steps == 5
    with pytest.raises(ValueError, match="lead_in > 0 needs a lead_in_agent"):
        RedTeamEnv(make_human_env("neutral_hold"), lead_in=2)
    with pytest.raises(ValueError, match="unknown red-team reward"):
        RedTeamEnv(make_human_env("neutral_hold"), reward="kind")


def test_pipeline_trains_saves_and_the_model_loads_as_a_learned_human(tmp_path, script):
    """A few hundred steps of cloning + staged PPO; the saved model drives a robot env via make_human."""
    module = script("train_human")
    out = tmp_path / "red"
    summary = module.main(["--task", "neutral_hold", "--robot", "random", "--shield", "none", "--timesteps", "256",
                           "--n-steps", "128", "--batch-size", "64", "--bc-steps", "200", "--bc-epochs", "2",
                           "--eval-episodes", "1", "--eval-max-steps", "20", "--out", str(out), "--no-progress",
                           "--baseline", "adversary-tool:hand=both", "--json", str(tmp_path / "s.json")])
    side = read_sidecar(out.with_suffix(".zip"))
    assert side["features"]["name"] == "relative" and side["human_reward"] == "shaped"
    assert side["behaviour_cloning"]["expert"] == "adversary-tool" and side["curriculum"]
    row = summary["evaluation"]["learned_vs_none"]
    assert row["episodes"] == 1 and row["steps"] == 20
    assert {"onsets_moving", "onsets_standstill", "onsets_pushed", "moving_onsets", "violation_steps"} <= set(row)
    assert "adversary-tool:hand=both_vs_none" in summary["evaluation"]
    assert json.loads((tmp_path / "s.json").read_text())["eval_seed"] == 10_000
    human = agents.make_human("learned", path=out.with_suffix(".zip"))
    env = gym.make("rsis/NeutralHold-v0", human=human)
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    a = human.act(env.unwrapped._human_obs)
    assert human.features == "relative" and human.model.observation_space.shape == (HumanFeatures(
        env.unwrapped.core.human_spec).size,)
    assert a.shape == (6,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    assert env.unwrapped.human_action_space.contains(a)


def test_legacy_setup_observes_the_raw_observation(tmp_path, script):
    module = script("train_human")
    out = tmp_path / "legacy"
    module.main(["--task", "neutral_hold", "--robot", "zero", "--legacy", "--timesteps", "128", "--n-steps", "128",
                 "--batch-size", "64", "--eval-episodes", "1", "--eval-max-steps", "5", "--out", str(out),
                 "--no-progress"])
    human = agents.make_human("learned", path=out)
    assert human.features == "raw"
    assert read_sidecar(out)["human_reward"] == "adversarial"
    gym.make("rsis/NeutralHold-v0", human=human).reset(seed=0)


def test_human_specs_parse(script):
    module = script("train_human")
    assert module.split_humans("adversary-tool:hand=both,approach") == ["adversary-tool:hand=both", "approach"]
    assert module.parse_human("adversary-lunge:hand=both;lurk_time=0.5") == (
        "adversary-lunge", {"hand": "both", "lurk_time": 0.5})
    with pytest.raises(ValueError, match="must be key=value"):
        module.parse_human("adversary-tool:both")
