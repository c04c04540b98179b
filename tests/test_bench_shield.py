"""scripts/bench_shield.py runs end to end, and its SLSQP baseline solves what the shield solves."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import bench_shield  # noqa: E402


def test_bench_shield_writes_its_numbers(tmp_path):
    out = tmp_path / "bench.json"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_shield.py"), "--steps", "60", "--env-steps", "20",
                    "--json", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=300, check=True)
    data = json.loads(out.read_text())
    assert {"build_U_S", "solve_shield", "build_plus_solve", "solve_slsqp", "slsqp_over_shield_median",
            "slsqp_over_shield_median_fallback", "env_shielded_over_unshielded"} <= set(data)
    assert data["solved_fraction"] + data["fallback_fraction"] + data["ssa_inactive_fraction"] == pytest.approx(1.0)
    assert data["max_solution_difference_vs_slsqp"] < 1e-4  # both solve eq. (14) to the same input


def test_slsqp_fallback_baseline_minimises_the_violation_inside_the_box():
    """One row that no input in the box satisfies: the slack QP's u pushes that row as far as the box allows."""
    G, h = np.array([[1.0, 2.0]]), np.array([-10.0])
    lo, hi = -np.ones(2), np.ones(2)
    res = bench_shield._slsqp_fallback(np.zeros(2), G, h, lo, hi)
    assert res.success, res.message
    # SLSQP on the scaled slacks (t = √w s, w = 1e9) stops within ~1e-4 of the box corner.
    np.testing.assert_allclose(res.x[:2], [-1.0, -1.0], atol=2e-4)
    assert abs(bench_shield._violation(G, h, res.x[:2]) - 49.0) < 5e-3  # (G u − h)² = (−3 + 10)²
