"""Reproduce Section VII-A / Fig. 10: hold the neutral pose while a human approaches and leaves.

NeutralHold env with the paper's ``t_s = 0.1`` s and ``d_min = 0.2`` m; the human's right hand
waits, goes for the arm at full speed, stays there and leaves (as in Fig. 10); the reference
policy is a PD stabiliser to the neutral pose (the paper's "stabilizing controller"). Runs the
same seeded episode unshielded, with the SSA as the paper implements it (eq. 12–14 at the
samples, switch 13b), with the default sampled-time SSA (worst case over the human bounds) and
with the sampled SSA over a constant-velocity predictor's uncertainty set (eq. 13's Γ̇_H,
``SafeSetShield(predictor=...)``), and writes a three-panel PNG like
Fig. 10 (joint deviation from neutral; minimum distance, shielded solid, unshielded dashed;
shield activity) to ``--out``; prints steps inside d_min for each.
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


def rollout(shield, seed, steps, predicted=False):
    import gymnasium as gym

    import agents
    import rsis_gym  # noqa: F401
    from planners.shielding import shield_env

    human = agents.make_human("approach", hand="right", delay=2.0, approach_time=7.0, retreat_time=6.0,
                              repeat=False)
    env = gym.make("rsis/NeutralHold-v0", human=human, control_dt=0.1, d_min=0.2, max_episode_steps=steps)
    if shield is not None:
        env = shield_env(env, "ssa-predicted" if predicted else "ssa", discretization=shield)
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

    modes = (("unshielded", None, False), ("paper", "paper", False), ("sampled", "sampled", False),
             ("sampled-cv", "sampled", True))
    runs = {name: rollout(shield, args.seed, args.steps, predicted) for name, shield, predicted in modes}
    off, on = runs["unshielded"], runs["paper"]
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(on["t"], on["dev"])
    ax[0].set_ylabel("θ − θ_neutral [rad]\n(SSA as in the paper)")
    ax[1].plot(on["t"], on["dist"], "b-", label="SSA as in the paper")
    ax[1].plot(runs["sampled"]["t"], runs["sampled"]["dist"], "g-", label="SSA sampled (default)")
    ax[1].plot(runs["sampled-cv"]["t"], runs["sampled-cv"]["dist"], "m-", label="SSA sampled, CV predictor")
    ax[1].plot(off["t"], off["dist"], "b--", label="no shield")
    ax[1].axhline(0.2, color="r", lw=0.8, label="d_min")
    ax[1].set_ylabel("min distance [m]")
    ax[1].legend(fontsize=8)
    ax[2].step(on["t"], on["active"].astype(int), where="post", label="as in the paper")
    ax[2].step(runs["sampled"]["t"], runs["sampled"]["active"].astype(int) * 0.9, where="post", label="sampled (×0.9)")
    ax[2].step(runs["sampled-cv"]["t"], runs["sampled-cv"]["active"].astype(int) * 0.8, where="post",
               label="sampled, CV predictor (×0.8)")
    ax[2].set_ylabel("shield active")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(fontsize=8)
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "neutral_hold.png"
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    summary = dict(seed=args.seed, steps=args.steps, png=str(png))
    for name, r in runs.items():
        summary[name] = dict(
            steps_inside_dmin=int(np.sum(r["dist"] < 0.2)),
            contact_steps=int(r["collision"].sum()),
            min_distance=float(r["dist"].min()),
            shield_active_steps=int(r["active"].sum()),
            max_joint_deviation=float(np.abs(r["dev"]).max()),
        )
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
