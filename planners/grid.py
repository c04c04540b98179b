"""The evaluation grid: policies × shields × humans over seeded episodes, locally or as Ray tasks.

Every episode is one unit of work, :func:`run_configured_episode`: it builds its own env, shield and
policy from an :class:`EpisodeConfig` (env id, policy spec of :mod:`planners.policies`, shield name
of :mod:`planners.shielding`, human name, seed, env keyword arguments) and returns the
:class:`rsis_gym.evaluation.EpisodeResult`. :func:`evaluate` runs the grid with a runner
(:func:`run_local`, or :func:`run_ray` inside :func:`ray_session`) and aggregates the episodes the
same way either way (:func:`rsis_gym.evaluation.summarize`), so the rows of a Ray run equal the
local run's for the same seeds but for the compute-time fields (:data:`TIMING_FIELDS`).
:func:`format_table` prints the rows. ``scripts/evaluate.py`` is the command line over this module.

A residual policy's scale (``residual:BASE:PATH``) is the one given, else the one recorded in the
``summary.json`` that ``scripts/train.py`` wrote beside the model (or one directory up, for
checkpoints), else :data:`planners.residual.DEFAULT_SCALE` (:func:`resolve_residual_scale`).
"""

from __future__ import annotations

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

from planners.policies import make_robot_policy, parse_residual
from planners.residual import DEFAULT_SCALE, ResidualAction
from planners.shielding import SHIELDS, shield_env, travel_bound
from rsis_gym.evaluation import EpisodeResult, run_episode, summarize
from rsis_gym.local_ray import init_local_ray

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


def make_env(env_id: str, shield: str, human: str | None, residual: str | None = None,
             residual_scale: float = DEFAULT_SCALE, around_shield: Callable[[gym.Env], gym.Env] | None = None,
             **env_kwargs) -> gym.Env:
    """``gym.make(env_id, human=human, **env_kwargs)`` in the shield named ``shield``.

    ``shield`` is a member of :data:`planners.shielding.SHIELDS`; ``human=None`` keeps the env's
    default human. ``around_shield`` wraps the shielded env before the residual does (training's
    onset classifier, ``scripts/train.py``).

    With ``residual`` (a base policy name), the result is wrapped in
    :class:`planners.residual.ResidualAction`, outside the shield: the shield filters base + residual.
    """
    if shield not in SHIELDS:  # before building anything
        raise ValueError(f"unknown shield {shield!r}; expected one of {SHIELDS}")
    if human is not None:
        env_kwargs["human"] = human
    env = shield_env(gym.make(env_id, **env_kwargs), shield)
    if around_shield is not None:
        env = around_shield(env)
    if residual is not None:
        env = ResidualAction(env, residual, residual_scale)
    return env


class EpisodeConfig(NamedTuple):
    """One episode of the grid, as plain picklable data (what a Ray task receives).

    Attributes:
        env_id: a registered rsis robot env id.
        policy: a policy spec of :func:`planners.policies.make_robot_policy`.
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
    residual, scale = None, DEFAULT_SCALE
    if config.policy.startswith("residual:"):
        residual = parse_residual(config.policy)[0]
        scale = resolve_residual_scale(config.policy, config.residual_scale)
    env = make_env(config.env_id, config.shield, config.human, residual, scale, **(config.env_kwargs or {}))
    try:
        policy = make_robot_policy(config.policy, env, _PROCESS_MODELS if models is None else models)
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
