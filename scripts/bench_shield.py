"""Benchmark the SSA shield: build U_S and solve eq. (14) per control step; the shield vs SciPy SLSQP.

The states are those of shielded NeutralHold rollouts (6-DOF arm, two hands, the "approach"
human lunging at the arm, a random reference policy) at the steps where the shield is active,
so the numbers are for the case that matters. Build and solve times are the shield's own stage
timers (``ShieldDiagnostics.build_time``: input checks, kinematics, keep-out clipping, safety
indices, rows of U_S, joint-limit interval; ``solve_time``: the check of ``u_ref`` and the
projection, fallback included, whichever path produced ``u``: a KKT-certified closed form or
OSQP, counted in ``path_fractions``; ``stop``: the certified stop's verification of the braking
trajectory, ``filter_total`` all three). States are classified by what SSA concluded
(``ShieldDiagnostics.ssa_status``), before the stop's veto. In the same run, the baseline: SciPy
SLSQP solving what the shield solves at each state, eq. (14) where ``Ω ∩ U_S`` is non-empty and the fallback's
slack QP where it is empty (with the least violation each reaches); and env steps/s shielded vs
unshielded (stepped in alternating blocks).

Usage: ``python scripts/bench_shield.py --seed 0 --steps 2000 --json results/bench_shield.json``
"""

from __future__ import annotations

import argparse
import inspect
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy.optimize import minimize
from tqdm import tqdm

import rsis_gym  # noqa: F401 - registers the envs
from rsis_gym.cli import HelpFormatter, add_report_option, nonnegative_int, positive_int
from shields import SafeSetShield
from shields.joint_limits import joint_limit_interval
from shields.projection import SafeProjection


def _active_states(n: int, seed: int, human_model: str = "hands"):
    """(view, u_ref) pairs of shielded NeutralHold rollouts where the shield was active."""
    out = []
    env = SafeSetShield(gym.make("rsis/NeutralHold-v0", human=dict_human(), human_model=human_model))
    scale = env.unwrapped.action_scale
    episode = 0
    with tqdm(total=n, desc="collecting active states", leave=False) as bar:
        while len(out) < n:
            env.reset(seed=seed + episode)
            env.action_space.seed(seed + episode)
            episode += 1
            for _ in range(200):
                view = env.unwrapped.controller_view()
                action = env.action_space.sample()
                _, _, term, trunc, info = env.step(action)
                if info["shield_active"] and len(out) < n:
                    out.append((view, action * scale))
                    bar.update()
                if term or trunc:
                    break
    return out, env.algorithm


def _env_rates(steps: int, seed: int, human_model: str = "hands", block: int = 50) -> dict:
    """Env steps/s of NeutralHold ("approach" human, random actions), unshielded and shielded.

    The two envs step in alternating blocks of ``block`` steps, so that a change of the machine's
    load during the run affects both rates alike; actions are sampled before timing.
    """
    envs, actions, elapsed = {}, {}, {}
    for name, wrap in (("unshielded", False), ("shielded", True)):
        env = gym.make("rsis/NeutralHold-v0", human="approach", human_model=human_model)
        env = SafeSetShield(env) if wrap else env
        env.reset(seed=seed)
        env.action_space.seed(seed)
        envs[name], actions[name], elapsed[name] = env, [env.action_space.sample() for _ in range(steps)], 0.0
    for start in range(0, steps, block):
        for name, env in envs.items():
            t = time.perf_counter()
            for action in actions[name][start : start + block]:
                *_, term, trunc, _info = env.step(action)
                if term or trunc:
                    env.reset()
            elapsed[name] += time.perf_counter() - t
    return {name: steps / elapsed[name] for name in envs}


def dict_human():
    import agents

    return agents.make_human("approach", hand="both", approach_time=1.0, retreat_time=1.0)


#: The fallback's slack weight ``w`` (relative to ``max(Q)``; the bench's Q is the identity).
SLACK_WEIGHT = inspect.signature(SafeProjection).parameters["slack_weight"].default


def _slsqp_projection(u_ref, G, h, lo, hi):
    """Eq. (14) by SLSQP: ``min ½‖u − u_ref‖²`` s.t. ``G u ≤ h``, ``lo ≤ u ≤ hi``."""
    return minimize(
        lambda u: 0.5 * np.sum((u - u_ref) ** 2), np.clip(u_ref, lo, hi), jac=lambda u: u - u_ref,
        bounds=list(zip(lo, hi)), method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda u: h - G @ u, "jac": lambda u: -G}],
        options=dict(ftol=1e-9, maxiter=200),
    )


def _slsqp_fallback(u_ref, G, h, lo, hi):
    """The shield's fallback QP (``shields/projection.py``, item 2) by SLSQP.

    ``min ½‖u − u_ref‖² + ½ w ‖s‖²`` s.t. ``G u − s ≤ h``, ``s ≥ 0``, ``lo ≤ u ≤ hi``: on the
    states where eq. (14) has no solution this is the problem the shield solves, so the
    baseline times the same work (SLSQP on the infeasible eq. 14 would only time a failure).
    SLSQP gets it in the form it copes with best: slacks scaled to ``t = √w s`` (an identity
    Hessian; with ``s`` itself its QP subproblem reports "incompatible constraints") and a
    stopping tolerance relative to the starting cost (its ``ftol`` is absolute).
    """
    nv, k = len(u_ref), len(h)
    root_w = np.sqrt(SLACK_WEIGHT)
    u0 = np.clip(u_ref, lo, hi)
    z0 = np.concatenate([u0, root_w * np.maximum(G @ u0 - h, 0.0)])
    A = np.hstack([-G, np.eye(k) / root_w])  # h − G u + s ≥ 0

    def cost(z):
        return 0.5 * np.sum((z[:nv] - u_ref) ** 2) + 0.5 * np.sum(z[nv:] ** 2)

    def grad(z):
        return np.concatenate([z[:nv] - u_ref, z[nv:]])

    return minimize(
        cost, z0, jac=grad, bounds=list(zip(lo, hi)) + [(0.0, None)] * k, method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda z: h + A @ z, "jac": lambda z: A}],
        options=dict(ftol=1e-9 * max(1.0, cost(z0)), maxiter=200),
    )


def _ratio(pairs) -> float | None:
    """median(SLSQP time) / median(shield solve time) over ``(shield, SLSQP)`` pairs."""
    if not pairs:
        return None
    return float(np.median([b for _, b in pairs]) / np.median([a for a, _ in pairs]))


def _violation(G, h, u) -> float:
    """``‖(G u − h)⁺‖²``: what the fallback minimises first."""
    return float(np.sum(np.maximum(G @ u - h, 0.0) ** 2))


def report(out: dict) -> str:
    """The Markdown table of a saved ``--json`` result (docs/benchmarks.md)."""

    def us(key: str) -> str:
        return f"{out[key]['median_us']:.0f}"

    build_plus_solve = out["build_plus_solve"]["median_us"]
    target = "met" if build_plus_solve <= 100 else "not met"
    rows = [
        "| per active control step | median [µs] |",
        "|---|---|",
        f"| build U_S (of which kinematics {us('kinematics')}) | {us('build_U_S')} |",
        f"| solve (projection, eq. 14) | {us('solve_shield')} |",
        f"| certified stop (with the fractions it tries) | {us('stop')} |",
        f"| **build + solve** | **{build_plus_solve:.0f}** (target ≤ 100: {target}) |",
        f"| everything (`filter_total`) | {us('filter_total')} |",
        "",
        "| ratio, same process | measured | target |",
        "|---|---|---|",
        f"| SLSQP / shield solve, median | {out['slsqp_over_shield_median']:.1f}× | ≥ 10× |",
    ]
    if "env_shielded_over_unshielded" in out:
        rates = out["env_steps_per_s"]
        rows.append(f"| shielded / unshielded env steps/s | {out['env_shielded_over_unshielded']:.2f} "
                    f"({rates['shielded']:.0f} / {rates['unshielded']:.0f}) | ≥ 0.6 |")
    paths = ", ".join(f"{p} {100 * f:.0f} %" for p, f in sorted(out["path_fractions"].items(), key=lambda kv: -kv[1]))
    model = out.get("human_model", "hands")
    parts = "two hands" if model == "hands" else f"the body ({out['hands']} perceived parts)"
    rows += ["", f"{out['steps']} shield-active states of `{out['robot']}` against {parts} (seed {out['seed']}); "
             f"paths: {paths}."]
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the first rollout (then +1, …)")
    ap.add_argument("--steps", type=positive_int, default=2000, help="shield-active states to time")
    ap.add_argument("--env-steps", type=nonnegative_int, default=300,
                    help="steps for the env steps/s comparison (0: skip)")
    ap.add_argument("--human-model", choices=("hands", "body"), default="hands",
                    help="the paper's two hands, or the articulated body (every part a human part)")
    ap.add_argument("--json", type=Path, default=None, help="write the headline numbers to this JSON file")
    add_report_option(ap)
    args = ap.parse_args(argv)
    if args.report is not None:
        print(report(args.report))
        return
    states, shield = _active_states(args.steps, args.seed, args.human_model)
    robot = shield.robot
    t_kin, t_build, t_solve, t_slsqp, t_total, statuses, paths, diffs = [], [], [], [], [], [], [], []
    t_stop: list[float] = []
    pairs_solved = []  # (shield, SLSQP) solve times where the QP is feasible and both solve it
    fallback_violation = []  # (shield, SLSQP, SLSQP success) on the fallback states
    for view, u_ref in tqdm(states, desc="timing", leave=False):
        # The shield's own stage timers (ShieldDiagnostics.build_time / solve_time), called in
        # rollout order so OSQP warm-starts as it does in an env.
        u, diag = shield.filter(view, u_ref)
        t_build.append(diag.build_time), t_solve.append(diag.solve_time), t_total.append(diag.time)
        t_stop.append(diag.stop_time)
        statuses.append(diag.ssa_status), paths.append(diag.path)
        t0 = time.perf_counter()
        shield._robot_args(view, view.q, view.dq)  # the shield's compiled kinematics (J and J̇)
        t_kin.append(time.perf_counter() - t0)
        if diag.constraint is None:  # no human row: only the joint-limit box, nothing to compare
            t_slsqp.append(np.nan)
            continue
        G, h = diag.constraint
        lo, hi = joint_limit_interval(view.q, view.dq, shield._braking_limits(view.control_dt), view.control_dt)
        t4 = time.perf_counter()
        if diag.ssa_status == "fallback":
            sl = _slsqp_fallback(u_ref, G, h, lo, hi)
        else:
            sl = _slsqp_projection(u_ref, G, h, lo, hi)
        t_slsqp.append(time.perf_counter() - t4)
        if diag.status == "solved" and sl.success:  # u is SSA's (the stop let it through)
            diffs.append(np.linalg.norm(sl.x - u))
            pairs_solved.append((diag.solve_time, t_slsqp[-1]))
        elif diag.ssa_status == "fallback":
            # Least violation reached (m² of predicted φ overshoot): the shield's vs SLSQP's.
            u_sl = np.clip(sl.x[: robot.nq], lo, hi)
            u_ssa = u if diag.status == "fallback" else shield._projection.solve(
                u_ref, G, h, lo, hi, -view.dq / view.control_dt).u
            fallback_violation.append((_violation(G, h, u_ssa), _violation(G, h, u_sl), bool(sl.success)))

    def stat(x):
        x = np.asarray(x) * 1e6
        if x.size == 0:  # e.g. no state with a human row among a few --steps
            return dict(median_us=float("nan"), p99_us=float("nan"))
        return dict(median_us=float(np.median(x)), p99_us=float(np.percentile(x, 99)))

    out = dict(
        robot=robot.name, human_model=args.human_model, hands=len(states[0][0].human.radius), steps=args.steps,
        seed=args.seed,
        kinematics=stat(t_kin), build_U_S=stat(t_build), solve_shield=stat(t_solve),
        solve_shield_solved=stat([t for t, st in zip(t_solve, statuses) if st == "solved"] or [np.nan]),
        solve_shield_fallback=stat([t for t, st in zip(t_solve, statuses) if st == "fallback"] or [np.nan]),
        stop=stat(t_stop), build_plus_solve=stat(np.add(t_build, t_solve)),
        solve_slsqp=stat(np.array(t_slsqp)[~np.isnan(t_slsqp)]),
        # Everything the shield does per step: build, projection and the certified stop.
        filter_total=stat(t_total),
        # The certified stop overrode SSA (braked, or ran part of SSA's input: ShieldDiagnostics.path).
        stop_fraction=sum(p.startswith("certified stop") for p in paths) / len(paths),
        # SLSQP solves what the shield solves: eq. (14) where it has a solution, the fallback's
        # slack QP where it has none (_slsqp_fallback).
        slsqp_over_shield_median=_ratio([(a, b) for a, b in zip(t_solve, t_slsqp) if not np.isnan(b)]),
        slsqp_over_shield_median_fallback=_ratio([(a, b) for a, b, st in zip(t_solve, t_slsqp, statuses)
                                                if st == "fallback" and not np.isnan(b)]),
        slsqp_fallback_success_fraction=(float(np.mean([ok for *_, ok in fallback_violation]))
                                         if fallback_violation else None),
        fallback_violation_median_shield_vs_slsqp=(
            [float(np.median([a for a, _, _ in fallback_violation])),
             float(np.median([b for _, b, _ in fallback_violation]))] if fallback_violation else None
        ),
        # Only the states where U_S ∩ box is non-empty and both solvers solve eq. (14).
        slsqp_over_shield_median_solved=_ratio(pairs_solved),
        solved_fraction=statuses.count("solved") / len(statuses),
        fallback_fraction=statuses.count("fallback") / len(statuses),
        # SSA accepted the reference and only the stop acted.
        ssa_inactive_fraction=statuses.count("inactive") / len(statuses),
        # What produced u (ShieldDiagnostics.path): "box projection", "active set" and "slack
        # certificate" are KKT-certified solutions, OSQP not called (shields/projection.py).
        path_fractions={p: paths.count(p) / len(paths) for p in sorted(set(paths))},
        max_solution_difference_vs_slsqp=float(np.max(diffs)) if diffs else None,
    )
    if args.env_steps:
        rates = _env_rates(args.env_steps, args.seed, args.human_model)
        out["env_steps_per_s"] = rates
        out["env_shielded_over_unshielded"] = rates["shielded"] / rates["unshielded"]
    print(json.dumps(out, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
