r"""Plot learning curves of ``scripts/train.py`` runs: success rate, episode return and cumulative contacts vs steps.

Reads each run directory's ``episodes.csv`` (one row per training episode, with the global step at
its end; written by ``train.py``) and ``summary.json`` (for the label: algorithm, shield,
residual). Runs from before ``episodes.csv`` existed fall back to SB3's ``monitor/*.monitor.csv``
(episodes ordered by wall time, steps summed from their lengths; no contact counts there).

Three panels, one line per run: the success rate and the mean return over a sliding window of
``--window`` episodes, and the cumulative robot–human contact steps (symlog axis: shielded runs
have few, unshielded many). Headless (Agg backend); writes ``--out`` (PNG) and prints a summary.

Usage::

    python scripts/plot_training.py runs/ppo_ssa runs/ppo_none --out runs/learning_curves.png
    python scripts/plot_training.py runs/a runs/b --labels "PPO + SSA,PPO" --window 200
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from rsis_gym.cli import HelpFormatter, positive_int


def load_run(run: Path) -> dict:
    """The episodes of one run as arrays: ``step``, ``return``, ``success``, ``contact_steps`` (or ``None``)."""
    episodes = run / "episodes.csv"
    if episodes.is_file():
        with open(episodes) as f:
            rows = list(csv.DictReader(f))
        return {
            "step": np.array([int(r["step"]) for r in rows]),
            "return": np.array([float(r["return"]) for r in rows]),
            "success": np.array([r["success"] == "True" for r in rows]),
            "contact_steps": np.array([int(r["contact_steps"]) for r in rows]),
        }
    monitors = sorted((run / "monitor").glob("*.monitor.csv"))
    if not monitors:
        raise FileNotFoundError(f"{run} has neither episodes.csv nor monitor/*.monitor.csv")
    rows = []
    for path in monitors:
        with open(path) as f:
            f.readline()  # the Monitor's JSON header
            rows += list(csv.DictReader(f))
    rows.sort(key=lambda r: float(r["t"]))
    return {
        "step": np.cumsum([int(r["l"]) for r in rows]),
        "return": np.array([float(r["r"]) for r in rows]),
        "success": np.array([r.get("is_success") == "True" for r in rows]),
        "contact_steps": None,
    }


def label_of(run: Path) -> str:
    """``PPO, shield ssa, seed 0`` (+ ``residual expert ×0.3``) from ``summary.json``, else the directory name."""
    path = run / "summary.json"
    if not path.is_file():
        return run.name
    s = json.loads(path.read_text())
    label = f"{s['algo'].upper()}, shield {s['shield']}"
    if "seed" in s:
        label += f", seed {s['seed']}"
    if s.get("residual"):
        label += f", residual {s['residual']['base']} ×{s['residual']['scale']:g}"
    return label


def rolling(values: np.ndarray, window: int) -> np.ndarray:
    """Mean over the last ``window`` values (fewer at the start)."""
    c = np.concatenate([[0.0], np.cumsum(values, dtype=float)])
    end = np.arange(1, len(values) + 1)
    start = np.maximum(end - window, 0)
    return (c[end] - c[start]) / (end - start)


def plot(runs: list[Path], labels: list[str], out: Path, window: int) -> list[dict]:
    """Draw the three panels for ``runs``; returns one summary dict per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    summaries = []
    for run, label in zip(runs, labels, strict=True):
        data = load_run(run)
        steps = data["step"]
        axes[0].plot(steps, rolling(data["success"], window), label=label)
        axes[1].plot(steps, rolling(data["return"], window), label=label)
        row = {"run": str(run), "label": label, "episodes": len(steps), "steps": int(steps[-1]) if len(steps) else 0,
               "final_success": float(np.mean(data["success"][-window:])) if len(steps) else float("nan")}
        if data["contact_steps"] is not None:
            axes[2].plot(steps, np.cumsum(data["contact_steps"]), label=label)
            row["contact_steps"] = int(data["contact_steps"].sum())
            row["contact_episodes"] = int((data["contact_steps"] > 0).sum())
        summaries.append(row)
    axes[0].set_ylabel(f"success rate (last {window} episodes)")
    axes[0].set_ylim(-0.02, 1.02)
    axes[1].set_ylabel(f"episode return (mean of last {window})")
    axes[2].set_ylabel("cumulative contact steps")
    axes[2].set_yscale("symlog", linthresh=10)
    most = max((s.get("contact_steps", 0) for s in summaries), default=0)
    axes[2].set_ylim(0, max(10.0, 2.0 * most))  # an all-zero run stays readable
    if not axes[2].lines:
        axes[2].text(0.5, 0.5, "no contact counts\n(runs without episodes.csv)", ha="center", va="center",
                     transform=axes[2].transAxes)
    for ax in axes:
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    fig.suptitle("training: " + ", ".join(sorted({json.loads((r / "summary.json").read_text())["env"]
                                                   for r in runs if (r / "summary.json").is_file()})))
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return summaries


def main(argv=None) -> list[dict]:
    """Parse the command line, plot, print one line per run."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="run directories written by scripts/train.py")
    ap.add_argument("--labels", default=None, help="comma-separated legend labels (default: from summary.json)")
    ap.add_argument("--window", type=positive_int, default=100, help="sliding window in episodes")
    ap.add_argument("--out", type=Path, default=Path("runs") / "learning_curves.png", help="PNG to write")
    args = ap.parse_args(argv)
    labels = [s.strip() for s in args.labels.split(",")] if args.labels else [label_of(r) for r in args.runs]
    if len(labels) != len(args.runs):
        ap.error(f"{len(args.runs)} runs but {len(labels)} labels")
    if args.window <= 0:
        ap.error(f"--window must be positive, got {args.window}")
    for run in args.runs:
        if not run.is_dir():
            ap.error(f"no run directory {run}")
    summaries = plot(args.runs, labels, args.out, args.window)
    for s in summaries:
        contacts = (f", {s['contact_steps']} contact steps in {s['contact_episodes']} episodes"
                    if "contact_steps" in s else "")
        print(f"{s['label']}: {s['episodes']} episodes, {s['steps']} steps, success {s['final_success']:.2f} "
              f"over the last {args.window}{contacts}")
    print(f"wrote {args.out}")
    return summaries


if __name__ == "__main__":
    main()
