"""Every script's command line: bad numbers are argparse errors (exit 2, naming the option), every option is documented.

The scripts are loaded by path and their ``main(argv)`` called in-process: argparse rejects the
arguments before any env is built, so each case costs milliseconds. demo.py, evaluate_rsis.py and
reproduce_neutral_hold.py are checked elsewhere.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from rsis_gym.cli import HelpFormatter, finite_float, nonnegative_int, positive_float, positive_int

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ("bench_distance", "bench_env", "bench_planners", "bench_shield", "evaluate", "feasibility_sweep",
           "import_bvh", "plot_training", "record_human", "red_team", "stress_shield", "teleop", "train", "train_human")


BAD = [
    # The invocations of issue #15 (a KeyError, an IndexError, an exit 0, a 10⁹-element list before).
    ("stress_shield", ["--episodes", "0"], "--episodes", "a positive integer"),
    ("bench_shield", ["--steps", "0"], "--steps", "a positive integer"),
    ("train_human", ["--timesteps", "-1"], "--timesteps", "a positive integer"),
    ("teleop", ["--no-viewer", "--keys", "UP*1000000000"], "--keys", "add up to 1000000000 steps; at most 100000"),
    # One of each kind of check in every other script.
    ("teleop", ["--no-viewer", "--keys", "UP*0"], "--keys", "must be an integer ≥ 1"),
    ("teleop", ["--no-viewer", "--keys", "UP*x"], "--keys", "must be an integer ≥ 1"),
    ("teleop", ["--no-viewer", "--keys", "WARP"], "--keys", "unknown key 'WARP'"),
    ("teleop", ["--step", "-0.1"], "--step", "a positive finite number"),
    ("teleop", ["--duration", "inf"], "--duration", "a positive finite number"),
    ("teleop", ["--level", "7"], "--level", "invalid choice"),
    ("stress_shield", ["--control-dt", "0"], "--control-dt", "a positive finite number"),
    ("stress_shield", ["--envs", "rsis/Nope-v0"], "--envs", "invalid choice"),
    ("bench_shield", ["--env-steps", "-1"], "--env-steps", "a non-negative integer"),
    ("bench_env", ["--repeats", "0"], "--repeats", "a positive integer"),
    ("bench_env", ["--human", "ghost"], "--human", "invalid choice"),
    ("bench_distance", ["--number", "0"], "--number", "a positive integer"),
    ("bench_planners", ["--horizons", "6", "0"], "--horizons", "a positive integer"),
    ("bench_planners", ["--seed", "-3"], "--seed", "a non-negative integer"),
    ("evaluate", ["--episodes", "0"], "--episodes", "a positive integer"),
    ("evaluate", ["--residual-scale", "nan"], "--residual-scale", "a positive finite number"),
    ("evaluate", ["--threads", "0"], "--threads", "a positive integer"),
    ("feasibility_sweep", ["--k-phis", "0.3:1.2:0"], "--k-phis", "STEP > 0"),
    ("feasibility_sweep", ["--k-phis", "0:1e9:1e-9"], "--k-phis", "at most 1000"),
    ("feasibility_sweep", ["--etas", "0.1,nan"], "--etas", "finite numbers ≥ 0"),
    ("feasibility_sweep", ["--baseline", "0.1,1.0"], "--baseline", "three numbers"),
    ("feasibility_sweep", ["--draws", "0"], "--draws", "a positive integer"),
    ("plot_training", ["runs/x", "--window", "0"], "--window", "a positive integer"),
    ("record_human", ["--steps", "0"], "--steps", "a positive integer"),
    ("record_human", ["--human", "ghost"], "--human", "invalid choice"),
    ("import_bvh", ["clip.bvh", "--time-scale", "0"], "--time-scale", "a positive finite number"),
    ("import_bvh", ["clip.bvh", "--joint", "LeftHand"], "--joint", "expected ROLE=NAME"),
    ("import_bvh", ["clip.bvh", "--task", "planar_reach"], "--task", "invalid choice"),
    ("red_team", ["--workers", "0"], "--workers", "a positive integer"),
    ("red_team", ["--tables", "summary"], "--tables", "needs --report"),
    ("demo", ["--report", "no/such.json"], "--report", "expected a saved --json file, got 'no/such.json': no such file"),
    ("bench_shield", ["--report", "README.md"], "--report", "'README.md' is not JSON"),
    ("reproduce_neutral_hold", ["--report", "docs/results/fig10.json", "missing.json"], "--report", "no such file"),
    ("red_team", ["--report", "docs/red_team/shield_permissive.json", "--tables", "nope"], "--tables",
     "invalid choice"),
    ("red_team", ["--human-model", "skeleton"], "--human-model", "invalid choice"),
    ("red_team", ["--human-model", "body", "--envs", "rsis/PlanarReach-v0"], "--envs",
     "rsis/PlanarReach-v0 cannot take --human-model body"),
    ("red_team", ["--body-stance", "0.2"], "--body-stance", "needs --human-model body"),
    ("red_team", ["--human-model", "body", "--body-stance", "-1"], "--body-stance", ""),
    ("demo", ["--human-model", "skeleton"], "--human-model", "invalid choice"),
    ("evaluate_rsis", ["--human-model", "skeleton"], "--human-model", "invalid choice"),
    ("train", ["--timesteps", "0"], "--timesteps", "a positive integer"),
    ("train", ["--gamma", "1.5"], "--gamma", "in (0, 1]"),
    ("train", ["--learning-rate", "0"], "--learning-rate", "a positive finite number"),
    ("train", ["--reward-offset=-inf"], "--reward-offset", "a finite number"),
    ("train", ["--checkpoint-freq", "-5"], "--checkpoint-freq", "a non-negative integer"),
    ("train_human", ["--eval-episodes", "0"], "--eval-episodes", "a positive integer"),
    ("train_human", ["--batch-size", "many"], "--batch-size", "a positive integer (≥ 1), got 'many'"),
]


@pytest.mark.parametrize(("name", "argv", "option", "message"), BAD, ids=[f"{b[0]}{b[1]}" for b in BAD])
def test_bad_arguments_exit_2_naming_the_option(name, argv, option, message, capsys, script):
    with pytest.raises(SystemExit) as exc:
        script(name).main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err or err.split("error: ")[-1].startswith(option), err
    assert message in err, err


def test_the_command_line_itself_exits_2():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "stress_shield.py"), "--episodes", "0"],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 2 and "argument --episodes: expected a positive integer (≥ 1), got 0" in proc.stderr


class _Parser(Exception):
    def __init__(self, parser):
        self.parser = parser


@pytest.mark.parametrize("name", SCRIPTS)
def test_every_option_has_help_and_the_defaults_are_shown(name, monkeypatch, capsys, script):
    def capture(self, args=None, namespace=None):
        raise _Parser(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    with pytest.raises(_Parser) as caught:
        script(name).main(["--help"])
    parser = caught.value.parser
    assert parser.formatter_class is HelpFormatter
    undocumented = [a.option_strings or a.dest for a in parser._actions if not (a.help or "").strip()]
    assert not undocumented, f"{name}: options without help: {undocumented}"
    text = parser.format_help()
    for action in parser._actions:
        shown = action.default not in (None, False, argparse.SUPPRESS) and "default" not in action.help
        if shown:
            assert f"(default: {action.default})" in " ".join(text.split()), (name, action.dest)


@pytest.mark.parametrize(("parse", "good", "bad"), [
    (positive_int, [("1", 1), ("250", 250)], ["0", "-1", "1.5", "x", ""]),
    (nonnegative_int, [("0", 0), ("7", 7)], ["-1", "2.0", "nan"]),
    (positive_float, [("0.05", 0.05), ("3", 3.0)], ["0", "-1e-3", "nan", "inf", "-inf", "x"]),
    (finite_float, [("-2.5", -2.5), ("0", 0.0)], ["nan", "inf", "x"]),
])
def test_argument_types(parse, good, bad):
    for text, value in good:
        assert parse(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError, match="expected"):
            parse(text)


class _Made(Exception):
    """Raised by the patched ``gym.make`` once it has recorded its keyword arguments."""


@pytest.fixture
def made(monkeypatch):
    """Patches ``gymnasium.make``: records the keyword arguments of the first env a script builds, then stops it."""
    import gymnasium as gym

    calls: list[tuple[str, dict]] = []

    def make(env_id, **kwargs):
        calls.append((env_id, kwargs))
        raise _Made

    monkeypatch.setattr(gym, "make", make)
    return calls


@pytest.mark.parametrize(("name", "argv"), [
    ("demo", ["--episodes", "1", "--no-video"]),
    ("evaluate_rsis", ["--episodes", "1"]),
])
def test_human_model_body_reaches_the_env(name, argv, made, tmp_path):
    module = script_module(name)
    with pytest.raises(_Made):
        module.main([*argv, "--human-model", "body", *(["--out", str(tmp_path)] if name == "demo" else [])])
    assert made[0][0] == "rsis/PickPlace-v0" and made[0][1]["human_model"] == "body"


def test_red_team_human_model_reaches_every_env_and_its_default_envs_are_3d(made):
    red_team = script_module("red_team")
    args = red_team.parse_args(["--human-model", "body", "--episodes", "2", "--policies", "zero",
                                "--adversaries", "lunge"])
    assert args.envs == ["rsis/NeutralHold-v0", "rsis/PickPlace-v0"]
    cells, _ = red_team.grid(args)
    specs = [s for c in cells for s in c["specs"]]
    assert specs and {s.human_model for s in specs} == {"body"}
    with pytest.raises(_Made):
        red_team.run_episode(specs[0])
    assert made[0][1]["human_model"] == "body"
    assert red_team.parse_args([]).human_model == "hands" and "rsis/PlanarReach-v0" in red_team.parse_args([]).envs


def script_module(name: str):
    import importlib

    return importlib.import_module(f"scripts.{name}")
