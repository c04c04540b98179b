"""RSIS on ``rsis/PickPlace-v0``: CFS long-term planner + SSA shield against a scripted human.

Runs seeded episodes of the parallel planner (:class:`planners.RSISPolicy`) under
:class:`shields.SafeSetShield` (or unshielded with ``--no-shield``; or the phase-by-phase IK + PD
expert with ``--policy expert``) and prints success rate, mean task time of the successful
episodes, contacts (``info["collision"]``), ``d_min`` violations, how often the shield overrode the
plan (``info["shield_active"]``, overall and per task phase, with the median correction), the time
spent in each phase, and the planner's times: the whole long-term step (reference, IK, set-up and
CFS; ``planner_solve_time``) and CFS alone (``cfs_time``). ``--time-limits`` also reports the
success rate the same episodes would have had under shorter time limits.

Usage: ``python scripts/evaluate_rsis.py --episodes 20 --seed 0 --human waypoints --json results/rsis.json``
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


def make_policy(name: str, env, args):
    if name == "expert":
        from planners.expert import PickPlaceExpert

        return PickPlaceExpert(env)
    from planners import RSISPolicy

    options = {k: getattr(args, k) for k in ("margin", "replan_period", "speed") if getattr(args, k) is not None}
    return RSISPolicy(env, background=args.background, **options)


def run_episode(env, policy, seed: int) -> dict:
    """One seeded episode; per-phase times and the shield's corrections are recorded too."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    steps = contacts = violations = active = fallback = 0
    min_d = np.inf
    corrections: list[float] = []
    phase_steps: dict[int, int] = {}
    phase_active: dict[int, int] = {}
    t0 = time.perf_counter()
    while True:
        phase = int(info["phase"])  # the phase the action is chosen in
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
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
               phase_active_steps=phase_active, wall_time=time.perf_counter() - t0)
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0, help="first episode seed (episodes use seed, seed+1, …)")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--human", default="waypoints", help="scripted human: waypoints, random, approach, handover")
    ap.add_argument("--policy", choices=["rsis", "expert"], default="rsis")
    ap.add_argument("--no-shield", action="store_true", help="run without SafeSetShield")
    ap.add_argument("--background", action="store_true", help="plan in a worker thread (computation delay modelled)")
    ap.add_argument("--margin", type=float, default=None,
                    help="long-term margin on the shield's standoff and on d_min [m] (default: RSISOptions)")
    ap.add_argument("--replan-period", type=float, default=None,
                    help="long-term replanning period [s] (default: RSISOptions)")
    ap.add_argument("--speed", type=float, default=None, help="reference end-point speed [m/s] (default: RSISOptions)")
    ap.add_argument("--max-episode-steps", type=int, default=None,
                    help="time limit in control steps (default: the task's); task times up to --time-limits are "
                         "also reported from the same episodes")
    ap.add_argument("--time-limits", type=float, nargs="*", default=[],
                    help="also report the success rate had the episodes been cut at these times [s]")
    ap.add_argument("--json", type=Path, default=None, help="write the headline numbers here")
    args = ap.parse_args(argv)
    if args.max_episode_steps is not None and args.max_episode_steps <= 0:
        ap.error(f"--max-episode-steps must be positive, got {args.max_episode_steps}")

    kwargs = {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}
    env = gym.make("rsis/PickPlace-v0", human=args.human, **kwargs)
    if not args.no_shield:
        import shields

        env = shields.SafeSetShield(env)
    policy = make_policy(args.policy, env, args)
    dt = env.unwrapped.control_dt
    episodes = []
    try:
        for k in tqdm(range(args.episodes), desc="episodes", file=sys.stderr):
            episodes.append(run_episode(env, policy, args.seed + k))
    finally:
        if hasattr(policy, "close"):
            policy.close()
    head = summarise(episodes, dt, env.spec.max_episode_steps * dt, args.time_limits)
    shield = "no shield" if args.no_shield else "SafeSetShield"
    print(f"\n{args.policy} + {shield}, human={args.human}, {args.episodes} episodes from seed {args.seed}")
    for key, value in head.items():
        if isinstance(value, dict):
            value = {k: round(v, 3) if isinstance(v, float) else v for k, v in value.items()}
        print(f"  {key:>30}: {value:.4g}" if isinstance(value, float) else f"  {key:>30}: {value}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"config": vars(args) | {"json": str(args.json)}, "summary": head,
                                         "episodes": episodes}, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
