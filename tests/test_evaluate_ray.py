"""planners.grid and `scripts/evaluate.py --ray`: episodes as tasks of a local 2-worker Ray equal the local run's."""

from __future__ import annotations

import csv
import dataclasses
import json
import sys

import numpy as np
import pytest

# Not importorskip: CI installs the ray extra (Makefile), so a missing Ray is a failure of this module.
import ray

from planners import grid as grid_module

ENV = "rsis/PlanarReach-v0"
GRID = dict(policies=["random", "zero"], shields=["none", "ssa"], humans=["waypoints"], episodes=3, seed=5)
ENV_KWARGS = {"max_episode_steps": 60}
ARGS = ["--env", ENV, "--policies", "random,zero", "--shields", "none,ssa", "--humans", "waypoints",
        "--episodes", "3", "--seed", "5", "--max-episode-steps", "60", "--no-progress", "--no-plot"]


@pytest.fixture(scope="module")
def evaluate(script):
    return script("evaluate")


def _untimed(mapping, timing):
    return {k: v for k, v in mapping.items() if k not in timing}


def test_ray_tasks_give_the_local_episodes_and_rows():
    grid = (ENV, GRID["policies"], GRID["shields"], GRID["humans"], GRID["episodes"], GRID["seed"])
    local_rows, local_results = grid_module.evaluate(*grid, progress=False, env_kwargs=ENV_KWARGS)
    with grid_module.ray_session("local", 2):
        assert ray.cluster_resources()["CPU"] == 2
        ray_rows, ray_results = grid_module.evaluate(*grid, progress=False, env_kwargs=ENV_KWARGS,
                                                     runner=grid_module.run_ray)
    assert not ray.is_initialized()  # shut down on exit

    assert [(r["policy"], r["shield"], r["human"]) for r in ray_rows] == \
        [("random", "none", "waypoints"), ("random", "ssa", "waypoints"), ("zero", "none", "waypoints"),
         ("zero", "ssa", "waypoints")]
    timing = grid_module.TIMING_FIELDS
    for local_eps, ray_eps in zip(local_results, ray_results, strict=True):
        assert [e.seed for e in ray_eps] == [5, 6, 7]
        for a, b in zip(local_eps, ray_eps, strict=True):
            # Every field, the per-step distances included, but the wall-time one (NaN equals NaN here).
            np.testing.assert_equal(_untimed(dataclasses.asdict(b), timing), _untimed(dataclasses.asdict(a), timing))
    for a, b in zip(local_rows, ray_rows, strict=True):
        np.testing.assert_equal(_untimed(b, timing), _untimed(a, timing))
    # Not vacuous: the episodes ran to the step limit or success, unshielded contact happened, the shield acted.
    assert all(0 < e.steps <= 60 for eps in ray_results for e in eps)
    assert sum(r["contact_steps"] for r in ray_rows if r["shield"] == "none") > 0
    assert all(r["shield_activity"] > 0 for r in ray_rows if r["shield"] == "ssa")


def test_cli_ray_outputs_equal_the_local_ones_but_compute_time(evaluate, tmp_path, capsys):
    local = evaluate.main([*ARGS, "--out", str(tmp_path / "local")])
    local_out = capsys.readouterr().out
    remote = evaluate.main([*ARGS, "--out", str(tmp_path / "ray"), "--ray", "--ray-workers", "2"])
    ray_out = capsys.readouterr().out
    assert not ray.is_initialized()

    timing = grid_module.TIMING_FIELDS

    def untimed_summary(summary):
        return {**summary, "rows": [_untimed(r, timing) for r in summary["rows"]],
                "episode_results": [{**c, "episodes": [_untimed(e, timing) for e in c["episodes"]]}
                                    for c in summary["episode_results"]]}

    np.testing.assert_equal(untimed_summary(remote), untimed_summary(local))
    written = [json.loads((tmp_path / d / "summary.json").read_text()) for d in ("local", "ray")]
    assert untimed_summary(written[1]) == untimed_summary(written[0])
    tables = []
    for d in ("local", "ray"):
        with open(tmp_path / d / "table.csv") as f:
            tables.append([_untimed(row, timing) for row in csv.DictReader(f)])
    assert tables[1] == tables[0] and len(tables[0]) == 4
    # The printed table too, but for its last column (compute ms per step).
    assert [line.rsplit("|", 2)[0] for line in ray_out.splitlines() if line.startswith("|")] == \
        [line.rsplit("|", 2)[0] for line in local_out.splitlines() if line.startswith("|")]


def test_ray_arguments_and_a_missing_ray_are_reported(evaluate, tmp_path, monkeypatch, capsys):
    with pytest.raises(SystemExit):
        evaluate.main([*ARGS, "--out", str(tmp_path), "--ray-workers", "2"])  # --ray-workers without --ray
    assert "--ray-workers sizes a local Ray" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate.main([*ARGS, "--out", str(tmp_path), "--ray", "auto", "--ray-workers", "2"])
    capsys.readouterr()
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(SystemExit):
        evaluate.main([*ARGS, "--out", str(tmp_path), "--ray"])
    assert "pip install 'rsis-gym[ray]'" in capsys.readouterr().err
    with pytest.raises(ImportError, match=r"pip install 'rsis-gym\[ray\]'"):
        grid_module.import_ray()
