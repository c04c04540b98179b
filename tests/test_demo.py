"""scripts/demo.py compiles every kernel in its warm-up, before the clock of any episode starts."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Counts numba's compilations before, during and after the demo's warm-up.
COUNT = """
import json, sys
from numba.core import event
import scripts.demo as demo

phase, counts = ["import"], {"import": 0, "warm-up": 0, "episodes": 0}

class Count(event.Listener):
    def on_start(self, ev):
        counts[phase[0]] += 1

    def on_end(self, ev):
        pass

event.register("numba:compile", Count())
warm_up = demo.warm_up

def timed(args):
    phase[0] = "warm-up"
    seconds = warm_up(args)
    phase[0] = "episodes"
    return seconds

demo.warm_up = timed
demo.main(["--episodes", "1", "--no-video", "--out", sys.argv[1]])
print(json.dumps(counts))
"""


@pytest.mark.slow
def test_no_kernel_compiles_after_the_warm_up_on_a_fresh_cache(tmp_path):
    """~3 min: a first compile of every kernel (a fresh NUMBA_CACHE_DIR), then one episode per mode."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", COUNT, str(tmp_path / "out")], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    counts = json.loads(proc.stdout.strip().splitlines()[-1])
    assert counts["warm-up"] > 0 and counts["episodes"] == 0, counts
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["time_to_first_step"] > 0 and summary["ssa"]["episodes"] == 1
