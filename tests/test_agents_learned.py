"""Learned humans: load an SB3 policy by path, check its spaces, drive the env; the training script."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO  # noqa: E402
from test_agents_common import untrained_policy  # noqa: E402

import agents  # noqa: E402
from agents.learned import (  # noqa: E402
    LearnedHuman,
    LearnedHumanError,
    LearnedHumanSpaceError,
    UntrustedModelWarning,
    sidecar_path,
)
from planners.human_training import make_human_env  # noqa: E402
from planners.policies import PolicySpecError, load_sb3, make_robot_policy  # noqa: E402


@pytest.fixture(scope="module")
def planar_model(tmp_path_factory):
    return untrained_policy("planar_reach", tmp_path_factory.mktemp("models"))


class _BoxEnv(gym.Env):
    """A stand-in env with chosen spaces, to save policies whose spaces are wrong for rsis."""

    def __init__(self, obs_dim, act_dim, high=1.0):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-high, high, (act_dim,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, True, {}


def _save(tmp_path, name, obs_dim, act_dim, high=1.0):
    path = tmp_path / f"{name}.zip"
    PPO("MlpPolicy", _BoxEnv(obs_dim, act_dim, high), n_steps=64, batch_size=64, device="cpu").save(str(path))
    return path


def test_learned_human_drives_the_env(planar_model):
    human = agents.make_human("learned", path=planar_model, deterministic=False)
    env = gym.make("rsis/PlanarReach-v0", human=human)
    env.reset(seed=0)
    env.action_space.seed(0)  # an unseeded random arm could end the episode (success) within the 30 steps
    hands = env.unwrapped.core.world.hands
    start = hands.position.copy()
    moved = 0.0
    for _ in range(30):
        *_, term, trunc, _ = env.step(env.action_space.sample())
        moved = max(moved, float(np.abs(hands.position - start).max()))
        if term or trunc:
            break
    assert moved > 0.01
    obs = env.unwrapped._human_obs
    a = human.act(obs)
    assert a.shape == (6,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    assert human.model.observation_space.shape == env.unwrapped.human_observation_space.shape


def test_suffix_is_optional_and_a_model_object_works(planar_model):
    env = gym.make("rsis/PlanarReach-v0", human=LearnedHuman(path=str(planar_model)[:-4]))
    env.reset(seed=0)
    env.step(env.action_space.sample())
    model = PPO.load(str(planar_model), device="cpu")
    gym.make("rsis/PlanarReach-v0", human=LearnedHuman(model=model))


def test_observation_space_mismatch_is_a_clear_error(planar_model):
    small = gym.make("rsis/PlanarReachHuman-v0").observation_space.shape[0]
    big = gym.make("rsis/NeutralHoldHuman-v0").observation_space.shape[0]
    with pytest.raises(LearnedHumanSpaceError, match=rf"observes Box\({small},\), the env's human observation is "
                                                     rf"Box\({big},\) \(task 'neutral_hold'\)"):
        gym.make("rsis/NeutralHold-v0", human=agents.make_human("learned", path=planar_model))


def test_action_space_mismatch_is_a_clear_error(tmp_path):
    obs_dim = gym.make("rsis/NeutralHoldHuman-v0").observation_space.shape[0]
    expected = r"outputs Box\(4,\), the env's human action is Box\(-1, 1, \(6,\)\)"
    with pytest.raises(LearnedHumanSpaceError, match=expected):
        gym.make("rsis/NeutralHold-v0", human=LearnedHuman(path=_save(tmp_path, "act4", obs_dim, 4)))
    with pytest.raises(LearnedHumanSpaceError, match=r"actions in \[-2.0, 2.0\], the env's human action is normalised"):
        gym.make("rsis/NeutralHold-v0", human=LearnedHuman(path=_save(tmp_path, "wide", obs_dim, 6, high=2.0)))


def test_sidecar_task_must_match_unless_not_strict(planar_model, tmp_path):
    copy = tmp_path / "copy.zip"
    copy.write_bytes(planar_model.read_bytes())
    sidecar_path(copy).write_text(json.dumps({"algorithm": "PPO", "task": "pick_place"}))
    with pytest.raises(LearnedHumanSpaceError, match="trained on task 'pick_place', the env runs task 'planar_reach'"):
        gym.make("rsis/PlanarReach-v0", human=LearnedHuman(path=copy))
    gym.make("rsis/PlanarReach-v0", human=LearnedHuman(path=copy, strict=False))
    sidecar_path(copy).write_text("{broken")
    with pytest.raises(LearnedHumanError, match="is not valid JSON"):
        LearnedHuman(path=copy)


def test_bad_files_and_options(planar_model, tmp_path):
    with pytest.raises(FileNotFoundError, match="no saved model at"):
        LearnedHuman(path=tmp_path / "missing.zip")
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(LearnedHumanError, match="junk.zip is not a loadable PPO model"):
        LearnedHuman(path=junk)
    with pytest.raises(ValueError, match="unknown algorithm 'DQN'"):
        LearnedHuman(path=planar_model, algorithm="DQN")
    with pytest.raises(ValueError, match="exactly one of path="):
        LearnedHuman(path=planar_model, model=object())
    with pytest.raises(TypeError, match="lacks 'predict'"):
        LearnedHuman(model=object())


def test_training_adapters_validate_their_names():
    with pytest.raises(ValueError, match="unknown shield 'wall'"):
        make_human_env("neutral_hold", shield="wall")
    with pytest.raises(ValueError, match="unknown task 'juggle'"):
        make_human_env("juggle")
    env = gym.make("rsis/PlanarReachHuman-v0")
    with pytest.raises(PolicySpecError, match="no expert policy for task 'planar_reach'"):
        make_robot_policy("expert", env)
    with pytest.raises(PolicySpecError, match="unknown policy 'smart'"):
        make_robot_policy("smart", env)
    env = make_human_env("neutral_hold", robot="random", shield="ssa", seed=0)
    base = env.unwrapped
    assert base.robot_shield is not None and base.core.human_reward == "adversarial"
    env.reset(seed=0)
    _, r, *_ = env.step(env.action_space.sample())
    assert np.isfinite(r)


def test_train_human_script_smoke(tmp_path, script):
    module = script("train_human")
    out = tmp_path / "adv"
    summary = module.main(["--task", "planar_reach", "--robot", "zero", "--timesteps", "256", "--n-steps", "128",
                           "--batch-size", "64", "--bc-steps", "100", "--bc-epochs", "1", "--eval-episodes", "2",
                           "--out", str(out), "--no-progress", "--json", str(tmp_path / "s.json")])
    row = summary["evaluation"]["learned_vs_none"]
    assert row["episodes"] == 2 and 0 <= row["contacts_per_1000_episodes"] <= 1000
    assert json.loads(sidecar_path(out.with_suffix(".zip")).read_text())["task"] == "planar_reach"
    gym.make("rsis/PlanarReach-v0", human=agents.make_human("learned", path=out.with_suffix(".zip")))
    again = module.main(["--task", "planar_reach", "--robot", "zero", "--evaluate-only", "--out", str(out),
                         "--eval-episodes", "1", "--eval-shields", "ssa", "--no-progress"])
    assert set(again["evaluation"]) == {"learned_vs_ssa"} and again["timesteps"] == 256
    with pytest.raises(SystemExit):
        module.main(["--evaluate-only", "--out", str(tmp_path / "nothing"), "--no-progress"])


@pytest.mark.slow
def test_red_team_adversary_finds_contacts_without_the_shield_and_none_with_it_moving(tmp_path, script):
    """The README's red-team numbers in small: ~6 min of CPU.

    Unshielded, the learned human touches the moving arm; under the SSA with its certified stop it
    still reaches the arm (which a stop allows) but only at standstill or while pushing it.
    """
    module = script("train_human")
    common = ["--task", "neutral_hold", "--robot", "expert", "--timesteps", "20000", "--bc-steps", "6000",
              "--eval-episodes", "50", "--no-progress"]
    free = module.main(common + ["--shield", "none", "--out", str(tmp_path / "none")])
    guarded = module.main(common + ["--shield", "ssa", "--out", str(tmp_path / "ssa")])
    assert free["evaluation"]["learned_vs_none"]["onsets_moving"] > 0
    row = guarded["evaluation"]["learned_vs_ssa"]
    assert row["contact_episodes"] > 0 and row["onsets_moving"] == 0, row["moving_onsets"]


def test_loading_a_model_file_warns_once_that_it_can_run_code(planar_model, monkeypatch):
    monkeypatch.setattr(agents.learned, "_warned_model_trust", False)
    with pytest.warns(UntrustedModelWarning, match="only load model files you trust: SB3 zips can execute code"):
        agents.make_human("learned", path=planar_model)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UntrustedModelWarning)
        agents.make_human("learned", path=planar_model)  # once per process
        LearnedHuman(model=PPO.load(str(planar_model), device="cpu"))  # an object: no file loaded here


def test_every_script_loader_of_sb3_models_warns(planar_model, monkeypatch, script):
    for load in (load_sb3, script("red_team")._load_ppo):  # the policy registry's loader, and the red team's PPO cache
        monkeypatch.setattr(agents.learned, "_warned_model_trust", False)
        with pytest.warns(UntrustedModelWarning, match=str(planar_model)):
            load(str(planar_model))
