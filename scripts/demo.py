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

Prints the comparison table and writes under ``--out`` (default ``results/demo``):

* ``table.csv`` / ``summary.json`` — the numbers printed;
* ``distance.png`` — minimum robot–hand distance over time in the episode with the closest approach, every mode;
* ``demo.mp4`` — the first episode of every mode rendered side by side (in the order above), each panel
  labelled with its mode and clock.

    python scripts/demo.py [--episodes 5] [--human waypoints|approach|...] [--policy rsis|expert] [--no-video]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import rsis_gym  # noqa: E402, F401 - registers the envs
from planners.policies import make_robot_policy  # noqa: E402
from planners.shielding import shield_env  # noqa: E402
from rsis_gym.cli import positive_int  # noqa: E402
from rsis_gym.evaluation import run_episode, summarize  # noqa: E402

COLUMNS = ["success_rate", "mean_time_to_success", "time_vs_unshielded", "min_distance", "episodes_with_contact",
           "contact_onsets_moving", "violation_steps", "shield_activity", "compute_ms_per_step"]


def make_policy(name: str, env: gym.Env):
    """The controller by name (``rsis`` or ``expert``, built by :func:`planners.policies.make_robot_policy`)."""
    if name not in ("rsis", "expert"):
        raise SystemExit(f"unknown --policy {name!r}; expected 'rsis' or 'expert'")
    return make_robot_policy(name, env)


#: Mode → its shield (:data:`planners.shielding.SHIELDS`).
MODES = {"unshielded": "none", "ssa": "ssa", "ssa-predicted": "ssa-predicted"}


def run(mode: str, args, render_first: bool):
    """All episodes of one mode (a key of :data:`MODES`)."""
    env = gym.make("rsis/PickPlace-v0", human=args.human, render_mode="rgb_array" if render_first else None,
                   render_width=400, render_height=320)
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


def plot(out: Path, runs: dict, d_min: float, dt: float) -> None:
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
    ax.set_ylabel("min distance robot–right hand [m]")
    ax.set_title(f"rsis/PickPlace-v0, the episode with the closest approach (seed {runs['unshielded'][index].seed})")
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


def main(argv=None) -> None:
    import agents

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--episodes", type=positive_int, default=5, help="seeded episodes per mode")
    parser.add_argument("--human", default="waypoints", choices=sorted(agents.HUMANS), metavar="HUMAN",
                        help="registered human agent (waypoints, approach, reach, ...)")
    parser.add_argument("--policy", default="rsis", choices=["rsis", "expert"],
                        help="controller: rsis (CFS planner + tracking) or expert")
    parser.add_argument("--seed", type=int, default=0, help="first episode seed (episodes use seed, seed+1, …)")
    parser.add_argument("--out", type=Path, default=Path("results/demo"), help="output directory")
    parser.add_argument("--no-video", action="store_true", help="skip rendering")
    parser.add_argument("--json", type=Path, default=None, help="also write the summary here")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    runs = {mode: run(mode, args, render_first=not args.no_video) for mode in MODES}
    summary = {mode: summarize(r) for mode, r in runs.items()}
    base = summary["unshielded"]["mean_time_to_success"]
    for s in summary.values():
        s["time_vs_unshielded"] = s["mean_time_to_success"] / base if base == base and base > 0 else float("nan")

    print(f"\nrsis/PickPlace-v0 · policy {args.policy} · human {args.human} · {args.episodes} episodes (seeds "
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
    payload = {"policy": args.policy, "human": args.human, "seed": args.seed, **summary}
    (args.out / "summary.json").write_text(json.dumps(payload, indent=2))
    if args.json:
        args.json.write_text(json.dumps(payload, indent=2))
    probe = gym.make("rsis/PickPlace-v0").unwrapped
    d_min, dt = probe.d_min, probe.control_dt
    plot(args.out, runs, d_min, dt)
    written = [args.out / "table.csv", args.out / "summary.json", args.out / "distance.png"]
    if not args.no_video:
        written.append(write_video(args.out, runs, fps=20, dt=dt))
    print("\nwrote " + ", ".join(str(p) for p in written))


if __name__ == "__main__":
    main()
