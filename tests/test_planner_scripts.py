"""The planner scripts run end to end and write their headline numbers (tiny settings)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(script, *args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / script), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=300, check=True)


def test_bench_planners_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    proc = run("bench_planners.py", "--seed", "1", "--trials", "1", "--horizons", "4", "--json", str(out))
    assert "speed-up of CFS" in proc.stdout
    data = json.loads(out.read_text())
    cfs = data["results"]["4"]["cfs"]
    assert {"time_median_s", "iterations_median", "cost_median", "max_violation", "convexify_median_s",
            "qp_median_s"} <= set(cfs)
    assert set(data["results"]["4"]) == {"cfs", "slsqp", "ipopt", "ipopt-h"}
    assert data["results"]["4"]["slsqp"]["cost_gap_to_cfs_max"] < 0.05


def test_evaluate_rsis_writes_json(tmp_path):
    out = tmp_path / "rsis.json"
    run("evaluate_rsis.py", "--episodes", "1", "--no-shield", "--json", str(out))
    data = json.loads(out.read_text())
    assert data["summary"]["episodes"] == 1
    assert {"success_rate", "task_time_mean_s", "contact_steps", "shield_active_fraction"} <= set(data["summary"])


def test_evaluate_rsis_compare_writes_the_efficiency_table(tmp_path):
    out = tmp_path / "rsis.json"
    proc = run("evaluate_rsis.py", "--compare", "--humans", "waypoints", "--episodes", "1", "--json", str(out))
    assert "| waypoints | none |" in proc.stdout and "| waypoints | ssa |" in proc.stdout
    data = json.loads(out.read_text())
    runs = {(r["human"], r["shield"]): r["summary"] for r in data["runs"]}
    assert set(runs) == {("waypoints", "none"), ("waypoints", "ssa")}
    for summary in runs.values():
        assert summary["contact_onsets_moving"] == 0 and summary["episodes"] == 1


def test_evaluate_rsis_refuses_bad_arguments():
    for args in (["--episodes", "0"], ["--shield-param", "k_phi"], ["--shield-param", "nope=1"], ["--human", "nobody"]):
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "evaluate_rsis.py"), *args], capture_output=True,
                              text=True, cwd=ROOT, timeout=120)
        assert proc.returncode == 2 and args[0] in proc.stderr + proc.stdout, (args, proc.stderr)


def test_demo_refuses_bad_arguments():
    for args in (["--episodes", "0"], ["--human", "nobody"], ["--policy", "ppo"]):
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "demo.py"), *args], capture_output=True,
                              text=True, cwd=ROOT, timeout=120)
        assert proc.returncode == 2 and args[0] in proc.stderr, (args, proc.stderr)


def test_scripts_have_help():
    for script in ("bench_planners.py", "evaluate_rsis.py"):
        assert "--json" in run(script, "--help").stdout
