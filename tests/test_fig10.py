"""Paper Fig. 10 (Section VII-A) with the default shield: off while the hand is away, on only while it is near, back
at neutral within 2 s of the hand leaving, never inside d_min (``scripts/reproduce_neutral_hold.py``)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_default_shield_reproduces_fig10(tmp_path):
    out = tmp_path / "fig10.json"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_neutral_hold.py"), "--no-paper", "--out",
                    str(tmp_path), "--json", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=600,
                   check=True)
    data = json.loads(out.read_text())
    assert data["unshielded"]["steps_inside_d_min"] > 30 and data["unshielded"]["contact_steps"] > 0  # a real reach
    ssa = data["ssa"]
    checks = ssa["fig10"]
    assert checks["off_while_far"] and checks["on_only_near"]
    assert checks["first_active_s"] >= data["delay"]  # not before the hand moves
    assert checks["return_time_s"] is not None and checks["return_time_s"] <= 2.0
    assert ssa["steps_inside_d_min"] == 0 and ssa["contact_steps"] == 0
    assert (tmp_path / "neutral_hold.png").stat().st_size > 10_000


def test_bad_arguments_are_argparse_errors():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_neutral_hold.py"), "--steps", "0"],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 2 and "--steps" in proc.stderr
