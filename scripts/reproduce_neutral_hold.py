"""Reproduce Section VII-A / Fig. 10: hold the neutral pose while a human reaches in and leaves.

The paper's setting: ``rsis/NeutralHold-v0`` with ``t_s = 0.1`` s and ``d_min = 0.2`` m, a PD
stabiliser to the neutral pose as the reference (the paper's "stabilizing controller"), and a
human subject who reaches for the arm, stays, and leaves. Here the subject is
:class:`agents.ReachHuman`: after ``--delay`` s the right hand reaches for the arm's closest point
along a minimum-jerk profile of ``--duration`` s (human-like, peak speed ≈ 0.8 m/s), stays
``--dwell`` s and returns; ``--human approach`` instead lunges at the bounds (1.6 m/s, 6 m/s²).
The same seeded episode runs unshielded, under the default shield (``ssa``: sampled SSA and the
certified stop, worst case over the human bounds), and under SSA as the paper implements it
(``paper``: eq. 12–14 at the samples with the switch 13b, with parameters that pass its
continuous-time feasibility condition, :data:`PAPER_PARAMS`). The PNG has the paper's panels
(joint deviation from neutral; minimum distance, shielded solid, unshielded dashed; φ; shield
on/off), and ``--json`` the numbers and the Fig. 10 checks for ``ssa``:

* ``off_while_far``: the shield is inactive on every step while the hand rests at home (before the
  reach, and from 2 s after it is back);
* ``on_only_near``: every active step lies between the reach's start and 2 s after the hand is back;
* ``return_time_s``: seconds from the hand leaving (its return starts) until every joint is back
  within 0.05 rad of neutral for good (target ≤ 2 s);
* ``steps_inside_d_min``: steps with ``min_distance < d_min`` (target 0).

Usage: ``python scripts/reproduce_neutral_hold.py --out results --json results/fig10.json``
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from rsis_gym.cli import HelpFormatter, add_report_option, positive_float, positive_int

os.environ.setdefault("MPLBACKEND", "Agg")

#: The paper's Section VII-A setting.
CONTROL_DT, D_MIN = 0.1, 0.2
#: Joint deviation [rad] that counts as back at neutral, and the time [s] allowed for it.
NEUTRAL_TOLERANCE, RETURN_TARGET = 0.05, 2.0
#: Index parameters of the ``paper`` run: the paper's set needs its continuous-time feasibility
#: condition, which the default (sampled) parameters do not pass (``shields.check_feasibility``).
PAPER_PARAMS = dict(k_phi=0.8, D_offset=0.1, eta=0.1)
#: Seconds after the hand is home again from which the shield must be off.
SETTLE = 2.0


def pd_action(env, kp=20.0, kd=8.0):
    """The paper's stabilising controller: PD to the neutral pose, as a normalised action."""
    view = env.unwrapped.controller_view()
    robot = env.unwrapped.robot
    u = kp * (robot.neutral - view.q) - kd * view.dq
    return np.clip(u / env.unwrapped.action_scale, -1, 1).astype(np.float32)


def make_human(args):
    """The Fig. 10 subject (``reach``) or the bounds' lunge (``approach``), one cycle."""
    import agents

    if args.human == "reach":
        return agents.make_human("reach", hand="right", delay=args.delay, duration=args.duration, dwell=args.dwell)
    return agents.make_human("approach", hand="right", delay=args.delay, approach_time=args.duration + args.dwell,
                             retreat_time=args.duration, repeat=False)


def rollout(mode: str, args) -> dict:
    """One episode; per step: time, joint deviation, distance, φ, shield activity, contact."""
    import gymnasium as gym

    import rsis_gym  # noqa: F401
    from shields import SafeSetShield

    env = gym.make("rsis/NeutralHold-v0", human=make_human(args), control_dt=CONTROL_DT, d_min=D_MIN,
                   max_episode_steps=args.steps)
    if mode == "ssa":
        env = SafeSetShield(env, timing=False)
    elif mode == "paper":
        env = SafeSetShield(env, timing=False, discretization="paper", **PAPER_PARAMS)
    env.reset(seed=args.seed)
    rec: dict[str, list] = dict(t=[], dev=[], dist=[], phi=[], active=[], collision=[], status=[])
    for k in range(args.steps):
        *_, terminated, truncated, info = env.step(pd_action(env))
        view = env.unwrapped.controller_view()
        rec["t"].append((k + 1) * CONTROL_DT)
        rec["dev"].append(view.q - env.unwrapped.robot.neutral)
        rec["dist"].append(info["min_distance"])
        rec["phi"].append(info.get("shield_phi", np.nan))
        rec["active"].append(bool(info.get("shield_active", False)))
        rec["collision"].append(bool(info["collision"]))
        rec["status"].append(info.get("shield_status", ""))
        if terminated or truncated:
            break
    env.close()
    return {k: np.asarray(v) for k, v in rec.items()}


def fig10_checks(run: dict, args) -> dict:
    """The Fig. 10 numbers of one shielded run (module doc)."""
    t, active = run["t"], run["active"]
    reach_start = args.delay
    leave = args.delay + args.duration + args.dwell  # the hand starts back
    home = leave + args.duration
    far = (t <= reach_start) | (t >= home + SETTLE)
    on = t[active]
    back = np.abs(run["dev"]).max(axis=1) <= NEUTRAL_TOLERANCE
    # The first step after which every joint stays within the tolerance.
    away = np.flatnonzero(~back)
    settled = t[away[-1] + 1] if len(away) and away[-1] + 1 < len(t) else (t[0] if not len(away) else np.inf)
    return_time = float(max(settled - leave, 0.0))
    return dict(
        off_while_far=bool(not active[far].any()),
        on_only_near=bool(((on >= reach_start) & (on <= home + SETTLE)).all()),
        first_active_s=float(on[0]) if len(on) else None,
        last_active_s=float(on[-1]) if len(on) else None,
        hand_leaves_s=leave,
        return_time_s=return_time if np.isfinite(return_time) else None,
        returned_within_target=bool(return_time <= RETURN_TARGET),
        steps_inside_d_min=int(np.sum(run["dist"] < D_MIN)),
    )


def plot(runs: dict, args, png: Path) -> None:
    """The paper's panels for the default shield, the unshielded distance dashed."""
    import matplotlib.pyplot as plt

    ssa, off = runs["ssa"], runs["unshielded"]
    fig, ax = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    ax[0].plot(ssa["t"], ssa["dev"])
    ax[0].set_ylabel("θ − θ_neutral [rad]")
    ax[0].set_title(f"Fig. 10 (NeutralHold, t_s = {CONTROL_DT} s, d_min = {D_MIN} m, human: {args.human})")
    ax[1].plot(ssa["t"], ssa["dist"], "g-", label="default shield")
    if "paper" in runs:
        ax[1].plot(runs["paper"]["t"], runs["paper"]["dist"], "b-", lw=0.8, label="SSA as in the paper")
    ax[1].plot(off["t"], off["dist"], "k--", label="no shield")
    ax[1].axhline(D_MIN, color="r", lw=0.8, label="d_min")
    ax[1].set_ylabel("min distance [m]")
    ax[1].legend(fontsize=8, loc="upper right")
    ax[2].plot(ssa["t"], ssa["phi"], "g-")
    ax[2].axhline(0.0, color="k", lw=0.5)
    ax[2].set_ylabel("max φ [m²]")
    ax[3].step(ssa["t"], ssa["active"].astype(int), where="post", color="g", label="default shield")
    if "paper" in runs:
        ax[3].step(runs["paper"]["t"], runs["paper"]["active"].astype(int) * 0.9, where="post", color="b", lw=0.8,
                   label="as in the paper (×0.9)")
    ax[3].set_ylabel("shield active")
    ax[3].set_xlabel("t [s]")
    ax[3].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


RUN_LABELS = {
    "unshielded": "no shield",
    "ssa": "default shield",
    "paper": 'SSA as in the paper (`discretization="paper"`, `k_φ` 0.8)',
}


def fig10_table(summaries: list[dict]) -> str:
    """The Markdown table of saved ``--json`` summaries, one row per run (docs/permissive_shield.md)."""

    def yes(flag) -> str:
        return "–" if flag is None else ("yes" if flag else "no")

    rows = ["| run | steps inside d_min | min distance [m] | contact steps | shield active steps "
            "| off while the hand rests | on only while it is near "
            "| back within 0.05 rad of neutral after the hand leaves |",
            "|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        for mode, label in RUN_LABELS.items():
            if mode not in s:
                continue
            r, f = s[mode], s[mode].get("fig10")
            if f is None:
                active, off, near, back = "–", None, None, "–"
            else:
                span = f" (t = {f['first_active_s']:.1f}–{f['last_active_s']:.1f} s)" if f["first_active_s"] else ""
                active = f"{r['shield_active_steps']}{span}"
                off, near = f["off_while_far"], f["on_only_near"]
                back = "never" if f["return_time_s"] is None else f"{f['return_time_s']:.1f} s"
            rows.append(f"| {label}, `{s['human']}` | {r['steps_inside_d_min']} | {r['min_distance']:+.3f} "
                        f"| {r['contact_steps']} | {active} | {yes(off)} | {yes(near)} | {back} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--seed", type=int, default=0, help="episode seed")
    ap.add_argument("--steps", type=positive_int, default=150, help="control steps of 0.1 s")
    ap.add_argument("--human", choices=["reach", "approach"], default="reach",
                    help="reach: minimum-jerk reach (the paper's subject); approach: a lunge at the bounds "
                         "(default reach)")
    ap.add_argument("--delay", type=positive_float, default=2.0, help="seconds before the reach")
    ap.add_argument("--duration", type=positive_float, default=1.0,
                    help="seconds of the reach and of the return")
    ap.add_argument("--dwell", type=positive_float, default=6.0, help="seconds the hand stays")
    ap.add_argument("--no-paper", action="store_true", help="skip the paper's discretisation")
    ap.add_argument("--out", type=Path, default=Path("results"), help="directory of the PNG")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers here")
    add_report_option(ap, "saved --json summaries", many=True)
    args = ap.parse_args(argv)
    if args.report:
        print(fig10_table(args.report))
        return 0

    modes = ["unshielded", "ssa"] + ([] if args.no_paper else ["paper"])
    runs = {mode: rollout(mode, args) for mode in modes}
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "neutral_hold.png"
    plot(runs, args, png)
    summary: dict = dict(seed=args.seed, steps=args.steps, human=args.human, delay=args.delay,
                         duration=args.duration, dwell=args.dwell, png=str(png))
    for name, run in runs.items():
        summary[name] = dict(
            steps_inside_d_min=int(np.sum(run["dist"] < D_MIN)),
            contact_steps=int(run["collision"].sum()),
            min_distance=float(run["dist"].min()),
            shield_active_steps=int(run["active"].sum()),
            stop_steps=int(np.sum(run["status"] == "stop")),
            max_joint_deviation=float(np.abs(run["dev"]).max()),
            final_joint_deviation=float(np.abs(run["dev"][-1]).max()),
        )
    for name in modes[1:]:
        summary[name]["fig10"] = fig10_checks(runs[name], args)
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
