"""Long-term planners on one problem: CFS vs SQP (SLSQP) vs IPOPT (paper Section VII-B).

The 6-DOF arm (``lrmate200id7l``) moves its tool across the table in T = 2 s (a linear joint-space
reference between two IK poses) while a sphere (a hand, r = 0.06 m) moves at constant velocity
across its path; d_min = 0.05 m plus a long-term margin of 0.05 m. Every solver gets the *same*
:class:`planners.TrajectoryProblem` (cost, bounds, velocity rows, collision constraints and their
analytic gradients) and the same start (the colliding reference). For each horizon h (t_s = T/h;
the paper used h ≤ 6 and reports CFS 0.341 s, SQP 3.726 s, ITP 2.384 s) it prints the median
solve time, iterations, final cost (median over the scenarios that solver ran), the largest cost
gap to CFS on the same scenario, max constraint violation, how many solves converged (``ok``), and
CFS's split into convexification (constraint values + Jacobians + QP rows), QP (the QP solver CFS
picked, named in the row: DAQP or OSQP, with its workspace lookup) and the rest (feasibility and
cost of each iterate, bookkeeping), with its time per iteration: at small h, CFS's time is
iterations × per-iteration cost, not a fixed overhead.
The cost target (within 5 %) is checked where both CFS and the other solver converged; a solver
stopped by its iteration limit counts as not ``ok`` and its time is a lower bound.

Stopping rules (printed with the table): CFS stops when the descent of J between two feasible
iterates is at most ``cost_tolerance`` (10⁻³) of J or the step is at most ``step_tolerance``
(10⁻⁴ rad) — the paper's "descent of cost is small"; SLSQP at its ``ftol`` (10⁻⁶), IPOPT at
``tol`` (10⁻⁶) and ``constr_viol_tol``. So that the looser CFS rule is visible, every scenario is
also solved by a fully converged CFS (``cost_tolerance`` 10⁻¹², not timed in the table) and the
CFS row reports its largest cost gap to that solution (``vs converged``).

Solvers: ``cfs`` (QP by DAQP or OSQP, chosen by size: ``qp_solver="auto"``; persistent workspace),
``slsqp`` (SciPy, BFGS), ``ipopt`` (CasADi, L-BFGS: the standard choice with first derivatives only)
and ``ipopt-h`` (IPOPT with the exact cost Hessian and zero constraint curvature — the second-order
information CFS uses). IPOPT's ``nlpsol`` construction time is *not* counted in its solve time
(reported separately).

For h > 20, SLSQP and IPOPT (L-BFGS) take 5–30 s per solve, so by default they run on only
``--slow-trials`` of the scenarios (CFS and ``ipopt-h`` run on all; ratios use the same scenarios).

Usage: ``python scripts/bench_planners.py --seed 0 --trials 5 --horizons 6 20 50 --json results/bench_planners.json``
"""

from __future__ import annotations

import os

# Single-threaded BLAS for every solver (like for like; a busy-waiting OpenBLAS pool on a shared
# machine slows SLSQP's small dense solves several-fold). Must precede the NumPy import.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from planners import CFS, IPOPT, SLSQP, HumanPrediction, TrajectoryProblem  # noqa: E402
from planners.ik import solve_ik  # noqa: E402
from rsis_gym.cli import HelpFormatter, add_report_option, nonnegative_int, positive_int  # noqa: E402
from rsis_gym.robot import RobotModel  # noqa: E402

DURATION = 2.0  # T [s]
D_MIN = 0.05
MARGIN = 0.05
HAND_RADIUS = 0.06


def make_problem(robot: RobotModel, h: int, rng: np.random.Generator) -> TrajectoryProblem:
    """One random crossing scenario whose straight reference collides and whose start is clear."""
    for _ in range(100):
        a = np.array([rng.uniform(0.40, 0.60), rng.uniform(-0.45, -0.25), rng.uniform(0.20, 0.35)])
        b = np.array([rng.uniform(0.40, 0.60), rng.uniform(0.25, 0.45), rng.uniform(0.20, 0.35)])
        qa = solve_ik(robot, a, robot.neutral, raise_on_failure=False)
        qb = solve_ik(robot, b, qa, raise_on_failure=False)
        ts = DURATION / h
        ref = np.linspace(qa, qb, h + 1)
        t = np.arange(h + 1) * ts
        t_cross = rng.uniform(0.4, 0.6) * DURATION
        k = int(round(t_cross / ts))
        crossing = robot.frame_position(ref[k], "robot/tcp") + rng.uniform(-0.03, 0.03, 3)
        heading = rng.uniform(-0.5, 0.5) + (np.pi if rng.random() < 0.5 else 0.0)  # mostly along ±x
        velocity = rng.uniform(0.3, 0.5) * np.array([np.cos(heading), np.sin(heading), 0.0])
        pos = crossing + (t - k * ts)[:, None] * velocity
        pred = HumanPrediction(pos[:, None], np.array([HAND_RADIUS]), ("obstacle",))
        problem = TrajectoryProblem(robot, ref, ts, pred, d_min=D_MIN, margin=MARGIN, w1=1.0, w2=1e-3)
        g = problem.linearize(problem.initial_guess()).values  # steps 1…h
        # The reference collides in the middle; its start and end are clear.
        if g.min() < -0.02 and g[0].min() > 0.05 and g[-1].min() > 0.05:
            return problem
    raise RuntimeError("could not draw a crossing scenario")


def converged_cfs() -> CFS:
    """CFS run to convergence (reference for the default CFS's early stop)."""
    return CFS(cost_tolerance=1e-12, step_tolerance=1e-10, max_iterations=300)


def stopping_rules(objs: dict) -> str:
    """One line per solver: what ends its iterations."""
    cfs = objs["cfs"].options
    ipopt = objs["ipopt"]
    return (f"stopping rules: cfs |ΔJ| ≤ {cfs.cost_tolerance:g}·J between feasible iterates or step ≤ "
            f"{cfs.step_tolerance:g} rad (≤ {cfs.max_iterations} QPs); slsqp ftol {objs['slsqp'].ftol:g}; "
            f"ipopt/ipopt-h tol {ipopt.tol:g}, constr_viol_tol {ipopt.constr_viol_tol:g}")


def solvers():
    return {
        "cfs": CFS(),
        "slsqp": SLSQP(ftol=1e-6),
        "ipopt": IPOPT(tol=1e-6),
        "ipopt-h": IPOPT(tol=1e-6, hessian="cost"),
    }


def summarise(rows: list[dict], cfs_rows: list[dict]) -> dict:
    times = np.array([r["time"] for r in rows])
    gap = np.array([r["cost"] / cfs_rows[r["scenario"]]["cost"] - 1.0 for r in rows])
    both = np.array([r["converged"] and cfs_rows[r["scenario"]]["converged"] for r in rows])
    out = {
        "time_median_s": float(np.median(times)),
        "time_max_s": float(times.max()),
        "iterations_median": float(np.median([r["iterations"] for r in rows])),
        "cost_median": float(np.median([r["cost"] for r in rows])),
        "cost_gap_to_cfs_max": float(np.abs(gap).max()),
        "cost_gap_to_cfs_max_converged": float(np.abs(gap[both]).max()) if both.any() else None,
        "max_violation": float(max(r["violation"] for r in rows)),
        "converged": int(sum(r["converged"] for r in rows)),
        "trials": len(rows),
    }
    if "converged_cost" in rows[0]:
        out["cost_gap_to_converged_max"] = float(max(r["cost"] / r["converged_cost"] - 1.0 for r in rows))
        out["converged_iterations_median"] = float(np.median([r["converged_iterations"] for r in rows]))
    if "convexify" in rows[0]:
        out["convexify_median_s"] = float(np.median([r["convexify"] for r in rows]))
        out["qp_median_s"] = float(np.median([r["qp"] for r in rows]))
        # What is neither: each iterate's feasibility and cost, bookkeeping, Python around the two.
        out["other_median_s"] = float(np.median([r["time"] - r["convexify"] - r["qp"] for r in rows]))
        out["per_iteration_median_s"] = float(np.median([r["time"] / max(r["iterations"], 1) for r in rows]))
        out["qp_solvers"] = sorted({r["qp_solver"] for r in rows})
    if "setup" in rows[0]:
        out["setup_median_s"] = float(np.median([r["setup"] for r in rows]))
    return out


def report(out: dict) -> str:
    """The Markdown table of a saved ``--json`` result (docs/benchmarks.md)."""

    def ms(r: dict | None) -> str:
        if r is None:
            return "–"
        t = r["time_median_s"]
        return f"{t:.1f} s" if t >= 1 else f"{1e3 * t:.1f} ms"

    rows = ["| h | CFS (QP solver) | SLSQP | IPOPT | IPOPT exact Hessian | CFS iterations "
            "| CFS speed-up vs SLSQP | vs IPOPT-h |", "|---|---|---|---|---|---|---|---|"]
    for h, res in out["results"].items():
        cfs, speed = res["cfs"], out["speedup"][h]

        def ratio(name: str) -> str:
            return f"{speed[name]['median_ratio']:.1f}×" if name in speed else "–"

        rows.append(f"| {h} | {ms(cfs)} ({', '.join(q.upper() for q in cfs['qp_solvers'])}) | {ms(res.get('slsqp'))} "
                    f"| {ms(res.get('ipopt'))} | {ms(res.get('ipopt-h'))} | {cfs['iterations_median']:.0f} "
                    f"| {ratio('slsqp')} | {ratio('ipopt-h')} |")
    cfg = out["config"]
    rows += ["", f"{cfg['trials']} scenarios per h (seed {cfg['seed']}), `{cfg['robot']}`; median solve times; "
             f"targets per h: `{json.dumps(out['targets'])}`."]
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the random scenarios")
    ap.add_argument("--trials", type=positive_int, default=5, help="random scenarios per horizon")
    ap.add_argument("--horizons", type=positive_int, nargs="+", default=[6, 20, 50],
                    help="horizons h (time steps over T = 2 s)")
    ap.add_argument("--solvers", nargs="+", default=["cfs", "slsqp", "ipopt", "ipopt-h"],
                    choices=["cfs", "slsqp", "ipopt", "ipopt-h"], help="solvers to compare (cfs always runs)")
    ap.add_argument("--slow-trials", type=nonnegative_int, default=2,
                    help="for h > 20, scenarios on which slsqp and ipopt (L-BFGS) run (they take 5-30 s per solve)")
    ap.add_argument("--json", type=Path, default=None, help="write the headline numbers here")
    add_report_option(ap)
    args = ap.parse_args(argv)
    if args.report is not None:
        print(report(args.report))
        return 0
    if "cfs" not in args.solvers:
        args.solvers = ["cfs", *args.solvers]
    robot = RobotModel.load("lrmate200id7l")
    rng = np.random.default_rng(args.seed)
    problems = {h: [make_problem(robot, h, rng) for _ in range(args.trials)] for h in args.horizons}
    results: dict[int, dict[str, list[dict]]] = {h: {s: [] for s in args.solvers} for h in args.horizons}
    t_start = time.perf_counter()
    def runs(h, i, name):
        return not (h > 20 and name in ("slsqp", "ipopt") and i >= args.slow_trials)

    total = sum(runs(h, i, s) for h in args.horizons for i in range(args.trials) for s in args.solvers)
    with tqdm(total=total, desc="solves", file=sys.stderr) as bar:
        for h in args.horizons:
            objs = solvers()  # one CFS per horizon: its OSQP workspace is reused across trials
            reference = converged_cfs()
            for i, problem in enumerate(problems[h]):
                for name in args.solvers:
                    if not runs(h, i, name):
                        continue
                    res = objs[name].solve(problem)
                    row = dict(scenario=i, time=res.solve_time, iterations=res.iterations, cost=res.cost,
                               violation=res.max_violation, converged=res.converged and res.feasible)
                    if name == "cfs":
                        row.update(convexify=res.convexify_time, qp=res.qp_time, qp_solver=res.qp_solver)
                        full = reference.solve(problem)
                        row.update(converged_cost=full.cost, converged_iterations=full.iterations)
                    if name.startswith("ipopt"):
                        row["setup"] = objs[name].setup_time
                    results[h][name].append(row)
                    bar.update()
    table = {h: {s: summarise(results[h][s], results[h]["cfs"]) for s in args.solvers} for h in args.horizons}

    print(f"\nlrmate200id7l, sphere crossing the path, T = {DURATION} s, d_min = {D_MIN} m + margin {MARGIN} m, "
          f"{args.trials} scenarios per h (seed {args.seed})\n")
    head = f"{'h':>3} {'solver':>8} {'median ms':>10} {'iters':>6} {'cost':>9} {'Δcost':>8} {'max viol':>9} {'ok':>5}"
    print(head + "   CFS split convexify / QP (solver) / other, per iteration; cost gap to a converged CFS")
    print("-" * (len(head) + 88))
    for h in args.horizons:
        for s in args.solvers:
            r = table[h][s]
            line = (f"{h:>3} {s:>8} {1e3 * r['time_median_s']:>10.1f} {r['iterations_median']:>6.0f} "
                    f"{r['cost_median']:>9.4f} {100 * r['cost_gap_to_cfs_max']:>7.3f}% {r['max_violation']:>9.1e} "
                    f"{r['converged']:>2}/{r['trials']:<2}")
            if s == "cfs":
                line += (f"   {1e3 * r['convexify_median_s']:.2f} / {1e3 * r['qp_median_s']:.2f} "
                         f"({','.join(r['qp_solvers'])}) / "
                         f"{1e3 * r['other_median_s']:.2f} ms, {1e3 * r['per_iteration_median_s']:.3f} ms; "
                         f"vs converged {100 * r['cost_gap_to_converged_max']:+.3f}% "
                         f"({r['converged_iterations_median']:.0f} it)")
            if "setup_median_s" in r:
                line += f"   (nlpsol build {1e3 * r['setup_median_s']:.0f} ms, not counted)"
            print(line)
    ratios = {}
    print("\n" + stopping_rules(solvers()))
    print("\nspeed-up of CFS (ratio of median solve times on the same scenarios, and the smallest per-scenario ratio):")
    for h in args.horizons:
        ratios[h] = {}
        cfs_t = np.array([r["time"] for r in results[h]["cfs"]])
        for s in args.solvers:
            if s == "cfs":
                continue
            t = np.array([r["time"] for r in results[h][s]])
            same = cfs_t[[r["scenario"] for r in results[h][s]]]  # CFS on the same scenarios
            ratios[h][s] = {"median_ratio": float(np.median(t) / np.median(same)), "min_ratio": float((t / same).min())}
            r = ratios[h][s]
            print(f"  h = {h:>2}: {s:>8} / cfs = {r['median_ratio']:7.1f}×  (min {r['min_ratio']:.1f}×)")
    checks = {}
    for h in args.horizons:
        r = ratios[h]
        gaps = [table[h][s]["cost_gap_to_cfs_max_converged"] for s in args.solvers]
        same = all(g is None or g <= 0.05 for g in gaps)  # where both converged
        feas = all(table[h][s]["max_violation"] <= 1e-4 for s in args.solvers)
        checks[h] = {
            "cfs_10x_slsqp": bool(r.get("slsqp", {}).get("median_ratio", np.inf) >= 10),
            "cfs_5x_ipopt": bool(r.get("ipopt", {}).get("median_ratio", np.inf) >= 5),
            "cfs_5x_ipopt_h": bool(r.get("ipopt-h", {}).get("median_ratio", np.inf) >= 5),
            "costs_within_5pct": bool(same),
            "all_feasible": bool(feas),
        }
        if h == 20:
            checks[h]["cfs_median_le_20ms"] = bool(table[h]["cfs"]["time_median_s"] <= 0.020)
    print("\ntargets:", json.dumps(checks))
    print(f"total wall time {time.perf_counter() - t_start:.1f} s")
    out = {
        "config": {"robot": "lrmate200id7l", "duration_s": DURATION, "d_min": D_MIN, "margin": MARGIN,
                   "trials": args.trials, "seed": args.seed, "horizons": args.horizons},
        "results": {str(h): table[h] for h in args.horizons},
        "speedup": {str(h): ratios[h] for h in args.horizons},
        "targets": {str(h): checks[h] for h in args.horizons},
    }
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
