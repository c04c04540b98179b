"""Import cost of each package: wall time in a fresh interpreter and what the import pulls in.

For ``rsis_gym``, ``shields``, ``planners`` and ``agents``, ``--repeats`` fresh interpreters each
import the package alone; the median wall time is reported with the modules it loaded from
Gymnasium, PettingZoo and MuJoCo (the layering of docs/design.md: ``import shields`` loads neither
Gymnasium nor PettingZoo).

    python scripts/bench_import.py --json docs/results/bench_import.json
    python scripts/bench_import.py --report docs/results/bench_import.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from rsis_gym.cli import HelpFormatter, add_report_option, positive_int

PACKAGES = ("rsis_gym", "shields", "planners", "agents")
#: Third-party packages whose modules are counted.
WATCHED = ("gymnasium", "pettingzoo", "mujoco")
PROBE = """
import sys, time
t0 = time.perf_counter()
import {package}
dt = time.perf_counter() - t0
tops = [m.split(".")[0] for m in sys.modules]
print(dt, *(sum(t == w for t in tops) for w in {watched!r}))
"""


def measure(package: str, repeats: int) -> dict:
    """Median import time [s] of ``package`` in fresh interpreters, and the watched modules it loads."""
    times, counts = [], None
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", PROBE.format(package=package, watched=WATCHED)],
                             capture_output=True, text=True, check=True).stdout.split()
        times.append(float(out[0]))
        counts = dict(zip(WATCHED, map(int, out[1:]), strict=True))
    return {"import_s": statistics.median(times), "modules": counts}


def report(doc: dict) -> str:
    """The Markdown table of a saved ``--json`` result (docs/benchmarks.md)."""
    rows = ["| `import …` | median [s] | " + " | ".join(f"{w} modules" for w in WATCHED) + " |",
            "|---|---|" + "---|" * len(WATCHED)]
    for package, r in doc["packages"].items():
        rows.append(f"| `{package}` | {r['import_s']:.2f} | " + " | ".join(str(r["modules"][w]) for w in WATCHED)
                    + " |")
    rows += ["", f"Median of {doc['repeats']} fresh interpreters each."]
    return "\n".join(rows)


def main(argv=None) -> int:
    """Measure (or print a saved ``--json`` result with ``--report``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("--repeats", type=positive_int, default=5, help="fresh interpreters per package")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers here")
    add_report_option(ap)
    args = ap.parse_args(argv)
    if args.report is not None:
        print(report(args.report))
        return 0
    doc = {"repeats": args.repeats, "packages": {p: measure(p, args.repeats) for p in PACKAGES}}
    print(report(doc))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
