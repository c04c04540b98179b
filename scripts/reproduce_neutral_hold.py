"""Reproduce Section VII-A / Fig. 10: hold the neutral pose while a human approaches and leaves.

NeutralHold env, ``control_dt = 0.1`` s, ``d_min = 0.2`` m, "approach" human; reference policy is
a PD stabiliser to the neutral pose. Runs shielded and unshielded with the same seed and writes a
three-panel PNG (joint deviation, min distance shielded solid / unshielded dashed, shield
activity) to ``--out``; prints steps inside d_min with and without the shield.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")


def pd_action(env, kp=20.0, kd=8.0):
    view = env.unwrapped.controller_view()
    robot = env.unwrapped.robot
    u = kp * (robot.neutral - view.q) - kd * view.dq
    return np.clip(u / env.unwrapped.action_scale, -1, 1).astype(np.float32)


def rollout(shielded, seed, steps):
    import gymnasium as gym

    import rsis_gym  # noqa: F401
    from shields import SafeSetShield

    env = gym.make("rsis/NeutralHold-v0", human="approach", control_dt=0.1, d_min=0.2)
    if shielded:
        env = SafeSetShield(env)
    env.reset(seed=seed)
    rec = dict(t=[], dev=[], dist=[], active=[], collision=[])
    for k in range(steps):
        *_, term, trunc, info = env.step(pd_action(env))
        view = env.unwrapped.controller_view()
        rec["t"].append((k + 1) * 0.1)
        rec["dev"].append(view.q - env.unwrapped.robot.neutral)
        rec["dist"].append(info["min_distance"])
        rec["active"].append(bool(info.get("shield_active", False)))
        rec["collision"].append(bool(info["collision"]))
        if term or trunc:
            break
    return {k: np.asarray(v) for k, v in rec.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    import matplotlib.pyplot as plt

    on, off = rollout(True, args.seed, args.steps), rollout(False, args.seed, args.steps)
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(on["t"], on["dev"])
    ax[0].set_ylabel("θ − θ_neutral [rad]")
    ax[1].plot(on["t"], on["dist"], "b-", label="shielded")
    ax[1].plot(off["t"], off["dist"], "b--", label="unshielded")
    ax[1].axhline(0.2, color="r", lw=0.8, label="d_min")
    ax[1].set_ylabel("min distance [m]")
    ax[1].legend()
    ax[2].step(on["t"], on["active"].astype(int), where="post")
    ax[2].set_ylabel("shield active")
    ax[2].set_xlabel("t [s]")
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "neutral_hold.png"
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    summary = dict(
        seed=args.seed,
        steps_inside_dmin_shielded=int(np.sum(on["dist"] < 0.2)),
        steps_inside_dmin_unshielded=int(np.sum(off["dist"] < 0.2)),
        collisions_shielded=int(on["collision"].sum()),
        collisions_unshielded=int(off["collision"].sum()),
        min_distance_shielded=float(on["dist"].min()),
        min_distance_unshielded=float(off["dist"].min()),
        shield_active_steps=int(on["active"].sum()),
        png=str(png),
    )
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
