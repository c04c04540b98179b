r"""Convert a motion-capture clip (BVH) into a replayable recording of the body's hands (:mod:`agents.mocap`).

The clip's arms are retargeted onto the articulated human of ``human_model="body"`` in the
chosen env (its shoulders, segment lengths, reach and human-motion bounds) and saved as an
``.npz`` recording that ``agents.make_human("replay", path=...)`` plays back. Needs the
optional extra ``mocap`` (pybvh).

Usage::

    python scripts/import_bvh.py clip.bvh --out recordings/clip.npz            # cm, Y up (BVH's usual)
    python scripts/import_bvh.py clip.bvh --unit m --up +z --time-scale auto
    python scripts/import_bvh.py pick_place_reach_body.bvh --generated         # the shipped clip
    python -c "import agents; h = agents.make_human('replay', path='recordings/clip.npz')"
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym

import rsis_gym
from rsis_gym.cli import HelpFormatter, nonnegative_int, positive_float

#: Tasks whose env has the body (planar_reach refuses it).
BODY_TASKS = ("neutral_hold", "pick_place")


def _time_scale(text: str) -> float | str:
    return text if text == "auto" else positive_float(text)


def _joint(text: str) -> tuple[str, str]:
    role, sep, name = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected ROLE=NAME (e.g. left_wrist=LeftHand), got {text!r}")
    return role, name


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("bvh", type=Path, help="BVH file (a bare name that is not a file names a shipped clip)")
    parser.add_argument("--out", type=Path, default=None, help="output .npz (default recordings/<clip>.npz)")
    parser.add_argument("--task", default="pick_place", choices=BODY_TASKS, help="env task the recording is for")
    parser.add_argument("--unit", default="cm", help="length unit of the file: m, cm, mm, in, or metres per unit")
    parser.add_argument("--up", default="+y", choices=["+x", "-x", "+y", "-y", "+z", "-z"], help="the clip's up axis")
    parser.add_argument("--sides", default="names", choices=["names", "anatomical"],
                        help="names: the clip's left arm drives left_hand (a mirror image); "
                        "anatomical: its right arm")
    parser.add_argument("--method", default="segments", choices=["segments", "scale"],
                        help="segments: the clip's segment directions with our lengths; "
                        "scale: the wrist scaled by the arm-length ratio")
    parser.add_argument("--time-scale", type=_time_scale, default=1.0,
                        help="playback speed (> 1 faster), or 'auto' to slow a clip down to the env's speed bound")
    parser.add_argument("--joint", type=_joint, action="append", default=[], metavar="ROLE=NAME",
                        help="clip joint for a role (left_/right_ + shoulder, elbow, wrist); repeatable")
    parser.add_argument("--generated", action="store_true", help="label the recording synthetic (no person's motion)")
    parser.add_argument("--seed", type=nonnegative_int, default=None, help="env seed to store in the metadata")
    parser.add_argument("--json", type=Path, default=None, help="write a summary of the conversion as JSON")
    args = parser.parse_args(argv)

    from agents import mocap

    try:
        clip = mocap.load_bvh(args.bvh, unit=float(args.unit) if _is_number(args.unit) else args.unit)
        env_id = {v: k for k, v in rsis_gym.ENV_IDS.items()}[args.task]
        env = gym.make(env_id, human_model="body")
        body, spec = mocap.env_body(env)
        env.close()
        rec = mocap.retarget(clip, body, spec, up=args.up, joints=dict(args.joint) or None, sides=args.sides,
                             method=args.method, time_scale=args.time_scale, generated=args.generated, seed=args.seed)
    except (FileNotFoundError, mocap.MocapError) as err:
        parser.exit(1, f"{parser.prog}: error: {err}\n")
    out = args.out or Path("recordings") / f"{clip.path.stem}.npz"
    path = rec.save(out)
    summary = {"path": str(path), "clip": str(clip.path), "task": args.task, "steps": rec.n_steps,
               "duration_s": rec.duration, "max_speed": rec.max_speed, "notes": rec.metadata.notes}
    print(f"{path}: {rec.n_steps} steps ({rec.duration:.1f} s), max speed {rec.max_speed:.2f} m/s\n"
          f"{rec.metadata.notes}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return summary


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


if __name__ == "__main__":
    main()
