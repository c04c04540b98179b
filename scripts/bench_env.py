"""Env throughput: steps/s of every registered rsis env beside Gymnasium's Reacher-v5.

For each env, in one process: steps/s with a uniformly random policy (human agent included),
the raw physics time of a step (``n_substeps`` × ``mj_step`` on the same model, from the same
states), and their ratio (Python overhead factor; target ≤ 1.5). Medians over ``--repeats``.
``--human-model both`` times each 3-D env with the hands and with the articulated body,
alternating run by run in one process, and prints the body's steps/s as a fraction of the hands'
(target ≥ 0.8 for PickPlace).

    python scripts/bench_env.py [--steps 2000] [--repeats 5] [--human waypoints] [--human-model hands]
                                [--json out.json]
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np

import agents
import rsis_gym
from rsis_gym.cli import HelpFormatter, add_report_option, nonnegative_int, positive_int


def time_env(env: gym.Env, steps: int, seed: int) -> tuple[float, list]:
    """Seconds per step of a random policy, and a sample of visited states for the physics baseline."""
    env.action_space.seed(seed)
    env.reset(seed=seed)
    states = []
    actions = [env.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for k, a in enumerate(actions):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
        if k % 50 == 0:
            states.append(k)
    return (time.perf_counter() - t0) / steps, states


def time_raw_physics(env: gym.Env, steps: int, seed: int) -> float:
    """Seconds per control period of bare ``mj_step`` × n_substeps, from states of a random rollout."""
    u = env.unwrapped
    model = u.model
    n_sub = u.core.world.n_substeps
    env.action_space.seed(seed)
    env.reset(seed=seed)
    snapshots = []
    for _ in range(20):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
        snapshots.append(copy.copy(u.data))  # a full copy (MuJoCo 3.2 has no mj_copyData)
    per = []
    for snap in snapshots:
        data = copy.copy(snap)
        t0 = time.perf_counter()
        for _ in range(max(1, steps // 20)):
            mujoco.mj_step(model, data, n_sub)
        per.append((time.perf_counter() - t0) / max(1, steps // 20))
    return float(np.mean(per))


def report(rows: dict) -> str:
    """The Markdown table of a saved ``--json`` result (docs/benchmarks.md)."""
    base = rows["Reacher-v5"]["steps_per_s"]
    out = ["| env | steps/s | step [µs] | raw physics [µs] | step / physics | × Reacher-v5 | body / hands |",
           "|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        if name == "Reacher-v5":
            out.append(f"| {name} | {r['steps_per_s']:.0f} | | | | 1.00 | |")
            continue
        hands = rows.get(name.removesuffix(" [body]"), {}).get("steps_per_s")
        ratio = f"{r['steps_per_s'] / hands:.2f}" if name.endswith(" [body]") and hands else ""
        out.append(f"| {name} | {r['steps_per_s']:.0f} | {r['step_us']:.0f} | {r['raw_physics_us']:.0f} "
                   f"| {r['overhead_ratio']:.2f} | {r['steps_per_s'] / base:.2f} | {ratio} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--steps", type=positive_int, default=2000, help="steps per timing run")
    parser.add_argument("--repeats", type=positive_int, default=5, help="timing runs; medians are reported")
    parser.add_argument("--human", default="waypoints", choices=sorted(agents.HUMANS), metavar="HUMAN",
                        help="human agent of the rsis envs (a name of agents.HUMANS)")
    parser.add_argument("--human-model", default="hands", choices=["hands", "body", "both"],
                        help="human_model of the rsis envs; 'both' compares the two in the same run (the "
                             "planar task has no body and is timed with the hands)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the first timing run (then +1, …)")
    parser.add_argument("--json", default=None, help="write the headline numbers to this file")
    add_report_option(parser)
    args = parser.parse_args(argv)
    if args.report is not None:
        print(report(args.report))
        return

    rows = {}
    reacher = gym.make("Reacher-v5")
    r_times = [time_env(reacher, args.steps, args.seed + i)[0] for i in range(args.repeats)]
    rows["Reacher-v5"] = {"steps_per_s": 1.0 / statistics.median(r_times)}
    for env_id in rsis_gym.ENV_IDS:
        planar = env_id == "rsis/PlanarReach-v0"
        models = ["hands"] if planar else ["hands", "body"] if args.human_model == "both" else [args.human_model]
        envs = {model: gym.make(env_id, human=args.human, human_model=model) for model in models}
        times: dict[str, list[float]] = {model: [] for model in models}
        for i in range(args.repeats):  # alternating, so the models share the machine's load
            for model, env in envs.items():
                times[model].append(time_env(env, args.steps, args.seed + i)[0])
        for model, env in envs.items():
            step_t = statistics.median(times[model])
            phys_t = statistics.median(time_raw_physics(env, args.steps, args.seed + i) for i in range(args.repeats))
            rows[env_id if model == "hands" else f"{env_id} [body]"] = {
                "steps_per_s": 1.0 / step_t,
                "step_us": step_t * 1e6,
                "raw_physics_us": phys_t * 1e6,
                "overhead_ratio": step_t / phys_t,
                "substeps": env.unwrapped.core.world.n_substeps,
            }
    print(f"{'env':31s} {'steps/s':>9s} {'step µs':>9s} {'physics µs':>11s} {'ratio':>6s} {'substeps':>8s}")
    base = rows["Reacher-v5"]["steps_per_s"]
    for name, r in rows.items():
        if name == "Reacher-v5":
            print(f"{name:31s} {r['steps_per_s']:9.0f} {'':>9s} {'':>11s} {'':>6s} {'':>8s}")
        else:
            print(f"{name:31s} {r['steps_per_s']:9.0f} {r['step_us']:9.1f} {r['raw_physics_us']:11.1f} "
                  f"{r['overhead_ratio']:6.2f} {r['substeps']:8d}   ({r['steps_per_s'] / base:.2f}× Reacher-v5)")
    for name, r in rows.items():
        if name.endswith(" [body]"):
            hands = rows[name.removesuffix(" [body]")]["steps_per_s"]
            print(f"{name.removesuffix(' [body]')}: body / hands steps/s = {r['steps_per_s'] / hands:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
