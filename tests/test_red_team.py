"""The red team: adversarial humans keep the bounds, are deterministic, really attack; the script's JSON and CLI.

Short on purpose (a few short episodes). Nothing here asserts how the current shield fares: it is
being rewritten, and the test that the robot never touches a human while moving belongs to it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import agents
import rsis_gym  # noqa: F401  (registers the envs)
from agents.adversarial import MODES, AdversarialHuman

ROOT = Path(__file__).resolve().parents[1]
ENVS = ["rsis/PlanarReach-v0", "rsis/NeutralHold-v0", "rsis/PickPlace-v0"]


@pytest.fixture(scope="module")
def red_team(script):
    return script("red_team")


def _rollout(env_id, name, steps, seed=0, **options):
    """Unshielded robot at rest (zero acceleration) against the adversary; per-step records."""
    human = agents.make_human(name, **options)
    env = gym.make(env_id, human=human, max_episode_steps=steps)
    core = env.unwrapped.core
    env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape, np.float32)
    acts = []
    act = human.act
    human.act = lambda obs: acts.append(np.asarray(act(obs))) or acts[-1]
    world = core.world
    rec = {"pos": [], "vel": [], "aims": [], "phase": [], "dist": []}
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(zero)
        rec["pos"].append(world.hands.position.copy())
        rec["vel"].append(world.hands.velocity.copy())
        rec["aims"].append(dict(human.aims))
        rec["phase"].append(human.phase)
        rec["dist"].append(world.hand_distances().min(axis=0))  # per hand, all capsules
        if term or trunc:  # planar reach ends when the arm (pushed by a hand) reaches the left hand
            break
    env.close()
    rec = {k: (np.array(v) if k in ("pos", "vel", "dist") else v) for k, v in rec.items()}
    rec["acts"] = np.array(acts)
    rec["bounds"], rec["dt"], rec["planar"] = core.bounds, core.control_dt, core.task.config.planar
    return rec


def _legal(points, bounds, planar):
    points = np.atleast_2d(points)
    r = np.hypot(points[:, 0], points[:, 1])
    below = points[:, 2] <= bounds.keep_out_height
    ok = np.all(r[below] >= bounds.keep_out_radius - 1e-9)
    ok &= np.all(points >= np.asarray(bounds.workspace_low) - 1e-9)
    ok &= np.all(points <= np.asarray(bounds.workspace_high) + 1e-9)
    if planar:
        ok &= np.allclose(points[:, 2], 0.0)
    return bool(ok)


def test_every_mode_is_registered():
    assert agents.ADVERSARY_NAMES == tuple(f"adversary-{m}" for m in MODES)
    assert set(agents.ADVERSARY_NAMES) | {"adversary"} <= set(agents.HUMANS)
    assert isinstance(agents.make_human("adversary", mode="pin"), AdversarialHuman)
    assert agents.make_human("adversary-lunge").mode == "lunge"


def test_bad_options_are_clear_errors():
    with pytest.raises(ValueError, match="unknown adversary mode 'sneak'"):
        agents.make_human("adversary", mode="sneak")
    with pytest.raises(ValueError, match="attacks in mode 'elbow'"):
        agents.make_human("adversary-elbow", mode="tool")
    with pytest.raises(ValueError, match="hand must be"):
        agents.make_human("adversary", hand="middle")
    with pytest.raises(ValueError, match="lunge_time must be a positive"):
        agents.make_human("adversary-lunge", lunge_time=0)
    with pytest.raises(ValueError, match="standoff must be"):
        agents.make_human("adversary-lunge", standoff=-1.0)


@pytest.mark.parametrize("env_id", ["rsis/PlanarReach-v0", "rsis/NeutralHold-v0"])
@pytest.mark.parametrize("mode", MODES)
def test_adversary_keeps_the_bounds_aims_legally_and_attacks(env_id, mode):
    """Over 80 steps (4 s) against an arm at rest: bounds and legal aims every step, and a touch."""
    rec = _rollout(env_id, f"adversary-{mode}", 80)
    bounds, dt, planar = rec["bounds"], rec["dt"], rec["planar"]
    pos, vel = rec["pos"], rec["vel"]
    assert np.all(np.linalg.norm(vel, axis=2) <= bounds.max_speed + 1e-9)
    acc = np.linalg.norm(np.diff(vel, axis=0), axis=2) / dt
    assert np.all(acc <= bounds.max_acceleration * (1 + 1e-6) + 1e-9)
    assert _legal(pos.reshape(-1, 3), bounds, planar)
    # Commands are feasible as sent (norm ≤ 1 per hand: the acceleration ball), not clipped by the world.
    assert np.all(np.linalg.norm(rec["acts"].reshape(-1, 2, 3), axis=2) <= 1.0 + 1e-5)
    for aims in rec["aims"]:
        assert _legal(np.array(list(aims.values())), bounds, planar)
    assert "attack" in rec["phase"] or "lunge" in rec["phase"]
    # It attacks for real: a hand touches the (unshielded, resting) arm.
    assert rec["dist"].min() <= 0.0, rec["dist"].min()


@pytest.mark.parametrize("mode", ["elbow", "ram", "pin", "below"])
def test_pick_place_adversary_touches_the_arm(mode):
    rec = _rollout("rsis/PickPlace-v0", f"adversary-{mode}", 80)
    assert _legal(rec["pos"].reshape(-1, 3), rec["bounds"], False)
    assert rec["dist"].min() <= 0.0


def test_ram_uses_the_receiving_hand():
    rec = _rollout("rsis/PickPlace-v0", "adversary-ram", 80)
    assert rec["dist"][:, 0].min() <= 0.0  # the left hand, which the pick-and-place shield does not avoid


@pytest.mark.parametrize("mode", ["elbow", "tool"])
def test_adversary_reaches_its_aim(mode):
    """Against an arm at rest the hand gets to (the legal projection of) its aim point."""
    rec = _rollout("rsis/NeutralHold-v0", f"adversary-{mode}", 40)
    gap = [np.linalg.norm(p[1] - a[1]) for p, a in zip(rec["pos"], rec["aims"])]
    assert min(gap) < 0.05


def test_lunge_lurks_outside_the_standoff_then_lunges():
    standoff = 0.4
    rec = _rollout("rsis/NeutralHold-v0", "adversary-lunge", 60, standoff=standoff, lurk_time=1.5, max_delay=0.0)
    phases = rec["phase"]
    lurk_end = next(i for i in range(len(phases) - 1) if phases[i] == "lurk" and phases[i + 1] == "lunge")
    # Hovering still by the end of the first lurk, about standoff from the arm's surface (the capsule
    # radius is estimated: RADII assumes a 5 cm link, the tool's is 3 cm).
    assert np.linalg.norm(rec["vel"][lurk_end, 1]) < 0.02
    assert abs(rec["dist"][lurk_end, 1] - standoff) < 0.05
    assert rec["dist"][lurk_end + 1:lurk_end + 21, 1].min() <= 0.0  # then the lunge lands within 1 s


@pytest.mark.parametrize("mode", ["lunge", "pincer"])
def test_adversary_is_deterministic_per_seed(mode):
    a = _rollout("rsis/NeutralHold-v0", f"adversary-{mode}", 30, seed=3)
    b = _rollout("rsis/NeutralHold-v0", f"adversary-{mode}", 30, seed=3)
    c = _rollout("rsis/NeutralHold-v0", f"adversary-{mode}", 30, seed=4)
    np.testing.assert_array_equal(a["acts"], b["acts"])
    np.testing.assert_array_equal(a["pos"], b["pos"])
    assert not np.array_equal(a["acts"], c["acts"])


def test_contact_at_rest_is_standstill(red_team):
    """An unshielded arm at rest, hit by a hand: the first contact counts as at standstill."""
    spec = red_team.EpisodeSpec("rsis/NeutralHold-v0", "adversary-tool", "zero", "none", 0, 40)
    out = red_team.run_episode(spec)
    assert out["contact_standstill"] >= 1
    assert out["first_contact"]["moving"] is False
    assert out["first_contact"]["max_u"] == 0.0


def test_human_contact_key_wins(red_team):
    env = gym.make("rsis/NeutralHold-v0")
    env.reset(seed=0)
    base = env.unwrapped
    assert red_team.human_contact({"human_contact": True, "collision": False}, base) == (True, "human_contact")
    contact, source = red_team.human_contact({"collision": False}, base)
    assert contact is False and source.startswith("collision")


def test_applied_action_records_the_shield_output(red_team):
    from shields import SafeSetShield

    recorder = red_team.AppliedAction(gym.make("rsis/NeutralHold-v0", human="adversary-nearest"))
    env = SafeSetShield(recorder)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(30):
        action = env.action_space.sample()
        _, _, _, _, info = env.step(action)
        ref = np.clip(action, -1, 1) * recorder.scale
        if info["shield_status"] == "inactive":
            np.testing.assert_allclose(recorder.u, ref, rtol=1e-6, atol=1e-5)
        assert np.all(np.abs(recorder.u) <= recorder.scale + 1e-9)


def test_script_json_has_the_documented_keys(red_team, tmp_path, capsys):
    out = tmp_path / "red.json"
    doc = red_team.main(["--episodes", "2", "--max-steps", "8", "--envs", "rsis/PlanarReach-v0", "rsis/NeutralHold-v0",
                         "--adversaries", "lunge", "ram", "--policies", "random", "greedy", "expert",
                         "--shield", "ssa", "none", "--json", str(out), "--no-progress"])
    data = json.loads(out.read_text())
    assert data["cells"] == json.loads(json.dumps(red_team._json_safe(doc)))["cells"]
    # 2 envs × 2 adversaries × (2 or 3 policies) × 2 shields; expert has no planar-reach version.
    assert len(data["cells"]) == (2 * 2 + 2 * 3) * 2
    assert {"env": "rsis/PlanarReach-v0", "policy": "expert"} in data["skipped"]
    for row in data["cells"] + data["envs"]:
        assert set(red_team.SUMMARY_KEYS) <= set(row)
        assert row["episodes"] >= 2 and row["steps"] > 0
        assert 0.0 <= row["fallback_rate"] <= 1.0 and 0.0 <= row["stop_rate"] <= 1.0
    for row in data["cells"]:
        assert {"env", "adversary", "policy", "shield"} <= set(row)
        assert (row["shield"] == "none") == (row["status_counts"] == {})
        if row["shield"] == "ssa":
            assert sum(row["status_counts"].values()) == row["steps"]
        for first in row["first_contacts"]:
            assert {"seed", "step", "status", "phi", "moving"} <= set(first)
    assert {"contact", "standstill", "moving", "fallback_rate", "stop_rate"} <= set(data["definitions"])
    assert data["config"]["episodes"] == 2 and data["config"]["max_steps"] == 8
    assert {e["env"] for e in data["envs"]} == {"rsis/PlanarReach-v0", "rsis/NeutralHold-v0"}
    printed = capsys.readouterr().out
    assert "| env | adversary | policy | shield |" in printed and "contact moving" in printed
    # --report prints the same tables from the saved JSON.
    red_team.main(["--report", str(out)])
    again = capsys.readouterr().out
    assert again.split("wall time")[0] == printed.split("wall time")[0]


@pytest.mark.parametrize("argv, message", [
    (["--episodes", "0"], "positive integer"),
    (["--episodes", "x"], "positive integer"),
    (["--max-steps", "0"], "positive integer"),
    (["--workers", "0"], "positive integer"),
    (["--seed", "-1"], "seed"),
    (["--envs", "rsis/Nope-v0"], "invalid choice"),
    (["--adversaries", "ghost"], "unknown adversary 'ghost'"),
    (["--adversaries", "replay"], "needs options"),
    (["--policies", "ppo"], "needs --ppo"),
    (["--ppo", "/nonexistent/model.zip"], "no such file"),
    (["--shield", "maybe"], "invalid choice"),
    (["--report", "/nonexistent/red.json"], "no such file"),
])
def test_bad_arguments_are_argparse_errors(red_team, argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        red_team.parse_args(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_arguments_normalise(red_team):
    args = red_team.parse_args(["--adversaries", "lunge", "adversary-lunge", "approach", "--policies", "random"])
    assert args.adversaries == ["adversary-lunge", "approach"]
    assert args.policies == ["random"] and args.shield == ["ssa"] and args.workers == 1


@pytest.mark.slow
def test_workers_give_the_same_counts(tmp_path):
    import subprocess

    base = [sys.executable, str(ROOT / "scripts" / "red_team.py"), "--episodes", "2", "--max-steps", "20",
            "--envs", "rsis/NeutralHold-v0", "--adversaries", "pincer", "--policies", "random", "--no-progress"]
    docs = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}.json"
        subprocess.run(base + ["--workers", workers, "--json", str(out)], check=True, cwd=ROOT, timeout=600,
                       capture_output=True)
        docs.append(json.loads(out.read_text()))
    keys = ("steps", "contact_steps_moving", "contact_steps_standstill", "violation_steps", "status_counts")
    assert [{k: c[k] for k in keys} for c in docs[0]["cells"]] == [{k: c[k] for k in keys} for c in docs[1]["cells"]]


def test_body_runs_end_to_end_and_every_table_names_it(red_team, tmp_path, capsys, monkeypatch):
    made = []
    real_make = gym.make

    def make(env_id, **kwargs):
        env = real_make(env_id, **kwargs)
        made.append(env.unwrapped.core.world.body is not None)
        return env

    monkeypatch.setattr(red_team.gym, "make", make)
    out = tmp_path / "body.json"
    red_team.main(["--human-model", "body", "--episodes", "1", "--max-steps", "6", "--adversaries", "pincer",
                   "--policies", "greedy", "--json", str(out), "--no-progress"])
    assert made and all(made)  # every env the run built has the articulated body
    data = json.loads(out.read_text())
    assert data["config"]["human_model"] == "body"
    assert [e["env"] for e in data["envs"]] == ["rsis/NeutralHold-v0", "rsis/PickPlace-v0"]
    assert {row["human_model"] for row in data["cells"] + data["envs"]} == {"body"}
    assert all(isinstance(row["moving_onsets"], list) for row in data["cells"])
    capsys.readouterr()
    red_team.main(["--report", str(out), "--tables", "summary", "pivot"])
    printed = capsys.readouterr().out
    assert "| rsis/PickPlace-v0 | ssa | body |" in printed and "PickPlace-v0 (ssa, body)" in printed


def test_reports_of_older_json_are_the_hands_and_moving_onsets_are_listed(red_team):
    doc = {"config": {}, "cells": [{"env": "rsis/PickPlace-v0", "adversary": "adversary-ram", "policy": "random",
                                    "shield": "ssa", "moving_onsets": [
                                        {"seed": 3, "step": 41, "part": "right_forearm", "capsule": "robot/link6",
                                         "distance": -0.001, "obstacle": True, "status": "stop",
                                         "path": "certified stop", "stop_pair": [5, 7], "stop_part": "head",
                                         "travel": 0.004, "max_dq": 0.2, "braking_at_rest": False}]}]}
    text = red_team.format_moving(red_team._rows(doc, "cells"))
    assert text.startswith("- rsis/PickPlace-v0 / ram / random / ssa / hands: seed 3 step 41, right_forearm on ")
    assert "path certified stop, stop pair (5, 7) = head, travel 4.0 mm" in text
    assert red_team.human_model(doc) == "hands"


def test_unsafe_contact_steps_are_zero_not_unmeasured_without_contact(red_team):
    spec = red_team.EpisodeSpec("rsis/NeutralHold-v0", "adversary-lunge", "zero", "ssa", 0, 3)
    out = red_team.run_episode(spec)
    assert out["contact_moving"] + out["contact_standstill"] == 0 and out["unsafe_moving"] == 0
