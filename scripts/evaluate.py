r"""Evaluate policies × shields × humans on an rsis env over seeded episodes; print and save a table.

Policies (``--policies``, comma-separated): ``rsis`` (the CFS + SSA parallel planner,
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

Every episode is one unit of work, :func:`run_configured_episode`: it builds its own env, shield and
policy from an :class:`EpisodeConfig` (env id, policy spec, shield name, human name, seed, env
keyword arguments) and returns the :class:`rsis_gym.evaluation.EpisodeResult`. Locally the episodes
run one after another; with ``--ray [ADDRESS]`` each becomes a Ray task (``pip install
'rsis-gym[ray]'``), on a local Ray of ``--ray-workers`` CPUs (default: all) when no address is
given, else on the cluster at ``ADDRESS`` (``auto``, ``HEAD:6379``, or ``ray://HEAD:10001`` through
Ray Client; every node needs rsis-gym installed and any ``sb3:`` / ``residual:`` model file at the same path). The
results are aggregated the same way, so table, CSV and JSON equal the local run's for the same
seeds but for the compute-time fields (:data:`TIMING_FIELDS`). ``--max-episode-steps`` caps the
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
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import rsis_gym  # noqa: F401  (registers the envs)
from agents.learned import warn_model_trust
from planners.residual import BASES, DEFAULT_SCALE, ResidualAction, make_base_policy
from planners.shielding import SHIELDS, shield_env, travel_bound
from rsis_gym.cli import HelpFormatter, nonnegative_int, positive_float, positive_int
from rsis_gym.evaluation import EpisodeResult, RandomPolicy, run_episode, summarize
from rsis_gym.local_ray import init_local_ray

POLICIES = ("rsis", "expert", "neutral-pd", "random", "zero", "sb3:PATH", "residual:BASE:PATH")
SB3_ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG")
#: Fields that measure wall time, so differ between runs (local or Ray) of the same seeds.
TIMING_FIELDS = ("compute_time", "compute_ms_per_step")
RAY_MISSING = "--ray needs Ray, an optional extra: pip install 'rsis-gym[ray]'"
#: Table columns: (key in the row, header, format).
COLUMNS = (
    ("policy", "policy", "{}"),
    ("shield", "shield", "{}"),
    ("human", "human", "{}"),
    ("episodes", "episodes", "{}"),
    ("success_rate", "success", "{:.2f}"),
    ("contact_steps", "contact steps", "{}"),
    ("episodes_with_contact", "episodes w/ contact", "{}"),
    ("violation_steps", "steps < d_min", "{}"),
    ("min_distance", "min distance [m]", "{:+.3f}"),
    ("mean_time_to_success", "time to success [s]", "{:.2f}"),
    ("shield_activity", "shield active", "{:.2f}"),
    ("compute_ms_per_step", "compute [ms/step]", "{:.2f}"),
)


class PolicySpecError(ValueError):
    """A ``--policies`` entry that names no policy, or one that does not fit the env."""


def load_sb3(path: str | Path):
    """Load an SB3 model from ``path``, trying the algorithms of :data:`SB3_ALGOS` in turn.

    Only load model files you trust: SB3 zips are unpickled and can execute code (warned once).
    """
    import stable_baselines3

    path = Path(path)
    if not path.is_file() and path.with_suffix(".zip").is_file():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"no saved SB3 model at {path}")
    warn_model_trust(path)
    errors = []
    for name in SB3_ALGOS:
        try:
            return getattr(stable_baselines3, name).load(str(path), device="cpu")
        except Exception as exc:  # noqa: BLE001 - the next algorithm may fit
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    raise PolicySpecError(f"{path} loads as none of {SB3_ALGOS}:\n  " + "\n  ".join(errors))


def parse_residual(spec: str) -> tuple[str, str]:
    """``(base, path)`` of a ``residual:BASE:PATH`` policy spec."""
    _, _, rest = spec.partition(":")
    base, sep, path = rest.partition(":")
    if not sep or not path:
        raise PolicySpecError(f"a residual policy is residual:BASE:PATH, got {spec!r}")
    if base not in BASES:
        raise PolicySpecError(f"unknown residual base {base!r} in {spec!r}; expected one of {BASES}")
    return base, path


def trained_residual(path: str | Path) -> dict | None:
    """The ``residual`` entry (``base``, ``scale``) of the ``summary.json`` beside the model (or one up), if any."""
    model = Path(path)
    for folder in (model.parent, model.parent.parent):
        summary = folder / "summary.json"
        if summary.is_file():
            try:
                recorded = json.loads(summary.read_text()).get("residual")
            except (OSError, ValueError):
                return None
            return recorded if isinstance(recorded, dict) else None
    return None


def resolve_residual_scale(spec: str, scale: float | None = None) -> float:
    """The scale to evaluate the residual ``spec`` with: ``scale`` if given, else as trained, else the default."""
    if scale is not None:
        return float(scale)
    _, path = parse_residual(spec)
    recorded = trained_residual(path)
    return float(recorded["scale"]) if recorded and "scale" in recorded else DEFAULT_SCALE


def _sb3_policy(path: str, env: gym.Env, models: dict | None, task: str):
    models = {} if models is None else models
    if path not in models:
        models[path] = load_sb3(path)
    model = models[path]
    if model.observation_space.shape != env.observation_space.shape or \
            model.action_space.shape != env.action_space.shape:
        raise PolicySpecError(
            f"{path} observes {model.observation_space.shape} and acts {model.action_space.shape}; the env "
            f"observes {env.observation_space.shape} and acts {env.action_space.shape} (task {task!r})"
        )
    return model


def make_policy(spec: str, env: gym.Env, models: dict | None = None):
    """The policy named by ``spec`` (see :data:`POLICIES`) bound to ``env``; SB3 models cached in ``models``.

    A ``residual:BASE:PATH`` spec needs ``env`` to be a :class:`planners.residual.ResidualAction`
    over ``BASE`` (:func:`make_env` with ``residual=BASE``); the policy is the SB3 model.
    """
    from planners.expert import NeutralPD

    base: Any = env.unwrapped
    task = base.core.task_name
    if spec.startswith("sb3:"):
        return _sb3_policy(spec[4:], env, models, task)
    if spec.startswith("residual:"):
        residual, path = parse_residual(spec)
        if not isinstance(env, ResidualAction) or env.base_name != residual:
            raise PolicySpecError(f"{spec!r} needs the env wrapped in ResidualAction over {residual!r} "
                                  f"(make_env(..., residual={residual!r}))")
        return _sb3_policy(path, env, models, task)
    if spec in ("rsis", "expert", "zero"):  # the residual wrapper's base policies, built alike
        try:
            return make_base_policy(spec, env)
        except ValueError as err:
            raise PolicySpecError(f"no {spec} policy for task {task!r}: {err}") from err
    if spec == "neutral-pd":
        return NeutralPD(env)
    if spec == "random":
        return RandomPolicy(env)
    raise PolicySpecError(f"unknown policy {spec!r}; expected one of {POLICIES}")


def make_env(env_id: str, shield: str, human: str, residual: str | None = None, residual_scale: float = DEFAULT_SCALE,
             **env_kwargs) -> gym.Env:
    """``gym.make(env_id, human=human, **env_kwargs)`` in the shield named ``shield``.

    ``shield`` is a member of :data:`planners.shielding.SHIELDS`.

    With ``residual`` (a base policy name), the result is wrapped in
    :class:`planners.residual.ResidualAction`, outside the shield: the shield filters base + residual.
    """
    if shield not in SHIELDS:  # before building anything
        raise ValueError(f"unknown shield {shield!r}; expected one of {SHIELDS}")
    env = shield_env(gym.make(env_id, human=human, **env_kwargs), shield)
    if residual is not None:
        env = ResidualAction(env, residual, residual_scale)
    return env


class EpisodeConfig(NamedTuple):
    """One episode of the grid, as plain picklable data (what a Ray task receives).

    A named tuple, not a dataclass: the script may be loaded by path, outside ``sys.modules``.

    Attributes:
        env_id: a registered rsis robot env id.
        policy: a policy spec (see :data:`POLICIES`).
        shield: a member of :data:`planners.shielding.SHIELDS`.
        human: a registered human agent name.
        seed: the reset seed.
        env_kwargs: further keyword arguments of ``gym.make`` (e.g. ``max_episode_steps``), or ``None``.
        residual_scale: scale of a ``residual:`` policy; ``None`` → :func:`resolve_residual_scale` of the spec.
    """

    env_id: str
    policy: str
    shield: str
    human: str
    seed: int
    env_kwargs: dict | None = None
    residual_scale: float | None = None


#: SB3 models loaded by :func:`run_configured_episode` in this process (a Ray worker) when no cache is passed.
_PROCESS_MODELS: dict = {}


def run_configured_episode(config: EpisodeConfig, models: dict | None = None) -> EpisodeResult:
    """Build env, shield and policy from ``config`` and run its episode: the unit of work, local or a Ray task.

    Args:
        config: the episode.
        models: SB3 models by path, filled as they load; ``None`` uses a cache of this process.

    Returns:
        What :func:`rsis_gym.evaluation.run_episode` returns for the episode.
    """
    import rsis_gym  # noqa: F401, F811  (registers the envs in a Ray worker, which may get this module by value)

    residual, scale = None, DEFAULT_SCALE
    if config.policy.startswith("residual:"):
        residual = parse_residual(config.policy)[0]
        scale = resolve_residual_scale(config.policy, config.residual_scale)
    env = make_env(config.env_id, config.shield, config.human, residual, scale, **(config.env_kwargs or {}))
    try:
        policy = make_policy(config.policy, env, _PROCESS_MODELS if models is None else models)
        try:
            return run_episode(env, policy, config.seed, travel=travel_bound(env))  # unshielded onsets too
        finally:
            if callable(getattr(policy, "close", None)):
                policy.close()
    finally:
        env.close()


def grid(env_id: str, policies, shields, humans, episodes: int, seed: int, env_kwargs: dict | None = None,
         residual_scale: float | None = None) -> list[tuple[dict, list[EpisodeConfig]]]:
    """The configurations in table order (humans, then policies, then shields), each with its episodes.

    ``residual:`` policies get their scale resolved here (:func:`resolve_residual_scale`), so every episode carries it.
    """
    kwargs = dict(env_kwargs or {})
    scales = {spec: resolve_residual_scale(spec, residual_scale) if spec.startswith("residual:") else None
              for spec in policies}
    return [({"policy": spec, "shield": shield, "human": human},
             [EpisodeConfig(env_id, spec, shield, human, seed + i, dict(kwargs), scales[spec])
              for i in range(episodes)])
            for human in humans for spec in policies for shield in shields]


def run_local(configs: Sequence[EpisodeConfig], progress: bool = True) -> list[EpisodeResult]:
    """Run the episodes one after another in this process (SB3 models loaded once per call)."""
    models: dict = {}
    results = []
    with tqdm(total=len(configs), desc="episodes", leave=False, disable=not progress) as bar:
        for config in configs:
            bar.set_postfix_str(f"{config.policy} / {config.shield} / {config.human}")
            results.append(run_configured_episode(config, models))
            bar.update()
    return results


def run_ray(configs: Sequence[EpisodeConfig], progress: bool = True) -> list[EpisodeResult]:
    """Run every episode as a Ray task on the connected cluster; results in the order of ``configs``."""
    ray = import_ray()
    task = ray.remote(num_cpus=1)(run_configured_episode)
    refs = [task.remote(config) for config in configs]
    order = {ref: i for i, ref in enumerate(refs)}
    results: list[Any] = [None] * len(refs)
    pending = list(refs)
    with tqdm(total=len(refs), desc="episodes (ray)", leave=False, disable=not progress) as bar:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                results[order[ref]] = ray.get(ref)
                bar.update()
    return results


def import_ray():
    """The ``ray`` module, or an :class:`ImportError` saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError(RAY_MISSING) from exc
    return ray


@contextmanager
def ray_session(address: str = "local", workers: int | None = None) -> Iterator[Any]:
    """Connect to the Ray cluster at ``address``, or start a local Ray of ``workers`` CPUs (``"local"``); quiet.

    Shut down on exit. A local Ray (:func:`rsis_gym.local_ray.init_local_ray`) has no dashboard, listens on
    the loopback address only and sends no usage statistics unless ``RAY_USAGE_STATS_ENABLED`` says so.
    """
    ray = import_ray()
    quiet: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
    if address == "local":
        init_local_ray(num_cpus=workers or os.cpu_count() or 1, **quiet)
    else:
        ray.init(address=address, **quiet)
    try:
        yield ray
    finally:
        ray.shutdown()


def evaluate(env_id: str, policies, shields, humans, episodes: int, seed: int, progress: bool = True,
             env_kwargs: dict | None = None, runner: Callable[..., list[EpisodeResult]] = run_local,
             residual_scale: float | None = None):
    """Run the grid; returns ``(rows, results)``: one summary row and one list of episode results per config.

    ``runner`` runs a list of :class:`EpisodeConfig` (:func:`run_local`, or :func:`run_ray` inside
    :func:`ray_session`); the aggregation is the same either way. ``residual_scale`` overrides the
    trained scale of ``residual:`` policies.
    """
    cells = grid(env_id, policies, shields, humans, episodes, seed, env_kwargs, residual_scale)
    flat = runner([config for _, configs in cells for config in configs], progress)
    rows, results = [], []
    for i, (labels, _) in enumerate(cells):
        eps = flat[i * episodes:(i + 1) * episodes]
        rows.append({**labels, **summarize(eps)})
        results.append(eps)
    return rows, results


def format_table(rows) -> str:
    """The rows as a Markdown table."""
    lines = ["| " + " | ".join(h for _, h, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for row in rows:
        cells = []
        for key, _, fmt in COLUMNS:
            value = row[key]
            cells.append("–" if isinstance(value, float) and np.isnan(value) else fmt.format(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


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
                    help=f"comma-separated, from {POLICIES} (load only SB3 model files you trust: they can run code)")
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
        if p not in POLICIES and not p.startswith(("sb3:", "residual:")):
            ap.error(f"--policies entries must be in {POLICIES}, got {p!r}")
        if p.startswith("residual:"):
            try:
                parse_residual(p)
            except PolicySpecError as exc:
                ap.error(str(exc))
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
