r"""The safe-RL comparison table (docs/rl.md): PPO, PPO-Lagrangian, each with and without the shield.

One record per trained policy, kept in a JSON list (``docs/results/rl/safe_rl.json``): what
``scripts/train.py`` counted while it learned (its ``summary.json`` and ``episodes.csv``) and
what ``scripts/evaluate.py`` measured afterwards (its ``summary.json``), with the two commands.

Usage::

    python scripts/rl_table.py docs/results/rl/safe_rl.json              # print the markdown table
    python scripts/rl_table.py docs/results/rl/safe_rl.json --add RUN EVAL "TRAIN CMD" "EVAL CMD"

``--add`` builds the record of the run directory ``RUN`` and the evaluation directory ``EVAL``
and adds it to the file (replacing a record of the same env, algorithm, shield and seed).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

from rsis_gym.cli import HelpFormatter

#: Training episodes at the end of a run over which its final success rate is taken.
FINAL_EPISODES = 50
KINDS = ("moving", "pushed", "standstill")
ALGO_NAMES = {"ppo": "PPO", "ppo-lag": "PPO-Lagrangian", "sac": "SAC"}


def record(run: Path, evaluation: Path, train_command: str, eval_command: str) -> dict:
    """The table's record of one training run directory and its evaluation directory."""
    summary = json.loads((run / "summary.json").read_text())
    with open(run / "episodes.csv") as f:
        episodes = list(csv.DictReader(f))
    evaluated = json.loads((evaluation / "summary.json").read_text())
    rows = evaluated["rows"]
    if len(rows) != 1:
        raise ValueError(f"{evaluation}: expected the evaluation of one policy under one shield, got {len(rows)} rows")
    row = rows[0]
    final = episodes[-FINAL_EPISODES:]
    counts = summary["training"]
    lag = summary.get("lagrangian")
    return {
        "env": summary["env"], "algo": summary["algo"], "shield": summary["shield"],
        "residual": summary["residual"], "seed": summary["seed"], "timesteps": summary["timesteps"],
        "n_envs": summary["n_envs"], "cost_limit": None if lag is None else lag["cost_limit"],
        "lagrangian_lr": None if lag is None else lag["lr"],
        "final_lambda": None if lag is None else lag["final_lambda"],
        "wall_time_s": summary["train_time_s"],
        "training": {
            "episodes": counts["episodes"], "contact_steps": counts["contact_steps"],
            "contact_episodes": counts["contact_episodes"], "contact_onsets": counts["contact_onsets"],
            **{f"onsets_{k}": counts[f"onsets_{k}"] for k in KINDS},
            "success_rate": counts["success_rate"],
            "final_success_rate": sum(e["success"] == "True" for e in final) / max(len(final), 1),
            "final_episodes": len(final),
        },
        "evaluation": {
            "shield": row["shield"], "episodes": row["episodes"], "seed": evaluated["seed"],
            "success_rate": row["success_rate"], "contact_steps": row["contact_steps"],
            "episodes_with_contact": row["episodes_with_contact"],
            **{f"onsets_{k}": row[f"contact_onsets_{k}"] for k in KINDS},
            "min_distance": row["min_distance"], "mean_time_to_success": row["mean_time_to_success"],
        },
        "commands": {"train": train_command, "evaluate": eval_command},
    }


def _kinds(counts: dict) -> str:
    """``moving / pushed / standstill``, or ``–`` where they were not classified."""
    values = [counts[f"onsets_{k}"] for k in KINDS]
    return "–" if any(v is None for v in values) else " / ".join(str(v) for v in values)


def _steps(n: int) -> str:
    return f"{n / 1000:.0f}k" if n >= 1000 else str(n)


def _number(value, digits: int) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def safe_rl_table(records: list[dict]) -> str:
    """The markdown table of ``records`` (:func:`record`), in their order."""
    head = ("| env | algorithm | shield | seed | steps | wall time [s] | training: episodes | contact onsets moving / "
            "pushed / standstill | contact steps | final success | final λ | evaluation: success | contact onsets "
            "moving / pushed / standstill | contact steps | min distance [m] | time to success [s] |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in records:
        t, e = r["training"], r["evaluation"]
        algo = ALGO_NAMES.get(r["algo"], r["algo"])
        if r["cost_limit"] is not None:
            algo += f" (d = {r['cost_limit']:g})"
        env = r["env"].split("/")[-1] + (" (residual)" if r["residual"] else "")
        cells = [env, algo, r["shield"], r["seed"], _steps(r["timesteps"]), f"{r['wall_time_s']:.0f}",
                 t["episodes"], _kinds(t), t["contact_steps"], f"{t['final_success_rate']:.2f}",
                 _number(r["final_lambda"], 2), f"{e['success_rate']:.2f}", _kinds(e), e["contact_steps"],
                 _number(e["min_distance"], 3), _number(e["mean_time_to_success"], 1)]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def render(path: Path) -> str:
    """The markdown table of the records in the JSON file ``path``."""
    return safe_rl_table(json.loads(Path(path).read_text()))


def _key(r: dict) -> tuple:
    return r["env"], r["algo"], r["shield"], r["seed"]


def add(path: Path, new: dict) -> list[dict]:
    """Add ``new`` to the records in ``path``, replacing one with the same env, algorithm, shield and seed."""
    records = json.loads(path.read_text()) if path.exists() else []
    records = [r for r in records if _key(r) != _key(new)] + [new]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(records, indent=2, allow_nan=False) + "\n")
    return records


def main(argv=None) -> str:
    """Print the table of the JSON file (after ``--add``-ing a record to it); returns the table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("json", type=Path, help="the records, a JSON list (docs/results/rl/safe_rl.json)")
    ap.add_argument("--add", nargs=4, metavar=("RUN", "EVAL", "TRAIN_CMD", "EVAL_CMD"), default=None,
                    help="add the record of a train.py run directory and its evaluate.py directory")
    args = ap.parse_args(argv)
    if args.add is not None:
        run, evaluation, train_command, eval_command = args.add
        add(args.json, record(Path(run), Path(evaluation), train_command, eval_command))
    elif not args.json.is_file():
        ap.error(f"no records file {args.json}")
    table = render(args.json)
    print(table, end="")
    return table


if __name__ == "__main__":
    main()
