"""scripts/train.py and scripts/evaluate.py: shielded training end to end, and a table that counts right."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO, SAC  # noqa: E402

import rsis_gym  # noqa: E402,F401
from planners.policies import PolicySpecError, load_sb3, make_robot_policy  # noqa: E402
from shields import SafeSetShield  # noqa: E402

ENV = "rsis/PlanarReach-v0"


@pytest.fixture(scope="module")
def train(script):
    return script("train")


@pytest.fixture(scope="module")
def evaluate(script):
    return script("evaluate")


@pytest.fixture(scope="module")
def trained(train, tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo_ssa")
    summary = train.main(["--algo", "ppo", "--env", ENV, "--shield", "ssa", "--timesteps", "1024", "--n-steps", "256",
                          "--batch-size", "64", "--checkpoint-freq", "512", "--out", str(out), "--no-progress",
                          "--json", str(out / "copy.json"), "--gamma", "0.98", "--ent-coef", "0.01",
                          "--net-arch", "32,32", "--n-epochs", "4", "--log-std-init", "-0.5"])
    return out, summary


def test_shielded_ppo_trains_saves_and_counts_from_the_infos(trained):
    out, summary = trained
    assert (out / "model.zip").is_file()
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["ppo_1024_steps.zip", "ppo_512_steps.zip"]
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    assert json.loads((out / "copy.json").read_text()) == json.loads((out / "summary.json").read_text())
    counts = summary["training"]
    assert summary["timesteps"] == counts["steps"] == 1024
    assert counts["shield_interventions"] > 0  # a fresh policy's actions get projected
    assert 0 <= counts["contact_episodes"] <= counts["episodes"]
    # The callback's episode and success counts agree with SB3's Monitor CSV (is_success column).
    with open(out / "monitor" / "0.monitor.csv") as f:
        f.readline()  # the JSON header line
        episodes = list(csv.DictReader(f))
    assert len(episodes) == counts["episodes"] > 0
    assert sum(row["is_success"] == "True" for row in episodes) == counts["successes"]
    # episodes.csv (the learning curve) agrees with the callback's totals; contacts.csv has one row per onset.
    with open(out / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == counts["episodes"] and sum(int(r["contact_steps"]) for r in rows) <= counts["contact_steps"]
    assert sorted(int(r["step"]) for r in rows) == [int(r["step"]) for r in rows]
    with open(out / "contacts.csv") as f:
        assert len(list(csv.DictReader(f))) == counts["contact_onsets"] >= counts["contact_onsets_at_joint_limit"]
    # The PPO flags reached the model.
    model = PPO.load(str(out / "model.zip"), device="cpu")
    assert (model.gamma, model.ent_coef, model.n_epochs) == (0.98, 0.01, 4)
    assert model.policy.net_arch == [32, 32]
    assert float(model.policy.log_std.detach()[0]) == pytest.approx(-0.5, abs=0.1)
    assert summary["hyperparameters"]["net_arch"] == [32, 32] and summary["residual"] is None


def test_saved_model_loads_and_evaluates(trained, evaluate, tmp_path):
    out, _ = trained
    model = load_sb3(out / "model")  # suffix optional
    assert isinstance(model, PPO)
    summary = evaluate.main(["--env", ENV, "--policies", f"sb3:{out / 'model.zip'}", "--shields", "ssa,none",
                             "--episodes", "2", "--out", str(tmp_path), "--no-progress", "--json",
                             str(tmp_path / "e.json")])
    assert [(r["shield"], r["episodes"]) for r in summary["rows"]] == [("ssa", 2), ("none", 2)]
    assert (tmp_path / "min_distance.png").stat().st_size > 0
    assert json.loads((tmp_path / "e.json").read_text())["rows"][0]["policy"] == f"sb3:{out / 'model.zip'}"


def test_sac_trains_and_is_detected_on_load(train, tmp_path):
    train.main(["--algo", "sac", "--env", ENV, "--shield", "none", "--timesteps", "150", "--batch-size", "32",
                "--out", str(tmp_path), "--no-progress", "--no-tensorboard", "--checkpoint-freq", "0"])
    assert isinstance(load_sb3(tmp_path / "model.zip"), SAC)


def test_shielded_residual_trains_and_evaluates(train, evaluate, tmp_path):
    """--residual expert end to end on pick-and-place: the model acts on obs + base action; evaluate rebuilds it."""
    out = tmp_path / "res"
    summary = train.main(["--env", "rsis/PickPlace-v0", "--shield", "ssa", "--residual", "expert", "--residual-scale",
                          "0.2", "--reward-offset", "-4.5", "--timesteps", "128", "--n-steps", "64", "--batch-size",
                          "32", "--n-epochs", "1", "--out", str(out), "--no-progress", "--no-tensorboard",
                          "--checkpoint-freq", "0", "--normalize-reward", "--max-episode-steps", "40"])
    assert summary["residual"] == {"base": "expert", "scale": 0.2} and summary["reward_offset"] == -4.5
    # episodes.csv keeps the Monitor's unnormalised returns (offset included) under --normalize-reward.
    with open(out / "monitor" / "0.monitor.csv") as f:
        f.readline()
        monitor = [float(r["r"]) for r in csv.DictReader(f)]
    with open(out / "episodes.csv") as f:
        logged = [float(r["return"]) for r in csv.DictReader(f) if r["env"] == "0"]
    assert len(monitor) == len(logged) >= 3 and logged == pytest.approx(monitor, abs=1e-5)
    assert max(logged) < 0  # the offset makes every step cost
    model = PPO.load(str(out / "model.zip"), device="cpu")
    plain = gym.make("rsis/PickPlace-v0")
    assert model.observation_space.shape[0] == plain.observation_space.shape[0] + plain.action_space.shape[0]
    spec = f"residual:expert:{out / 'model.zip'}"
    result = evaluate.main(["--env", "rsis/PickPlace-v0", "--policies", f"expert,{spec}", "--shields", "ssa",
                            "--episodes", "1", "--seed", "7", "--max-episode-steps", "15", "--out",
                            str(tmp_path / "eval"), "--no-progress", "--no-plot"])
    assert [r["policy"] for r in result["rows"]] == ["expert", spec]
    assert result["residual_scales"] == {spec: 0.2}  # as trained, from summary.json
    assert all(r["episodes"] == 1 and r["contact_steps"] == 0 for r in result["rows"])
    with pytest.raises(PolicySpecError, match="needs the env wrapped in ResidualAction"):
        make_robot_policy(spec, plain)
    with pytest.raises(SystemExit):
        evaluate.main(["--policies", "residual:smart:x.zip", "--no-progress"])


def _independent_count(policy_name, shield, seeds, model=None):
    """Step the env by hand and count from the raw infos (no rsis_gym.evaluation code)."""
    env = gym.make(ENV, human="waypoints")
    if shield == "ssa":
        env = SafeSetShield(env)
    rows = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        contacts = violations = active = steps = 0
        dmin = np.inf
        while True:
            if policy_name == "random":
                action = env.action_space.sample()
            elif policy_name == "zero":
                action = np.zeros(env.action_space.shape, np.float32)
            else:
                action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            steps += 1
            contacts += info["collision"]
            violations += info["violation"]
            active += info.get("shield_active", False)
            dmin = min(dmin, info["min_distance"])
            if term or trunc:
                break
        rows.append(dict(success=info["is_success"], contacts=contacts, violations=violations, active=active,
                         steps=steps, dmin=dmin))
    return {
        "success_rate": sum(r["success"] for r in rows) / len(rows),
        "contact_steps": sum(r["contacts"] for r in rows),
        "episodes_with_contact": sum(r["contacts"] > 0 for r in rows),
        "violation_steps": sum(r["violations"] for r in rows),
        "min_distance": min(r["dmin"] for r in rows),
        "shield_activity": sum(r["active"] for r in rows) / sum(r["steps"] for r in rows),
    }


def test_table_equals_an_independent_count_of_the_raw_episodes(trained, evaluate, tmp_path):
    out, _ = trained
    sb3 = f"sb3:{out / 'model.zip'}"
    seed, episodes = 3, 4
    summary = evaluate.main(["--env", ENV, "--policies", f"zero,random,{sb3}", "--shields", "none,ssa",
                             "--humans", "waypoints", "--episodes", str(episodes), "--seed", str(seed),
                             "--out", str(tmp_path), "--no-progress", "--no-plot"])
    with open(tmp_path / "table.csv") as f:
        csv_rows = list(csv.DictReader(f))
    model = PPO.load(str(out / "model.zip"), device="cpu")
    seeds = range(seed, seed + episodes)
    assert len(summary["rows"]) == len(csv_rows) == 6
    for row, csv_row in zip(summary["rows"], csv_rows, strict=True):
        name = "sb3" if row["policy"] == sb3 else row["policy"]
        expected = _independent_count(name, row["shield"], seeds, model)
        for key, value in expected.items():
            assert row[key] == pytest.approx(value), (row["policy"], row["shield"], key)
            assert float(csv_row[key]) == pytest.approx(value, rel=1e-9)
    # summary.json is strict JSON: an episode without success has time_to_success null, not NaN.
    written = json.loads((tmp_path / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert written["rows"][0]["policy"] == "zero" and written["rows"][0]["mean_time_to_success"] is None
    # Not a vacuous check: unshielded runs made contact, and the shield acted.
    assert sum(r["contact_steps"] for r in summary["rows"] if r["shield"] == "none") > 0
    assert all(r["shield_activity"] > 0 for r in summary["rows"] if r["shield"] == "ssa")
    # Contact onsets are classified with and without a shield (planners.shielding.travel_bound).
    unshielded = [r for r in summary["rows"] if r["shield"] == "none"]
    assert sum(r[f"contact_onsets_{k}"] for r in unshielded for k in ("moving", "pushed", "standstill")) > 0


def test_evaluate_rejects_bad_specs(evaluate, tmp_path):
    env = gym.make(ENV)
    with pytest.raises(PolicySpecError, match="no expert policy for task 'planar_reach'"):
        make_robot_policy("expert", env)
    with pytest.raises(PolicySpecError, match="unknown policy 'smart'"):
        make_robot_policy("smart", env)
    with pytest.raises(FileNotFoundError, match="no saved SB3 model"):
        make_robot_policy(f"sb3:{tmp_path / 'missing.zip'}", env)
    with pytest.raises(SystemExit):
        evaluate.main(["--shields", "wall", "--no-progress"])


def test_evaluate_rejects_a_model_for_another_env(trained):
    out, _ = trained
    env = gym.make("rsis/NeutralHold-v0")
    with pytest.raises(PolicySpecError, match=r"the env observes"):
        make_robot_policy(f"sb3:{out / 'model.zip'}", env)


def test_train_rejects_bad_arguments(train, tmp_path):
    with pytest.raises(SystemExit):
        train.main(["--env", "rsis/Nope-v0", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        train.main(["--timesteps", "0", "--out", str(tmp_path)])
    with pytest.raises(ValueError, match="unknown shield 'wall'"):
        train.make_env(ENV, shield="wall")
