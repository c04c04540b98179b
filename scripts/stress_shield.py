"""Stress test of the SSA shield: random policy × worst-case human, shielded vs. unshielded.

Counts robot–human contacts, steps with d < 0 and d < d_min, joint-limit excursions and the
shield's status over seeded episodes of every registered env, in one run.

    python scripts/stress_shield.py [--episodes 10] [--human approach] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import agents
import rsis_gym
from rsis_gym.cli import HelpFormatter, nonnegative_int, positive_float, positive_int
from shields import SafeSetShield


def rollout(env_id: str, shielded: bool, seeds, human: str, **env_kwargs) -> dict:
    """Aggregate safety statistics of a uniformly random policy over the given seeds."""
    stats = Counter()
    min_d, excess = np.inf, 0.0
    for seed in seeds:
        env = gym.make(env_id, human=human, **env_kwargs)
        if shielded:
            env = SafeSetShield(env)
        robot = env.unwrapped.robot
        env.action_space.seed(seed)
        env.reset(seed=seed)
        while True:
            _, _, term, trunc, info = env.step(env.action_space.sample())
            stats["steps"] += 1
            stats["collisions"] += info["collision"]
            stats["negative"] += info["min_distance"] < 0
            stats["violations"] += info["violation"]
            min_d = min(min_d, info["min_distance"])
            q = env.unwrapped.core.world.q
            over = float(np.max(np.maximum(q - robot.limits.upper, robot.limits.lower - q)))
            excess = max(excess, over)
            stats["limit"] += over > 1e-2
            if shielded:
                stats[info["shield_status"]] += 1
            if term or trunc:
                break
    return {**stats, "min_distance": float(min_d), "limit_excess": excess}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--episodes", type=positive_int, default=10, help="episodes per env and mode")
    parser.add_argument("--human", default="approach", choices=sorted(agents.HUMANS), metavar="HUMAN",
                        help="human agent (a name of agents.HUMANS)")
    parser.add_argument("--envs", nargs="+", default=list(rsis_gym.ENV_IDS), choices=list(rsis_gym.ENV_IDS),
                        metavar="ENV", help=f"env ids, from {list(rsis_gym.ENV_IDS)}")
    parser.add_argument("--control-dt", type=positive_float, default=0.05, help="control period t_s [s]")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="first reset seed (then seed+1, …)")
    parser.add_argument("--json", default=None, help="write the results to this JSON file")
    args = parser.parse_args(argv)
    seeds = range(args.seed, args.seed + args.episodes)
    results = {}
    for env_id in tqdm(args.envs, desc="envs"):
        results[env_id] = {mode: rollout(env_id, mode == "shielded", seeds, args.human, control_dt=args.control_dt)
                           for mode in ("unshielded", "shielded")}
    for env_id, r in results.items():
        for mode, s in r.items():
            extra = f" solved {s.get('solved', 0)} fallback {s.get('fallback', 0)}" if mode == "shielded" else ""
            print(f"{env_id:22s} {mode:10s} steps {s['steps']:5d} contacts {s['collisions']:4d} d<0 {s['negative']:4d} "
                  f"d<dmin {s['violations']:4d} min_d {s['min_distance']:+.3f} limit>0.01 {s['limit']:3d} "
                  f"max excess {s['limit_excess']:.3f}{extra}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return results


if __name__ == "__main__":
    main()
