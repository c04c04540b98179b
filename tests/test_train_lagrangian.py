"""PPO-Lagrangian (planners.lagrangian, train.py --algo ppo-lag) and the contact-onset kinds that training counts."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from test_train_evaluate import ENV

import rsis_gym  # noqa: F401
from planners.lagrangian import LagrangeMultiplier, PPOLagrangian, cost_gae, dual_ascent
from planners.policies import RandomPolicy
from planners.shielding import shield_env
from rsis_gym.evaluation import run_episode
from shields import SafeSetAlgorithm

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def train(script):
    return script("train")


@pytest.fixture(scope="module")
def lag_run(train, tmp_path_factory):
    """An unshielded PPO-Lagrangian run short enough for a test; seed 0 touches the hand in it."""
    out = tmp_path_factory.mktemp("ppo_lag")
    summary = train.main(["--algo", "ppo-lag", "--env", ENV, "--shield", "none", "--timesteps", "768",
                          "--n-steps", "256", "--batch-size", "64", "--n-epochs", "2", "--checkpoint-freq", "0",
                          "--cost-limit", "0.5", "--lagrangian-lr", "0.2", "--lagrangian-init", "0.1",
                          "--out", str(out), "--no-progress"])
    with open(out / "episodes.csv") as f:
        episodes = list(csv.DictReader(f))
    with open(out / "contacts.csv") as f:
        contacts = list(csv.DictReader(f))
    return out, summary, episodes, contacts


def test_dual_ascent_rises_above_the_limit_and_falls_to_zero_below():
    assert dual_ascent(1.0, episode_cost=3.0, cost_limit=1.0, lr=0.5) == pytest.approx(2.0)
    assert dual_ascent(1.0, episode_cost=0.0, cost_limit=1.0, lr=0.5) == pytest.approx(0.5)
    assert dual_ascent(0.2, episode_cost=0.0, cost_limit=1.0, lr=0.5) == 0.0  # projected onto λ ≥ 0
    assert dual_ascent(0.7, episode_cost=1.0, cost_limit=1.0, lr=0.5) == pytest.approx(0.7)
    lam = LagrangeMultiplier(cost_limit=1.0, lr=0.5, value=0.0)
    trace = [lam.update(costs, step) for step, costs in enumerate([[4.0, 2.0], [], [0.0], [0.0], [0.0, 0.0]])]
    assert trace == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0])  # no episode ended: λ stays
    assert [h["episode_cost"] for h in lam.history] == [3.0, 0.0, 0.0, 0.0]
    assert [h["step"] for h in lam.history] == [0, 2, 3, 4]


@pytest.mark.parametrize("kwargs, match", [
    ({"multiplier": -0.1}, "multiplier must be a non-negative"),
    ({"episode_cost": math.nan}, "episode_cost must be a non-negative"),
    ({"cost_limit": -1.0}, "cost_limit must be a non-negative"),
    ({"lr": 0.0}, "lr must be a positive"),
    ({"lr": math.inf}, "lr must be a positive"),
])
def test_dual_ascent_refuses_bad_numbers(kwargs, match):
    args = {"multiplier": 0.0, "episode_cost": 1.0, "cost_limit": 0.5, "lr": 0.1, **kwargs}
    with pytest.raises(ValueError, match=match):
        dual_ascent(**args)


def test_multiplier_refuses_a_negative_start():
    with pytest.raises(ValueError, match="multiplier must be a non-negative"):
        LagrangeMultiplier(value=-1.0)


def test_cost_gae_equals_the_discounted_costs_to_go_within_each_episode():
    # One env, 5 steps; an episode ends after step 2 (step 3 starts a new one); zero value baseline.
    costs = np.array([[1.0], [0.0], [1.0], [1.0], [0.0]])
    starts = np.array([[1.0], [0.0], [0.0], [1.0], [0.0]])
    zeros = np.zeros_like(costs)
    adv = cost_gae(costs, zeros, starts, last_values=np.array([2.0]), last_dones=np.array([0.0]), gamma=0.5,
                   gae_lambda=1.0)
    expected = [1 + 0.25 * 1, 0.5 * 1, 1.0, 1 + 0.5 * 0 + 0.25 * 2, 0 + 0.5 * 2]
    assert adv[:, 0] == pytest.approx(expected)
    # gae_lambda 0: one-step TD errors c + γ V' − V.
    values = np.full_like(costs, 1.0)
    td = cost_gae(costs, values, starts, np.array([2.0]), np.array([1.0]), gamma=0.5, gae_lambda=0.0)
    assert td[:, 0] == pytest.approx([0.5, -0.5, 0.0, 0.5, -1.0])


def test_ppo_lag_trains_logs_lambda_and_updates_it_from_the_episode_costs(lag_run):
    out, summary, episodes, _ = lag_run
    lag = summary["lagrangian"]
    assert (lag["cost_limit"], lag["lr"]) == (0.5, 0.2)
    assert summary["training"]["contact_steps"] > 0  # the run is meant to see contacts
    assert 1 <= len(lag["history"]) <= 3  # one update per 256-step rollout that ends an episode
    assert all(h["step"] % 256 == 0 for h in lag["history"])
    # The history replays through the update rule from λ₀ = 0.1 ...
    lam = 0.1
    for h in lag["history"]:
        lam = dual_ascent(lam, h["episode_cost"], 0.5, 0.2)
        assert h["lambda"] == pytest.approx(lam)
    assert lag["final_lambda"] == pytest.approx(lam)
    first = lag["history"][0]
    assert first["episode_cost"] > 0.5 and first["lambda"] > 0.1  # the fresh policy's contacts raise λ
    # ... and its episode costs are the training callback's, counted independently from the infos.
    done = 0
    for h in lag["history"]:
        rollout = [float(e["cost"]) for e in episodes if done < int(e["step"]) <= h["step"]]
        assert len(rollout) == h["episodes"]
        assert np.mean(rollout) == pytest.approx(h["episode_cost"])
        done = h["step"]
    assert sum(float(e["cost"]) for e in episodes) == sum(int(e["contact_steps"]) for e in episodes)
    assert all(float(e["lambda"]) >= 0 for e in episodes)
    assert any((out / "tb").rglob("events.out.tfevents.*"))


def test_ppo_lag_model_loads_as_ppo_and_keeps_lambda(lag_run):
    out, summary, _, _ = lag_run
    env = gym.make(ENV)
    assert isinstance(PPO.load(out / "model.zip", device="cpu"), PPO)
    model = PPOLagrangian.load(out / "model.zip", env=None, device="cpu")
    assert model.lagrange.value == pytest.approx(summary["lagrangian"]["final_lambda"])
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action.astype(env.action_space.dtype))


def test_training_counts_onsets_by_kind(lag_run):
    _, summary, episodes, contacts = lag_run
    counts = summary["training"]
    kinds = {k: counts[f"onsets_{k}"] for k in ("moving", "pushed", "standstill")}
    assert sum(kinds.values()) > 0
    for kind, n in kinds.items():
        assert sum(int(e[f"onsets_{kind}"]) for e in episodes) <= n  # the last, unfinished episode may add
        assert sum(c["kind"] == kind for c in contacts) <= n
    assert sum(kinds.values()) <= counts["contact_onsets"] + sum(c["kind"] == "" for c in contacts)
    assert {c["kind"] for c in contacts} <= {"moving", "pushed", "standstill", ""}


@pytest.mark.parametrize("shield", ["none", "ssa"])
def test_onset_wrapper_equals_the_evaluation_classifier(train, shield):
    seed = 7
    env = train.make_env(ENV, shield=shield)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    policy = RandomPolicy(env)
    kinds = dict.fromkeys(("standstill", "pushed", "moving"), 0)
    while True:
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if info["contact_onset"] is not None:
            kinds[info["contact_onset"]] += 1
        if term or trunc:
            break
    fresh = shield_env(gym.make(ENV), shield)
    base = fresh.unwrapped
    travel = SafeSetAlgorithm(base.robot, d_min=base.d_min) if shield == "none" else None
    result = run_episode(fresh, RandomPolicy(fresh), seed, travel=travel)
    assert kinds == result.onsets
    if shield == "none":
        assert kinds["moving"] > 0 and kinds["pushed"] > 0  # seed 7: the random arm hits the hand, then is pushed


@pytest.mark.parametrize("argv, message", [
    (["--cost-limit", "1"], "--cost-limit applies to --algo ppo-lag only"),
    (["--algo", "sac", "--lagrangian-lr", "0.1"], "--lagrangian-lr applies to --algo ppo-lag only"),
    (["--lagrangian-init", "0.5"], "--lagrangian-init applies to --algo ppo-lag only"),
    (["--algo", "ppo-lag", "--cost-limit", "-1"], "a non-negative finite number"),
    (["--algo", "ppo-lag", "--cost-limit", "nan"], "a non-negative finite number"),
    (["--algo", "ppo-lag", "--lagrangian-lr", "0"], "a positive finite number"),
    (["--algo", "ppo-lag", "--lagrangian-init", "-0.1"], "a non-negative finite number"),
])
def test_train_refuses_bad_lagrangian_arguments(train, tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        train.main([*argv, "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


@pytest.fixture(scope="module")
def rl_table(script):
    return script("rl_table")


@pytest.mark.filterwarnings("ignore:loading the SB3 model")
def test_rl_table_records_a_run_and_its_evaluation(lag_run, rl_table, script, tmp_path):
    out, summary, episodes, _ = lag_run
    evaluate = script("evaluate")
    for shield in ("none", "ssa"):
        evaluate.main(["--env", ENV, "--shields", shield, "--episodes", "2", "--seed", "1000", "--policies",
                       f"sb3:{out / 'model.zip'}", "--out", str(tmp_path / f"eval_{shield}"), "--no-plot",
                       "--no-progress"])
    path = tmp_path / "safe_rl.json"
    rec = rl_table.record(out, tmp_path / "eval_ssa", "python scripts/train.py …", "python scripts/evaluate.py …")
    assert rec["training"]["contact_steps"] == summary["training"]["contact_steps"] > 0
    final = episodes[-rl_table.FINAL_EPISODES:]
    assert rec["training"]["final_success_rate"] == pytest.approx(np.mean([e["success"] == "True" for e in final]))
    assert rec["final_lambda"] == summary["lagrangian"]["final_lambda"]
    assert rec["evaluation"]["episodes"] == 2 and rec["evaluation"]["shield"] == "ssa"
    assert rec["evaluation"]["onsets_moving"] is not None  # classified under the shield
    rl_table.add(path, rec)
    rl_table.add(path, {**rec, "shield": "ssa-predicted"})
    rl_table.add(path, {**rec, "seed": 1})
    records = rl_table.add(path, {**rec, "wall_time_s": 1.0})  # the same env, algorithm, shield and seed: replaced
    assert [(r["shield"], r["seed"], r["wall_time_s"]) for r in records] == [
        ("ssa-predicted", 0, rec["wall_time_s"]), ("none", 1, rec["wall_time_s"]), ("none", 0, 1.0)]
    table = rl_table.render(path)
    lines = table.splitlines()
    assert len(lines) == 5 and all(line.count("|") == lines[0].count("|") for line in lines)
    t = rec["training"]
    kinds = f"{t['onsets_moving']} / {t['onsets_pushed']} / {t['onsets_standstill']}"
    assert f"| PPO-Lagrangian (d = 0.5) | none | 0 | 768 | 1 | {t['episodes']} | {kinds} | {t['contact_steps']} |" in lines[4]
    unshielded = rl_table.record(out, tmp_path / "eval_none", "", "")["evaluation"]
    assert all(unshielded[f"onsets_{k}"] is not None for k in ("moving", "pushed", "standstill"))  # classified too
    unclassified = {**rec, "evaluation": {**unshielded, "onsets_moving": None}}  # records from before classification
    assert rl_table.safe_rl_table([unclassified]).splitlines()[2].count("| – |") == 1


def test_rl_table_refuses_an_evaluation_of_several_policies(lag_run, rl_table, tmp_path):
    out = lag_run[0]
    (tmp_path / "summary.json").write_text(json.dumps({"seed": 0, "rows": [{}, {}]}))
    with pytest.raises(ValueError, match="expected the evaluation of one policy under one shield, got 2 rows"):
        rl_table.record(out, tmp_path, "", "")


def test_docs_table_is_rendered_from_the_records(rl_table):
    doc = (ROOT / "docs" / "rl.md").read_text()
    start = "<!-- generated by: python scripts/rl_table.py docs/results/rl/safe_rl.json -->\n"
    body = doc.split(start, 1)[1].split("<!-- end generated -->", 1)[0]
    assert body == rl_table.render(ROOT / "docs" / "results" / "rl" / "safe_rl.json")


def test_ppo_lag_refuses_an_env_without_a_cost():
    model = PPOLagrangian("MlpPolicy", "Pendulum-v1", n_steps=32, batch_size=32, device="cpu", seed=0)
    with pytest.raises(KeyError, match=r"PPO-Lagrangian needs info\['cost'\] at every step"):
        model.learn(32)


def test_policy_step_uses_the_reward_advantage_minus_lambda_times_the_cost_advantage(train):
    env = train.make_training_env(ENV, "none", None, 1, seed=7, monitor_dir=None)
    model = PPOLagrangian("MlpPolicy", env, n_steps=256, batch_size=64, seed=7, device="cpu", cost_limit=0.0,
                          lagrangian_lr=0.5, lagrangian_init=0.2)
    _, callback = model._setup_learn(256, callback=None)
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, 256)
    buf = model.rollout_buffer
    costs = np.asarray(model._cost_recorder.costs)
    assert costs.sum() > 0  # seed 7's fresh policy touches the hand
    history = model.lagrange.history  # one entry if an episode ended in the rollout
    lam = model.lagrange.value
    assert lam == (0.2 if not history else pytest.approx(dual_ascent(0.2, history[0]["episode_cost"], 0.0, 0.5)))
    assert lam > 0
    adv_r = buf.returns - buf.values  # SB3's returns are its advantages plus the values
    adv_r = (adv_r - adv_r.mean()) / (adv_r.std() + 1e-8)
    adv_c = model._cost_returns - model.predict_cost_values(buf.observations.reshape(256, -1)).reshape(256, 1)
    expected = (adv_r - lam * (adv_c - adv_c.mean())) / (1 + lam)
    assert np.allclose(buf.advantages, expected, atol=1e-5)
    env.close()
