"""The rsis-gym demo: pick-and-place beside a moving human, with and without the SSA shield.

Runs RSIS's long-term layer (:class:`planners.RSISPolicy`: CFS plans against a constant-velocity
prediction of the human, tracked every step; ``--policy expert`` for the phase-by-phase IK + PD
reference controller instead) on ``rsis/PickPlace-v0`` next to a scripted human whose right hand
moves between random waypoints of the shared workspace (``--human approach``: a hand that lunges
at the arm as fast as its bounds allow), over the same seeded episodes:

* ``unshielded`` — the long-term planner alone (it keeps only ``d_min`` + its margin from the
  *predicted* hand);
* ``ssa`` — under ``shields.SafeSetShield`` with its defaults (sampled SSA, worst case over every
  human motion the bounds allow, and the certified stop; ``docs/permissive_shield.md``);
* ``ssa-predicted`` — the same shield taking the worst case over the uncertainty set of a
  constant-velocity predictor (eq. 13's Γ̇_H: a ball around the predicted next velocity whose
  radius is three RMS prediction errors), within the bounds: less conservative while the
  prediction is confident, and only as safe as its set is right.

First a warm-up runs every mode until its code paths have run once, so numba compiles the shield
and planner kernels (or loads them from its cache) before any episode is timed; its duration is
printed as the time to first step. Then it prints the comparison table and writes under ``--out``
(default ``results/demo`` in the current directory):

* ``table.csv`` / ``summary.json`` — the numbers printed;
* ``distance.png`` — minimum robot–hand distance over time in the episode with the closest approach, every mode;
* ``demo.mp4`` — the first episode of every mode rendered side by side (in the order above), each panel
  labelled with its mode and clock.

``--human-model body`` replaces the two hand spheres by the articulated person
(:mod:`rsis_gym.human_body`: torso, head, arms following the hands), in every mode, the warm-up
included; every body part counts for the distances and contacts.

    rsis-demo [--episodes 5] [--human waypoints|approach|...] [--human-model hands|body] [--policy rsis|expert]
              [--no-video]
    python scripts/demo.py ...   # the same, from a checkout
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")  # plots are only saved; MUJOCO_GL is rsis_gym's (rendering.py)

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import rsis_gym  # noqa: E402, F401 - registers the envs
from planners.policies import make_robot_policy  # noqa: E402
from planners.shielding import shield_env  # noqa: E402
from rsis_gym.cli import add_report_option, positive_int  # noqa: E402
from rsis_gym.evaluation import run_episode, summarize  # noqa: E402
from rsis_gym.options import HUMAN_MODELS  # noqa: E402

COLUMNS = ["success_rate", "mean_time_to_success", "time_vs_unshielded", "min_distance", "episodes_with_contact",
           "contact_onsets_moving", "violation_steps", "shield_activity", "compute_ms_per_step"]


def make_policy(name: str, env: gym.Env):
    """The controller by name (``rsis`` or ``expert``, built by :func:`planners.policies.make_robot_policy`)."""
    if name not in ("rsis", "expert"):
        raise SystemExit(f"unknown --policy {name!r}; expected 'rsis' or 'expert'")
    return make_robot_policy(name, env)


#: Mode → its shield (:data:`planners.shielding.SHIELDS`).
MODES = {"unshielded": "none", "ssa": "ssa", "ssa-predicted": "ssa-predicted"}

#: The warm-up's longest run per mode [steps], and the shield outcomes whose code paths it waits for.
WARM_UP_STEPS = 300
WARM_UP_PATHS = {"solved", "fallback", "stop"}


def warm_up(args) -> float:
    """Run every mode until its code paths have run once; returns the seconds it took (time to first step).

    The first runs of the shield and the planner compile their numba kernels (or load them from
    numba's cache), about a minute on a fresh machine; the projection's kernels compile only when
    the shield first intervenes. So each mode steps against the ``approach`` human (a hand that
    lunges at the arm) until the shield has solved, fallen back and stopped (a few steps without a
    shield), and no timed episode's compute time or progress bar includes a compile.
    """
    start = time.perf_counter()
    for mode in tqdm(MODES, desc="warm-up (compiles the kernels on a first run)", leave=False):
        env = shield_env(gym.make("rsis/PickPlace-v0", human="approach", human_model=args.human_model), MODES[mode])
        policy = make_policy(args.policy, env)
        obs, _ = env.reset(seed=args.seed)
        if callable(getattr(policy, "reset", None)):
            policy.reset()
        seen: set[str] = set()
        state = None
        for k in range(WARM_UP_STEPS):
            action, state = policy.predict(obs, state=state, episode_start=np.array([k == 0]), deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            seen.add(info.get("shield_status", "none"))
            if terminated or truncated or WARM_UP_PATHS <= seen or (MODES[mode] == "none" and k >= 2):
                break
        env.close()
    return time.perf_counter() - start


def run(mode: str, args, render_first: bool):
    """All episodes of one mode (a key of :data:`MODES`)."""
    env = gym.make("rsis/PickPlace-v0", human=args.human, human_model=args.human_model,
                   render_mode="rgb_array" if render_first else None, width=400, height=320)
    env = shield_env(env, MODES[mode])
    policy = make_policy(args.policy, env)
    travel = None
    if MODES[mode] == "none":  # the shield's lever arms classify the unshielded contact onsets too
        from shields import SafeSetAlgorithm

        travel = SafeSetAlgorithm(env.unwrapped.robot, d_min=env.unwrapped.d_min)
    results = []
    for i in tqdm(range(args.episodes), desc=f"{mode:13s}", leave=False):
        results.append(run_episode(env, policy, seed=args.seed + i, render=render_first and i == 0, travel=travel))
    env.close()
    return results


def plot(out: Path, runs: dict, d_min: float, dt: float, human_model: str = "hands") -> None:
    """Distance over time of the episode with the closest approach (over every mode), every mode."""
    import matplotlib.pyplot as plt

    index = min(range(len(next(iter(runs.values())))),
                key=lambda i: min(r[i].min_distance for r in runs.values()))
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for mode, style in zip(runs, ("--", "-", "-")):
        dist = runs[mode][index].distances
        ax.plot(np.arange(1, len(dist) + 1) * dt, dist, style, label=mode)
    ax.axhline(d_min, color="r", lw=0.8, label="d_min")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("min distance robot–right hand [m]" if human_model == "hands" else "min distance robot–body [m]")
    ax.set_title(f"rsis/PickPlace-v0 ({human_model}), the episode with the closest approach "
                 f"(seed {runs['unshielded'][index].seed})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(out / "distance.png", dpi=120)
    plt.close(fig)


def write_video(out: Path, runs: dict, fps: int, dt: float) -> Path:
    """Side-by-side video of the first episode of every mode, each panel labelled with its mode and clock."""
    import imageio.v2 as imageio
    from PIL import Image, ImageDraw

    clips = {mode: r[0].frames for mode, r in runs.items()}
    n = max(len(c) for c in clips.values())
    path = out / "demo.mp4"
    with imageio.get_writer(path, fps=fps, macro_block_size=8) as writer:
        for k in range(n):
            panels = []
            for mode, clip in clips.items():
                image = Image.fromarray(clip[min(k, len(clip) - 1)])
                draw = ImageDraw.Draw(image)
                shown = min(k, len(clip) - 1) + 1
                draw.text((8, 6), f"{mode}  t = {shown * dt:4.1f} s" + ("  (done)" if k >= len(clip) else ""),
                          fill=(255, 255, 255))
                panels.append(np.asarray(image))
            writer.append_data(np.concatenate(panels, axis=1))
    return path


def report(payload: dict) -> str:
    """The Markdown table of a saved ``--json`` summary (docs/results.md)."""

    def num(value, fmt: str) -> str:
        return "–" if value is None or value != value else format(value, fmt)

    model = payload.get("human_model") or "hands"  # summaries of releases before the option: the hands
    rows = ["| mode | human | success | time to success [s] | × unshielded | min distance [m] | episodes with contact "
            "| onsets moving | steps inside d_min | shield active |", "|---|---|---|---|---|---|---|---|---|---|"]
    for mode in MODES:
        s = payload[mode]
        rows.append(f"| {mode} | {model} | {num(s['success_rate'], '.2f')} | {num(s['mean_time_to_success'], '.2f')} "
                    f"| {num(s['time_vs_unshielded'], '.2f')} | {num(s['min_distance'], '+.3f')} "
                    f"| {s['episodes_with_contact']} | {s['contact_onsets_moving']} | {s['violation_steps']} "
                    f"| {num(s['shield_activity'], '.2f')} |")
    return "\n".join(rows)


def main(argv=None) -> None:
    import agents

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--episodes", type=positive_int, default=5, help="seeded episodes per mode")
    parser.add_argument("--human", default="waypoints", choices=sorted(agents.HUMANS), metavar="HUMAN",
                        help="registered human agent (waypoints, approach, reach, ...)")
    parser.add_argument("--human-model", default="hands", choices=HUMAN_MODELS,
                        help="the env's human: the two hand spheres, or the articulated body")
    parser.add_argument("--policy", default="rsis", choices=["rsis", "expert"],
                        help="controller: rsis (CFS planner + tracking) or expert")
    parser.add_argument("--seed", type=int, default=0, help="first episode seed (episodes use seed, seed+1, …)")
    parser.add_argument("--out", type=Path, default=Path("results/demo"), help="output directory")
    parser.add_argument("--no-video", action="store_true", help="skip rendering")
    parser.add_argument("--json", type=Path, default=None, help="also write the summary here")
    add_report_option(parser, "a saved --json summary")
    args = parser.parse_args(argv)
    if args.report is not None:
        print(report(args.report))
        return
    args.out.mkdir(parents=True, exist_ok=True)

    first_step = warm_up(args)
    print(f"time to first step: {first_step:.1f} s (envs built, kernels compiled or loaded; not in the table)")
    runs = {mode: run(mode, args, render_first=not args.no_video) for mode in MODES}
    summary = {mode: summarize(r) for mode, r in runs.items()}
    base = summary["unshielded"]["mean_time_to_success"]
    for s in summary.values():
        s["time_vs_unshielded"] = s["mean_time_to_success"] / base if base == base and base > 0 else float("nan")

    print(f"\nrsis/PickPlace-v0 · policy {args.policy} · human {args.human} ({args.human_model}) · "
          f"{args.episodes} episodes (seeds "
          f"{args.seed}–{args.seed + args.episodes - 1})")
    print(f"{'':14s}" + "".join(f"{c:>22s}" for c in COLUMNS))
    for mode, s in summary.items():
        cells = (f"{s[c]:22.3f}" if isinstance(s[c], float) else f"{s[c]!s:>22s}" for c in COLUMNS)
        print(f"{mode:14s}" + "".join(cells))
    with open(args.out / "table.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["mode", *COLUMNS])
        for mode, s in summary.items():
            writer.writerow([mode, *(s[c] for c in COLUMNS)])
    payload = {"policy": args.policy, "human": args.human, "human_model": args.human_model, "seed": args.seed,
               "time_to_first_step": first_step, **summary}
    (args.out / "summary.json").write_text(json.dumps(payload, indent=2))
    if args.json:
        args.json.write_text(json.dumps(payload, indent=2))
    probe = gym.make("rsis/PickPlace-v0").unwrapped
    d_min, dt = probe.d_min, probe.control_dt
    plot(args.out, runs, d_min, dt, args.human_model)
    written = [args.out / "table.csv", args.out / "summary.json", args.out / "distance.png"]
    if not args.no_video:
        written.append(write_video(args.out, runs, fps=20, dt=dt))
    print("\nwrote " + ", ".join(str(p) for p in written))


if __name__ == "__main__":
    main()
