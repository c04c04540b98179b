"""RSIS on ``rsis/PickPlace-v0``: CFS long-term planner + SSA shield against a scripted human.

Runs seeded episodes of the parallel planner (:class:`planners.RSISPolicy`) under
:class:`shields.SafeSetShield` (or unshielded with ``--no-shield``; or the phase-by-phase IK + PD
expert with ``--policy expert``) and prints success rate, mean task time of the successful
episodes, contacts (``info["collision"]``), ``d_min`` violations, how often the shield overrode the
plan (``info["shield_active"]``) and the planner's solve times.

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

    return RSISPolicy(env, background=args.background, margin=args.margin, replan_period=args.replan_period,
                      speed=args.speed)


def run_episode(env, policy, seed: int) -> dict:
    obs, info = env.reset(seed=seed)
    policy.reset()
    steps = contacts = violations = active = fallback = 0
    min_d = np.inf
    t0 = time.perf_counter()
    while True:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        contacts += bool(info["collision"])
        violations += bool(info["violation"])
        active += bool(info.get("shield_active", False))
        fallback += info.get("shield_status") == "fallback"
        min_d = min(min_d, float(info["min_distance"]))
        if terminated or truncated:
            break
    out = dict(seed=seed, success=bool(info["is_success"]), steps=steps, contact_steps=contacts,
               violation_steps=violations, shield_active_steps=active, shield_fallback_steps=fallback,
               min_distance=min_d, final_phase=int(info["phase"]), wall_time=time.perf_counter() - t0)
    if hasattr(policy, "summary"):
        out["planner"] = policy.summary()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0, help="first episode seed (episodes use seed, seed+1, …)")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--human", default="waypoints", help="scripted human: waypoints, random, approach, handover")
    ap.add_argument("--policy", choices=["rsis", "expert"], default="rsis")
    ap.add_argument("--no-shield", action="store_true", help="run without SafeSetShield")
    ap.add_argument("--background", action="store_true", help="plan in a worker thread (computation delay modelled)")
    ap.add_argument("--margin", type=float, default=0.05, help="long-term margin on d_min [m]")
    ap.add_argument("--replan-period", type=float, default=0.2, help="long-term replanning period [s]")
    ap.add_argument("--speed", type=float, default=0.25, help="reference end-point speed [m/s]")
    ap.add_argument("--json", type=Path, default=None, help="write the headline numbers here")
    args = ap.parse_args(argv)

    env = gym.make("rsis/PickPlace-v0", human=args.human)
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
    steps = sum(e["steps"] for e in episodes)
    wins = [e for e in episodes if e["success"]]
    solve = [e["planner"]["solve_time_median"] for e in episodes if e.get("planner", {}).get("plans")]
    head = {
        "episodes": len(episodes),
        "success_rate": len(wins) / len(episodes),
        "task_time_mean_s": float(np.mean([e["steps"] * dt for e in wins])) if wins else None,
        "episodes_with_contact": sum(e["contact_steps"] > 0 for e in episodes),
        "contact_steps": sum(e["contact_steps"] for e in episodes),
        "violation_steps": sum(e["violation_steps"] for e in episodes),
        "min_distance": min(e["min_distance"] for e in episodes),
        "shield_active_fraction": sum(e["shield_active_steps"] for e in episodes) / steps,
        "shield_fallback_steps": sum(e["shield_fallback_steps"] for e in episodes),
        "planner_solve_time_median_s": float(np.median(solve)) if solve else None,
        "final_phases": {str(p): sum(e["final_phase"] == p for e in episodes) for p in range(1, 9)},
    }
    shield = "no shield" if args.no_shield else "SafeSetShield"
    print(f"\n{args.policy} + {shield}, human={args.human}, {args.episodes} episodes from seed {args.seed}")
    for key, value in head.items():
        print(f"  {key:>28}: {value:.4g}" if isinstance(value, float) else f"  {key:>28}: {value}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"config": vars(args) | {"json": str(args.json)}, "summary": head,
                                         "episodes": episodes}, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
