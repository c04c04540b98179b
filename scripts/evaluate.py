r"""Evaluate policies × shields × humans on an rsis env over seeded episodes; print and save a table.

The command line over :mod:`planners.grid` (the grid, its runners and the table).

Policies (``--policies``, comma-separated; :mod:`planners.policies`): ``rsis`` (the CFS + SSA parallel planner,
:class:`planners.RSISPolicy`, pick-and-place only), ``expert`` (the task's scripted reference:
:class:`planners.expert.PickPlaceExpert` on pick-and-place, :class:`planners.expert.NeutralPD` on
neutral hold), ``neutral-pd``, ``random``, ``zero``, ``sb3:PATH`` (a stable-baselines3 model
saved by ``scripts/train.py`` or any SB3 ``save``; PPO, SAC, TD3, A2C and DDPG are tried in turn),
or ``residual:BASE:PATH`` (an SB3 residual policy trained by ``scripts/train.py --residual BASE``:
the env is wrapped in :class:`planners.residual.ResidualAction` over the base policy ``BASE``,
outside the shield, so the shield filters base + residual). A residual's scale is
``--residual-scale`` if given, else the one recorded in the ``summary.json`` that ``train.py``
wrote beside the model (or one directory up, for checkpoints), else
:data:`planners.residual.DEFAULT_SCALE`.
Shields (``--shields``): any of ``none``, ``ssa`` (:class:`shields.SafeSetShield` with its
defaults) and ``ssa-predicted`` (the same over a constant-velocity predictor's uncertainty set;
:mod:`planners.shielding`). Humans (``--humans``): registered human agent names (``agents.HUMANS``).

Every configuration runs ``--episodes`` episodes with reset seeds ``--seed``, ``--seed`` + 1, …
(the same seeds for every configuration) through :func:`rsis_gym.evaluation.run_episode`; the
counts come from the step infos (:func:`rsis_gym.evaluation.summarize`): success rate, contact
steps and episodes with contact, steps inside ``d_min``, the minimum robot–hand distance, mean time
to success, the fraction of steps the shield changed the action, and policy + shield compute time
per step. Writes ``table.csv``, ``summary.json`` (rows and per-episode results) and
``min_distance.png`` (per-episode minimum distance of each configuration) to ``--out``.

Every episode is one unit of work, :func:`planners.grid.run_configured_episode`: it builds its own env, shield and
policy from an :class:`planners.grid.EpisodeConfig` (env id, policy spec, shield name, human name, seed, env
keyword arguments) and returns the :class:`rsis_gym.evaluation.EpisodeResult`. Locally the episodes
run one after another; with ``--ray [ADDRESS]`` each becomes a Ray task (``pip install
'rsis-gym[ray]'``), on a local Ray of ``--ray-workers`` CPUs (default: all) when no address is
given, else on the cluster at ``ADDRESS`` (``auto``, ``HEAD:6379``, or ``ray://HEAD:10001`` through
Ray Client; every node needs rsis-gym installed and any ``sb3:`` / ``residual:`` model file at the same path). The
results are aggregated the same way, so table, CSV and JSON equal the local run's for the same
seeds but for the compute-time fields (:data:`planners.grid.TIMING_FIELDS`). ``--max-episode-steps`` caps the
episodes (``gym.make``'s ``max_episode_steps``).

Usage::

    python scripts/evaluate.py --env rsis/PickPlace-v0 --policies expert,zero --shields none,ssa \
        --humans waypoints,approach --episodes 20 --seed 0 --json results/eval.json
    python scripts/evaluate.py --env rsis/PlanarReach-v0 --policies sb3:runs/ppo/model.zip,random \
        --shields ssa,none --episodes 50
    python scripts/evaluate.py --env rsis/PickPlace-v0 --policies expert,residual:expert:runs/res/model.zip \
        --shields ssa --episodes 50 --seed 1000
    python scripts/evaluate.py --env rsis/PickPlace-v0 --policies expert --shields none,ssa --episodes 100 \
        --ray                    # a local Ray on all cores; --ray auto (or an address) for a cluster
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import rsis_gym  # noqa: F401  (registers the envs)
from planners.grid import (  # noqa: F401 - the library the CLI runs; tests reach it through the script too
    COLUMNS,
    TIMING_FIELDS,
    EpisodeConfig,
    evaluate,
    format_table,
    import_ray,
    ray_session,
    resolve_residual_scale,
    run_ray,
)
from planners.policies import PolicySpecError, check_spec, policy_names
from planners.residual import DEFAULT_SCALE
from planners.shielding import SHIELDS
from rsis_gym.cli import HelpFormatter, nonnegative_int, positive_float, positive_int


def _short(spec: str) -> str:
    """A policy label for plots: ``sb3:<run dir>/<file>`` (or ``residual:BASE:…``) shortened to the last two parts."""
    if spec.startswith("residual:"):
        prefix, path = spec[: spec.index(":", 9) + 1], spec[spec.index(":", 9) + 1:]
    elif spec.startswith("sb3:"):
        prefix, path = "sb3:", spec[4:]
    else:
        return spec
    return f"{prefix}{Path(path).parent.name}/{Path(path).stem}"


def plot_min_distance(rows, results, d_min: float, path: Path) -> None:
    """Box + strip plot of the per-episode minimum distance of every configuration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = [[r.min_distance for r in eps] for eps in results]
    labels = [f"{_short(r['policy'])}\n{r['shield']}\n{r['human']}" for r in rows]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.3 * len(rows) + 1.5), 4.0))
    ax.boxplot(data, showfliers=False)
    rng = np.random.default_rng(0)
    for i, values in enumerate(data, start=1):
        ax.plot(i + rng.uniform(-0.15, 0.15, len(values)), values, ".", alpha=0.6)
    ax.set_xticks(range(1, len(rows) + 1), labels, fontsize=8)
    ax.axhline(d_min, color="tab:red", ls="--", lw=1, label=f"d_min = {d_min} m")
    ax.axhline(0.0, color="k", lw=0.8, label="contact")
    ax.set_ylabel("episode minimum robot–hand distance [m]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _json_safe(value):
    """``value`` with non-finite floats (no success → no time to success) as ``None``, for strict JSON."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _list(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--env", default="rsis/PickPlace-v0", help="a registered rsis robot env id")
    ap.add_argument("--policies", default="expert",
                    help=f"comma-separated, from {policy_names()} (load only SB3 model files you trust: they can "
                         "run code)")
    ap.add_argument("--shields", default="none,ssa", help=f"comma-separated, from {SHIELDS}")
    ap.add_argument("--humans", default="waypoints", help="comma-separated human agent names")
    ap.add_argument("--episodes", type=positive_int, default=20, help="episodes per configuration")
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="first reset seed (episodes use seed, seed+1, …)")
    ap.add_argument("--out", type=Path, default=Path("results") / "evaluate", help="output directory")
    ap.add_argument("--json", type=Path, default=None, help="also write the summary here")
    ap.add_argument("--no-plot", action="store_true", help="write no PNG")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--max-episode-steps", type=positive_int, default=None,
                    help="episode step limit (default: the env's)")
    ap.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (SB3 policies, local runs)")
    ap.add_argument("--residual-scale", type=positive_float, default=None,
                    help="scale of residual:BASE:PATH policies (default: as recorded by train.py, else "
                         f"{DEFAULT_SCALE})")
    ap.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                    help="run the episodes as Ray tasks: on a local Ray without ADDRESS, else on that cluster")
    ap.add_argument("--ray-workers", type=positive_int, default=None,
                    help="CPUs of the local Ray (default: os.cpu_count())")
    return ap


def main(argv=None) -> dict:
    """Run the grid, print the table, write CSV / JSON / PNG; returns the summary."""
    ap = build_parser()
    args = ap.parse_args(argv)
    policies, shields, humans = _list(args.policies), _list(args.shields), _list(args.humans)
    if args.env not in gym.registry:
        ap.error(f"unknown env id {args.env!r}; rsis envs: {sorted(k for k in gym.registry if k.startswith('rsis/'))}")
    for s in shields:
        if s not in SHIELDS:
            ap.error(f"--shields entries must be in {SHIELDS}, got {s!r}")
    for p in policies:
        try:
            check_spec(p)
        except PolicySpecError as exc:
            ap.error(f"--policies: {exc}")
    if args.ray_workers is not None and args.ray != "local":
        ap.error("--ray-workers sizes a local Ray: it needs --ray without an address")
    if args.ray is not None:
        try:
            import_ray()
        except ImportError as exc:
            ap.error(str(exc))
    if any(p.startswith(("sb3:", "residual:")) for p in policies):
        import torch

        torch.set_num_threads(args.threads)

    env_kwargs = {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}
    run = (policies, shields, humans, args.episodes, args.seed, not args.no_progress, env_kwargs)
    if args.ray is None:
        rows, results = evaluate(args.env, *run, residual_scale=args.residual_scale)
    else:
        with ray_session(args.ray, args.ray_workers):
            rows, results = evaluate(args.env, *run, runner=run_ray, residual_scale=args.residual_scale)
    probe: Any = gym.make(args.env).unwrapped
    d_min = float(probe.d_min)
    print(f"{args.env}: {args.episodes} episodes per configuration, seeds {args.seed}…{args.seed + args.episodes - 1}, "
          f"d_min = {d_min} m")
    print(format_table(rows))

    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = {
        "env": args.env, "episodes": args.episodes, "seed": args.seed, "d_min": d_min, "rows": rows,
        "residual_scales": {p: resolve_residual_scale(p, args.residual_scale) for p in policies
                            if p.startswith("residual:")},
        "episode_results": [{"policy": r["policy"], "shield": r["shield"], "human": r["human"],
                             "episodes": [e.summary() for e in eps]} for r, eps in zip(rows, results, strict=True)],
    }
    text = json.dumps(_json_safe(summary), indent=2, allow_nan=False)
    (args.out / "summary.json").write_text(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text)
    if not args.no_plot:
        plot_min_distance(rows, results, d_min, args.out / "min_distance.png")
    print(f"wrote {args.out / 'table.csv'}, {args.out / 'summary.json'}"
          + ("" if args.no_plot else f", {args.out / 'min_distance.png'}"))
    return summary


if __name__ == "__main__":
    main()
