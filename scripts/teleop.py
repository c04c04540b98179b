"""Human in the loop (paper Section VI-A): move the hands with the keyboard while the robot runs.

Opens MuJoCo's interactive viewer; the robot runs a chosen policy, shielded by the Safe Set
Algorithm unless ``--no-shield``; the session's hand trajectories are recorded for replay
(``agents.make_human("replay", path=...)``). Keys (see :mod:`agents.teleop`):

  ↑/↓ ±x, ←/→ ±y, PageUp/PageDown ±z (numpad 8/2, 4/6, 9/3), Home (numpad 5) switch hand,
  Insert/Delete (numpad +/−) faster/slower, End (numpad 0) hold, numpad 7 home. Close the
  window to stop.

Usage::

    python scripts/teleop.py --task neutral_hold --policy expert --seed 0 --duration 60
    python scripts/teleop.py --no-viewer --keys "UP*10,HOME,LEFT*8" --steps 100   # headless, scripted keys

``--json PATH`` writes the session's numbers (steps, collisions, min distance, recording path).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import rsis_gym
from agents.recording import RecordHuman
from agents.teleop import TeleopHuman, TeleopKeyError, key_code
from planners.human_training import ROBOT_POLICIES
from planners.policies import make_robot_policy
from rsis_gym.cli import HelpFormatter, nonnegative_int, positive_float, positive_int

#: Most control steps ``--keys`` may script (an hour and a half at t_s = 0.05 s).
MAX_SCRIPTED_STEPS = 100_000


def parse_keys(text: str) -> list[int | None]:
    """``"UP*3,HOME,_*5"`` → key codes per control step (``_`` = no key this step).

    Raises:
        argparse.ArgumentTypeError: an unknown key, a repeat count that is not an integer ≥ 1, or
            more than :data:`MAX_SCRIPTED_STEPS` steps in all (checked before any list is built).
    """
    items = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        name, star, count = item.partition("*")
        try:
            n = int(count) if star else 1
        except ValueError:
            n = 0
        if n < 1:
            raise argparse.ArgumentTypeError(f"repeat count of {item!r} must be an integer ≥ 1, as in 'UP*3'")
        try:
            code = None if name == "_" else key_code(name)
        except TeleopKeyError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
        items.append((code, n))
    total = sum(n for _, n in items)
    if total > MAX_SCRIPTED_STEPS:
        raise argparse.ArgumentTypeError(f"the repeat counts add up to {total} steps; at most {MAX_SCRIPTED_STEPS} "
                                         "can be scripted")
    return [code for code, n in items for _ in range(n)]


def build(args):
    env_id = {v: k for k, v in rsis_gym.ENV_IDS.items()}[args.task]
    human = TeleopHuman(step=args.step, level=args.level)
    env = gym.make(env_id, human=human, max_episode_steps=args.steps)  # one long episode
    if not args.no_shield:
        from shields import SafeSetShield

        env = SafeSetShield(env)
    env = RecordHuman(env, source="teleop", generated=args.no_viewer,
                      notes=f"scripts/teleop.py policy={args.policy} shield={not args.no_shield}")
    return env, human


def _draw_targets(viewer, human: TeleopHuman) -> None:
    """Small translucent spheres at the hand targets (the active one brighter)."""
    import mujoco

    targets = human.keys.targets
    scn = viewer.user_scn
    scn.ngeom = 0
    if targets is None:
        return
    for i, p in enumerate(targets):
        if scn.ngeom >= scn.maxgeom:
            break
        rgba = np.array([1.0, 0.8, 0.1, 0.8 if i == human.keys.active else 0.3], dtype=np.float32)
        mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.02, 0, 0]),
                            np.asarray(p, dtype=float), np.eye(3).ravel(), rgba)
        scn.ngeom += 1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--task", default="neutral_hold", choices=sorted(rsis_gym.ENV_IDS.values()), help="task")
    ap.add_argument("--policy", default="expert", choices=ROBOT_POLICIES,
                    help="robot policy (expert: NeutralPD / PickPlaceExpert; zero for planar_reach)")
    ap.add_argument("--no-shield", action="store_true", help="run the robot without the SSA shield")
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="reset seed of the session")
    ap.add_argument("--duration", type=positive_float, default=120.0, help="session length [s of simulated time]")
    ap.add_argument("--steps", type=positive_int, default=None,
                    help="session length in control steps (overrides --duration)")
    ap.add_argument("--step", type=positive_float, default=0.05, help="target displacement per key press [m]")
    ap.add_argument("--level", type=int, default=1, choices=range(4), metavar="{0,1,2,3}", help="initial speed level")
    ap.add_argument("--record", type=Path, default=None, help="recording file (default recordings/teleop_<time>.npz)")
    ap.add_argument("--no-viewer", action="store_true", help="headless: no window, keys from --keys")
    ap.add_argument("--keys", type=parse_keys, default=None, metavar="KEYS",
                    help=f"scripted key presses per step, e.g. 'UP*10,HOME,_*5,LEFT*4' (≤ {MAX_SCRIPTED_STEPS} steps)")
    ap.add_argument("--no-realtime", action="store_true", help="do not pace the loop to real time")
    ap.add_argument("--json", type=Path, default=None, help="write the session summary as JSON")
    args = ap.parse_args(argv)
    if args.policy == "expert" and args.task == "planar_reach":
        args.policy = "zero"
    control_dt = 0.05
    if args.steps is None:
        args.steps = max(1, int(round(args.duration / control_dt)))
    scripted = args.keys or []

    if not args.no_viewer and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise SystemExit("no display (DISPLAY/WAYLAND_DISPLAY unset) for the MuJoCo viewer; "
                         "use --no-viewer --keys ... for a headless session")
    env, human = build(args)
    policy = make_robot_policy(args.policy, env, seed=args.seed)
    obs, _ = env.reset(seed=args.seed)
    base = env.unwrapped
    dt_ctrl = base.control_dt
    viewer = None
    if not args.no_viewer:
        try:
            import mujoco.viewer

            viewer = mujoco.viewer.launch_passive(base.model, base.data, key_callback=human.press)
        except Exception as err:  # no display, no GL
            raise SystemExit(f"could not open the MuJoCo viewer ({type(err).__name__}: {err}); "
                             "use --no-viewer --keys ... for a headless session") from err
        print("teleop keys:\n" + human.keys.help())
    stats = {"steps": 0, "collision_steps": 0, "violation_steps": 0, "min_distance": float("inf"),
             "shield_active_steps": 0}
    try:
        for k in range(args.steps):
            if viewer is not None and not viewer.is_running():
                break
            t0 = time.perf_counter()
            if k < len(scripted) and scripted[k] is not None:
                human.press(scripted[k])
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            stats["steps"] += 1
            stats["collision_steps"] += int(info["collision"])
            stats["violation_steps"] += int(info["violation"])
            stats["shield_active_steps"] += int(info.get("shield_active", False))
            stats["min_distance"] = min(stats["min_distance"], float(info["min_distance"]))
            if viewer is not None:
                with viewer.lock():
                    _draw_targets(viewer, human)
                viewer.sync()
                if not args.no_realtime:
                    time.sleep(max(0.0, dt_ctrl - (time.perf_counter() - t0)))
            if terminated or truncated:
                break
    finally:
        if viewer is not None:
            viewer.close()
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        path = args.record or Path("recordings") / f"teleop_{args.task}_{stamp}.npz"
        rec = env.finish()
        saved = rec.save(path) if rec is not None else None
        env.close()
    summary = {**stats, "task": args.task, "policy": args.policy, "shield": not args.no_shield, "seed": args.seed,
               "keys_pressed": human.pressed, "recording": None if saved is None else str(saved)}
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
