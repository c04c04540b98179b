"""RSIS on ``rsis/PickPlace-v0``: CFS long-term planner + SSA shield against a scripted human.

Runs seeded episodes of the parallel planner (:class:`planners.RSISPolicy`) under
:class:`shields.SafeSetShield` (or unshielded with ``--no-shield``; or the phase-by-phase IK + PD
expert with ``--policy expert``) and prints success rate, mean task time of the successful
episodes, contacts (``info["collision"]``), ``d_min`` violations, how often the shield overrode the
plan (``info["shield_active"]``, overall and per task phase, with the median correction), the time
spent in each phase, and the planner's times: the whole long-term step (reference, IK, set-up and
CFS; ``planner_solve_time``) and CFS alone (``cfs_time``). ``--time-limits`` also reports the
success rate the same episodes would have had under shorter time limits. Contacts are also counted
as onsets by kind (:class:`rsis_gym.evaluation.ContactOnsets`: at standstill, pushed, moving).

``--compare`` runs every ``--humans`` entry with and without the shield on the same seeds and prints
the efficiency table of ``docs/permissive_shield.md`` (success, task time, its ratio to the
unshielded planner's, min distance, contacts, onsets with the robot moving, shield activity).

``--human-model body`` runs the articulated person (:mod:`rsis_gym.human_body`) instead of the two
hand spheres; every body part counts for the distances and contacts. The JSON's ``config`` and every
run record it, and the efficiency table has a ``human model`` column.

Usage: ``python scripts/evaluate_rsis.py --episodes 20 --seed 0 --human waypoints --json results/rsis.json``
or ``python scripts/evaluate_rsis.py --compare --humans waypoints approach --episodes 100 --json results/rsis.json``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import rsis_gym  # noqa: F401  (registers the envs)
from rsis_gym.cli import HelpFormatter, positive_float, positive_int
from rsis_gym.options import HUMAN_MODELS


def make_policy(name: str, env, args):
    """``expert`` or ``rsis`` (with the command line's planner options), by :mod:`planners.policies`."""
    from planners.policies import make_robot_policy

    if name == "expert":
        return make_robot_policy("expert", env)
    options = {k: getattr(args, k) for k in ("margin", "replan_period", "speed") if getattr(args, k) is not None}
    return make_robot_policy("rsis", env, background=args.background, **options)


def run_episode(env, policy, seed: int, travel=None) -> dict:
    """One seeded episode; per-phase times, the shield's corrections and contact onsets are recorded too.

    ``travel``: a ``shields.SafeSetAlgorithm`` whose ``max_travel`` classifies the onsets (default:
    the shield's; unshielded, onsets are counted only if one is given).
    """
    from rsis_gym.evaluation import EpisodeOnsets

    obs, info = env.reset(seed=seed)
    policy.reset()
    onsets = EpisodeOnsets(env, travel)
    steps = contacts = violations = active = fallback = 0
    min_d = np.inf
    corrections: list[float] = []
    phase_steps: dict[int, int] = {}
    phase_active: dict[int, int] = {}
    t0 = time.perf_counter()
    while True:
        phase = int(info["phase"])  # the phase the action is chosen in
        action, _ = policy.predict(obs)
        onsets.before_step()
        obs, _, terminated, truncated, info = env.step(action)
        onsets.after_step(action, info)
        steps += 1
        contacts += bool(info["collision"])
        violations += bool(info["violation"])
        was_active = bool(info.get("shield_active", False))
        active += was_active
        phase_steps[phase] = phase_steps.get(phase, 0) + 1
        phase_active[phase] = phase_active.get(phase, 0) + was_active
        if was_active:
            corrections.append(float(info["shield_correction"]))
        fallback += info.get("shield_status") == "fallback"
        min_d = min(min_d, float(info["min_distance"]))
        if terminated or truncated:
            break
    out = dict(seed=seed, success=bool(info["is_success"]), steps=steps, contact_steps=contacts,
               violation_steps=violations, shield_active_steps=active, shield_fallback_steps=fallback,
               shield_correction_median=float(np.median(corrections)) if corrections else 0.0,
               min_distance=min_d, final_phase=int(info["phase"]), phase_steps=phase_steps,
               phase_active_steps=phase_active, wall_time=time.perf_counter() - t0,
               onsets=onsets.counts)
    if hasattr(policy, "summary"):
        out["planner"] = policy.summary()
    return out


def summarise(episodes: list[dict], dt: float, time_limit: float, cut_at=()) -> dict:
    """Headline numbers of a list of :func:`run_episode` results (control period ``dt`` [s])."""
    steps = sum(e["steps"] for e in episodes)
    wins = [e for e in episodes if e["success"]]
    times = np.array([e["steps"] * dt for e in wins])
    planned = [e for e in episodes if e.get("planner", {}).get("plans")]
    solve = [e["planner"]["solve_time_median"] for e in planned]
    phases = sorted({p for e in episodes for p in e["phase_steps"]})
    phase_time = {str(p): float(np.mean([e["phase_steps"].get(p, 0) * dt for e in episodes])) for p in phases}
    phase_active = {
        str(p): sum(e["phase_active_steps"].get(p, 0) for e in episodes) / max(sum(e["phase_steps"].get(p, 0)
                                                                                 for e in episodes), 1)
        for p in phases
    }
    return {
        "episodes": len(episodes),
        "time_limit_s": time_limit,
        "success_rate": len(wins) / len(episodes),
        **{f"success_rate_within_{t:g}s": float(np.sum(times <= t + 1e-9) / len(episodes)) for t in cut_at},
        "task_time_mean_s": float(times.mean()) if wins else None,
        "task_time_median_s": float(np.median(times)) if wins else None,
        "task_time_max_s": float(times.max()) if wins else None,
        "episodes_with_contact": sum(e["contact_steps"] > 0 for e in episodes),
        **{f"contact_onsets_{kind}": (sum(e["onsets"][kind] for e in episodes)
                                      if all(e.get("onsets") for e in episodes) else None)
           for kind in ("moving", "pushed", "standstill")},
        "contact_steps": sum(e["contact_steps"] for e in episodes),
        "violation_steps": sum(e["violation_steps"] for e in episodes),
        "min_distance": min(e["min_distance"] for e in episodes),
        "shield_active_fraction": sum(e["shield_active_steps"] for e in episodes) / steps,
        "shield_correction_median": float(np.median([e["shield_correction_median"] for e in episodes
                                                     if e["shield_active_steps"]] or [0.0])),
        "shield_fallback_steps": sum(e["shield_fallback_steps"] for e in episodes),
        "planner_solve_time_median_s": float(np.median(solve)) if solve else None,
        "planner_solve_time_max_s": max(e["planner"]["solve_time_max"] for e in planned) if planned else None,
        "cfs_time_median_s": float(np.median([e["planner"]["cfs_time_median"] for e in planned])) if planned else None,
        "cfs_time_max_s": max(e["planner"]["cfs_time_max"] for e in planned) if planned else None,
        "planner_feasible_fraction": float(np.mean([e["planner"]["feasible"] for e in planned])) if planned else None,
        "phase_time_mean_s": phase_time,
        "phase_shield_active_fraction": phase_active,
        "final_phases": {str(p): sum(e["final_phase"] == p for e in episodes) for p in range(1, 9)},
    }


def _shield_param(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` of a numeric ShieldParams field."""
    from shields.config import ShieldParams

    name, sep, value = text.partition("=")
    if not sep or name not in ShieldParams.__dataclass_fields__:
        raise argparse.ArgumentTypeError(
            f"expected NAME=VALUE with NAME a shield parameter ({', '.join(ShieldParams.__dataclass_fields__)}), "
            f"got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"shield parameter {name} needs a number, got {value!r}") from None


def evaluate(human: str, shielded: bool, args, shield_params: dict, progress: str = "episodes") -> dict:
    """``args.episodes`` seeded RSIS (or expert) episodes against ``human``; returns the summary and episodes."""
    import shields

    kwargs = {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}
    env = gym.make("rsis/PickPlace-v0", human=human, human_model=args.human_model, **kwargs)
    travel = None
    if shielded:
        env = shields.SafeSetShield(env, **shield_params)
    else:  # the same lever arms classify the unshielded onsets
        travel = shields.SafeSetAlgorithm(env.unwrapped.robot, d_min=env.unwrapped.d_min)
    policy = make_policy(args.policy, env, args)
    dt = env.unwrapped.control_dt
    episodes = []
    try:
        for k in tqdm(range(args.episodes), desc=progress, file=sys.stderr):
            episodes.append(run_episode(env, policy, args.seed + k, travel))
    finally:
        if hasattr(policy, "close"):
            policy.close()
    return {"summary": summarise(episodes, dt, env.spec.max_episode_steps * dt, args.time_limits),
            "episodes": episodes}


def efficiency_table(results: dict, human_model: str = "hands") -> str:
    """Markdown table of :func:`evaluate` results keyed ``(human, "ssa" | "none" | label[, human model])``.

    A key without a human model is of ``human_model``; the ratio is to the unshielded run of the same
    human and human model.
    """
    rows = ["| human | shield | human model | success | task time mean [s] | × unshielded | median [s] | "
            "min distance [m] | episodes with contact | onsets moving / pushed / standstill | steps inside d_min | "
            "shield active |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    keyed = {(key + (human_model,))[:3]: res for key, res in results.items()}
    for (human, shield, model), res in keyed.items():
        h = res["summary"]
        base = keyed.get((human, "none", model), {}).get("summary", {}).get("task_time_mean_s")
        mean = h["task_time_mean_s"]
        ratio = f"{mean / base:.2f}" if mean and base else "–"
        onsets = " / ".join(str(h[f"contact_onsets_{k}"]) for k in ("moving", "pushed", "standstill"))
        rows.append(
            f"| {human} | {shield} | {model} | {h['success_rate']:.2f} | {mean:.2f} | {ratio} | "
            f"{h['task_time_median_s']:.2f} | "
            f"{h['min_distance']:+.3f} | {h['episodes_with_contact']} | {onsets} | {h['violation_steps']} | "
            f"{h['shield_active_fraction']:.2f} |" if mean is not None else
            f"| {human} | {shield} | {model} | {h['success_rate']:.2f} | – | – | – | {h['min_distance']:+.3f} | "
            f"{h['episodes_with_contact']} | {onsets} | {h['violation_steps']} | {h['shield_active_fraction']:.2f} |")
    return "\n".join(rows)


def report(paths: list[Path]) -> str:
    """The efficiency table of saved ``--json`` files; a run's shield label names its overrides."""
    results: dict = {}
    for path in paths:
        data = json.loads(Path(path).read_text())
        params = data["config"].get("shield_param") or {}
        model = data["config"].get("human_model") or "hands"  # JSON of releases before the option: the hands
        runs = data.get("runs") or [{"human": data["config"].get("human") or "waypoints",
                                     "shield": "none" if data["config"].get("no_shield") else "ssa",
                                     "summary": data["summary"]}]
        for run in runs:
            label = run["shield"]
            if label == "ssa" and params:
                label = "ssa " + ", ".join(f"{k}={v:g}" for k, v in params.items())
            results[(run["human"], label, run.get("human_model") or model)] = {"summary": run["summary"]}
    return efficiency_table(results)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--seed", type=int, default=0, help="first episode seed (episodes use seed, seed+1, …)")
    ap.add_argument("--episodes", type=positive_int, default=20, help="episodes per configuration")
    ap.add_argument("--human", default=None,
                    help="scripted human: waypoints, random, approach, handover, reach")
    ap.add_argument("--humans", nargs="+", default=None, metavar="HUMAN",
                    help="several humans, one configuration each (with --compare: default waypoints approach)")
    ap.add_argument("--compare", action="store_true",
                    help="run every human with and without the shield on the same seeds; print the efficiency table")
    ap.add_argument("--policy", choices=["rsis", "expert"], default="rsis", help="controller")
    ap.add_argument("--human-model", choices=HUMAN_MODELS, default="hands",
                    help="the env's human: the two hand spheres, or the articulated body (every part an obstacle)")
    ap.add_argument("--no-shield", action="store_true", help="run without SafeSetShield")
    ap.add_argument("--shield-param", type=_shield_param, action="append", default=[], metavar="NAME=VALUE",
                    help="override a shield parameter (repeatable), e.g. k_phi=0.3; the feasibility check still runs")
    ap.add_argument("--background", action="store_true", help="plan in a worker thread (computation delay modelled)")
    ap.add_argument("--margin", type=float, default=None,
                    help="long-term margin on the shield's standoff and on d_min [m] (default: RSISOptions)")
    ap.add_argument("--replan-period", type=positive_float, default=None,
                    help="long-term replanning period [s] (default: RSISOptions)")
    ap.add_argument("--speed", type=positive_float, default=None,
                    help="reference end-point speed [m/s] (default: RSISOptions)")
    ap.add_argument("--max-episode-steps", type=positive_int, default=None,
                    help="time limit in control steps (default: the task's); task times up to --time-limits are "
                         "also reported from the same episodes")
    ap.add_argument("--time-limits", type=positive_float, nargs="*", default=[],
                    help="also report the success rate had the episodes been cut at these times [s]")
    ap.add_argument("--json", type=Path, default=None, help="write the headline numbers here")
    ap.add_argument("--report", type=Path, nargs="+", default=None, metavar="JSON",
                    help="print the efficiency table of earlier --json files (one row per run) and exit")
    args = ap.parse_args(argv)
    if args.report:
        print(report(args.report))
        return 0
    if args.human is not None and args.humans is not None:
        ap.error("give --human or --humans, not both")
    humans = args.humans or ([args.human] if args.human else (["waypoints", "approach"] if args.compare
                                                              else ["waypoints"]))
    import agents

    for human in humans:
        if human not in agents.HUMANS:
            ap.error(f"unknown human {human!r}; expected one of {sorted(agents.HUMANS)}")
    if args.compare and args.no_shield:
        ap.error("--compare runs both; drop --no-shield")
    shield_params = dict(args.shield_param)
    configs = [(h, m) for h in humans for m in (("none", "ssa") if args.compare else
                                              ("none",) if args.no_shield else ("ssa",))]
    results = {}
    for human, mode in configs:
        results[(human, mode)] = evaluate(human, mode == "ssa", args, shield_params, progress=f"{human}, {mode}")
        head = results[(human, mode)]["summary"]
        shield = "no shield" if mode == "none" else "SafeSetShield"
        print(f"\n{args.policy} + {shield}, human={human} ({args.human_model}), {args.episodes} episodes from seed "
              f"{args.seed}")
        for key, value in head.items():
            if isinstance(value, dict):
                value = {k: round(v, 3) if isinstance(v, float) else v for k, v in value.items()}
            print(f"  {key:>30}: {value:.4g}" if isinstance(value, float) else f"  {key:>30}: {value}")
    if args.compare:
        print("\n" + efficiency_table(results, args.human_model))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
        config["shield_param"] = shield_params
        out = {"config": config,
               "runs": [{"human": h, "shield": m, "human_model": args.human_model, **results[(h, m)]}
                        for h, m in configs]}
        if len(configs) == 1:  # the single-run layout of earlier releases
            out.update(summary=results[configs[0]]["summary"], episodes=results[configs[0]]["episodes"])
        args.json.write_text(json.dumps(out, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
