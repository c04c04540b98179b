"""Sweep the shield parameters over the moving-state feasibility check (:mod:`shields.feasibility`).

For one task's human bounds, ``d_min`` and robot, evaluates the current defaults
(``shields.config.DEFAULTS``) and a grid of ``(D_offset, k_phi, eta)`` and prints, per setting:

* ``rest``: the rest-state condition (the paper's, which ``SafeSetShield`` enforces) and its worst
  ``min_Ω φ̇ + η`` [m²/s] (must be < 0);
* ``infeas%``: of the moving states sampled on the ``φ = 0`` level set from ``--draws`` random
  draws, those without a safe input (``U_S ∩ Ω ∩ Γ = ∅``); what ``check_feasibility`` reports as
  ``infeasible_fraction``;
* ``paired%``: the same over the draws accepted under *every* setting of the table. A draw fixes
  the configuration, joint velocity, hand direction and approach; the setting only moves the hand
  along the normal to its level set. Settings reject different draws (a level set outside the
  workspace), which shifts ``infeas%`` between settings; ``paired%`` compares them on the same
  situations;
* ``stuck%``: the infeasible states per draw (rejected draws count as not stuck: the shield never
  meets that situation on its boundary);
* ``capab%``: ``infeas%`` among states whose level-set pair can accelerate away at ``≥ 2 a_max``
  (the rest check's exclusion; below it a point cannot out-accelerate the hand whatever the
  parameters); ``pair%``: states where some single row is unsatisfiable on its own;
* ``standoff``: ``√(D + k_φ a_max t_s + η t_s)``, the distance the sampled rows keep from a resting
  hand when the arm rests [m] (smaller: less conservative).

The recommended setting is the least conservative rest-feasible one whose ``infeas%`` (or, with
``--criterion paired``, ``paired%``) is within ``--tolerance`` (or two standard errors) of the
table's minimum; restrict the grid (``--d-offsets 0.1 --etas 0.1``) to choose ``k_phi`` alone. Then
the dependence on the sampled joint speed for the defaults (or ``--baseline``) and the recommended
setting, each speed's pair compared on common draws.

    python scripts/feasibility_sweep.py --task neutral_hold --draws 6000 --json sweep.json
    python scripts/feasibility_sweep.py --task planar_reach --d-offsets 0.1 --etas 0.1 --baseline 0.1,0.35,0.1
    python scripts/feasibility_sweep.py --task planar_reach --quick
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time

import numpy as np
from tqdm import tqdm

from rsis_gym.cli import HelpFormatter, nonnegative_float, nonnegative_int, positive_float, positive_int
from rsis_gym.robot import ROBOTS, RobotModel
from rsis_gym.tasks.neutral_hold import NeutralHold
from rsis_gym.tasks.pick_place import PickPlace
from rsis_gym.tasks.planar_reach import PlanarReach
from shields import check_feasibility, default_params
from shields.config import DEFAULTS
from shields.feasibility import SLACK_TOLERANCE, sample_moving_states

TASKS = {"neutral_hold": NeutralHold, "pick_place": PickPlace, "planar_reach": PlanarReach}


#: Most values a ``START:STOP:STEP`` range may expand to.
MAX_RANGE = 1000


def floats(text: str) -> list[float]:
    """``"0.1,0.2"`` → ``[0.1, 0.2]``; ``"0.3:1.2:0.1"`` → ``0.3, 0.4, …, 1.2`` (finite numbers ≥ 0)."""
    try:
        parts = [float(x) for x in text.split(":" if ":" in text else ",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers 'A,B,…' or a range 'START:STOP:STEP', got {text!r}") \
            from None
    if not all(math.isfinite(x) and x >= 0 for x in parts):
        raise argparse.ArgumentTypeError(f"expected finite numbers ≥ 0, got {text!r}")
    if ":" not in text:
        return parts
    if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
        raise argparse.ArgumentTypeError(f"expected a range START:STOP:STEP, STEP > 0, STOP ≥ START; got {text!r}")
    start, stop, step = parts
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > MAX_RANGE:
        raise argparse.ArgumentTypeError(f"range {text!r} has {n} values; at most {MAX_RANGE}")
    return [round(start + i * step, 10) for i in range(n)]


def standoff(D_offset: float, k_phi: float, eta: float, d_min: float, a_max: float, dt: float) -> float:
    """Distance the sampled rows keep from a resting hand when the robot rests [m] (module doc)."""
    return math.sqrt((d_min + D_offset) ** 2 + k_phi * a_max * dt + eta * dt)


def evaluate(robot, bounds, dt, d_min, setting: dict, args, speed: float) -> dict:
    """Rest check and moving states of one setting as a JSON-able row (``flags``: draw → infeasible)."""
    t0 = time.perf_counter()
    rest = check_feasibility(robot, bounds, dt, d_min=d_min, samples=args.rest_samples, seed=args.seed,
                             raise_on_failure=False, moving=False, **setting)
    params = default_params(robot.name, d_min=d_min, **setting)
    states, rejected = sample_moving_states(
        robot, bounds, dt, params, args.draws, np.random.default_rng(args.seed), speed_fraction=speed,
        hands=args.hands, max_draws=args.draws,
    )
    n = len(states)
    infeasible = np.array([s.infeasible for s in states], dtype=bool)
    capable = np.array([s.capability.min() >= 2 * bounds.max_acceleration for s in states], dtype=bool)
    alone = [s.row_slack > SLACK_TOLERANCE for s in states]
    per_capsule = {c: 0.0 for c in robot.capsule_names if c not in robot.static_capsules}
    for s, bad in zip(states, alone):
        for c in {s.row_capsules[i] for i in np.flatnonzero(bad)}:
            per_capsule[c] += 1 / n
    worst = max(states, key=lambda s: s.slack) if n else None

    def mean(x):
        return float(x.mean()) if len(x) else 0.0

    return dict(
        **setting, speed_fraction=speed,
        standoff=standoff(setting["D_offset"], setting["k_phi"], setting["eta"], d_min, bounds.max_acceleration, dt),
        rest_feasible=rest.feasible, worst_continuous=rest.worst_continuous, worst_sampled=rest.worst_sampled,
        n_moving=n, n_rejected=rejected, n_capable=int(capable.sum()), infeasible=mean(infeasible),
        stuck=float(infeasible.sum()) / args.draws,
        capable_infeasible=mean(infeasible[capable]), pair_infeasible=mean(np.array([b.any() for b in alone])),
        per_capsule=per_capsule, worst_slack=None if worst is None else worst.slack,
        worst_pair=None if worst is None else list(worst.pair),
        worst_q=None if worst is None else worst.q.round(4).tolist(),
        worst_dq=None if worst is None else worst.dq.round(4).tolist(),
        worst_hand=None if worst is None else worst.hand_position.round(4).tolist(),
        worst_hand_velocity=None if worst is None else worst.hand_velocity.round(4).tolist(),
        flags={s.draw: bool(f) for s, f in zip(states, infeasible)}, time=time.perf_counter() - t0,
    )


def pair_up(rows: list[dict]) -> int:
    """Set ``paired`` of every row: its infeasible fraction over the draws accepted by all rows."""
    common = set.intersection(*(set(r["flags"]) for r in rows)) if rows else set()
    for r in rows:
        r["paired"] = float(np.mean([r["flags"][k] for k in common])) if common else 0.0
        r["n_paired"] = len(common)
    return len(common)


def recommend(rows: list[dict], tolerance: float, key: str = "infeasible") -> dict | None:
    """The least conservative rest-feasible row whose ``key`` fraction is near the minimum.

    Near: within ``tolerance`` or two standard errors of the minimum (``key`` is ``"infeasible"``
    over the row's states or ``"paired"`` over the common draws).
    """
    ok = [r for r in rows if r["rest_feasible"] and r["n_moving"]]
    if not ok:
        return None
    best = min(ok, key=lambda r: r[key])
    n = best["n_paired"] if key == "paired" else best["n_moving"]
    se = math.sqrt(max(best[key] * (1 - best[key]), 1e-12) / max(n, 1))
    near = [r for r in ok if r[key] <= best[key] + max(tolerance, 2 * se)]
    return min(near, key=lambda r: (round(r["standoff"], 6), r[key]))


def pareto(rows: list[dict]) -> list[dict]:
    """Rest-feasible rows no other beats on both standoff and ``paired`` (ascending standoff)."""
    front: list[dict] = []
    for r in sorted((r for r in rows if r["rest_feasible"]), key=lambda r: (r["standoff"], r["paired"])):
        if not front or r["paired"] < front[-1]["paired"]:
            front.append(r)
    return front


def fmt(r: dict, mark: str = "") -> str:
    paired = f"{100 * r['paired']:>7.1f}" if "paired" in r else f"{'':>7}"
    return (f"{r['D_offset']:>8.3g} {r['k_phi']:>5.3g} {r['eta']:>5.3g} {r['speed_fraction']:>5.2f} "
            f"{r['standoff']:>8.3f} {'yes' if r['rest_feasible'] else 'NO':>4} {r['worst_continuous']:>7.3f} "
            f"{100 * r['infeasible']:>7.1f} {paired} {100 * r['stuck']:>6.1f} {100 * r['capable_infeasible']:>7.1f} "
            f"{100 * r['pair_infeasible']:>6.1f} {r['n_moving']:>5} {r['n_capable']:>5}  {mark}")


HEADER = (f"{'D_offset':>8} {'k_phi':>5} {'eta':>5} {'speed':>5} {'standoff':>8} {'rest':>4} {'φ̇+η':>7} "
          f"{'infeas%':>7} {'paired%':>7} {'stuck%':>6} {'capab%':>7} {'pair%':>6} {'n':>5} {'n_cap':>5}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter)
    ap.add_argument("--task", choices=sorted(TASKS), default="neutral_hold", help="task whose robot and bounds to use")
    ap.add_argument("--robot", default=None, choices=sorted(ROBOTS), help="robot model (default: the task's)")
    ap.add_argument("--draws", type=positive_int, default=6000, help="random moving-state draws per setting")
    ap.add_argument("--samples", dest="draws", type=positive_int, help="alias of --draws")
    ap.add_argument("--rest-samples", type=positive_int, default=1000, help="rest states per setting")
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the sampled states")
    ap.add_argument("--control-dt", type=positive_float, default=0.05, help="control period t_s [s]")
    ap.add_argument("--d-min", type=positive_float, default=None, help="safety distance [m] (default: the task's)")
    ap.add_argument("--hands", type=positive_int, default=1, help="hands per moving state")
    ap.add_argument("--d-offsets", type=floats, default=floats("0.05,0.1,0.15,0.2"), help="D_offset values [m]")
    ap.add_argument("--k-phis", type=floats, default=floats("0.3:1.2:0.1"), help="k_φ values (or START:STOP:STEP)")
    ap.add_argument("--etas", type=floats, default=floats("0.05,0.1"), help="η values")
    ap.add_argument("--speeds", type=floats, default=floats("0,0.25,0.5,1"),
                    help="speed fractions for the speed table")
    ap.add_argument("--speed", type=nonnegative_float, default=1.0, help="speed fraction of the grid")
    ap.add_argument("--tolerance", type=nonnegative_float, default=0.01, help="'near-minimal' fraction margin")
    ap.add_argument("--criterion", choices=("infeasible", "paired"), default="infeasible",
                    help="fraction the recommendation minimises (module doc)")
    ap.add_argument("--baseline", type=floats, default=None, metavar="D_OFFSET,K_PHI,ETA",
                    help="setting of the first row and the speed table (default: shields.config.DEFAULTS)")
    ap.add_argument("--quick", action="store_true", help="1000 draws, coarse grid")
    ap.add_argument("--json", default=None, help="write all rows to this file")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if args.baseline is not None and len(args.baseline) != 3:
        ap.error(f"argument --baseline: expected three numbers D_OFFSET,K_PHI,ETA, got {args.baseline}")
    if args.quick:
        args.draws, args.rest_samples = min(args.draws, 1000), min(args.rest_samples, 300)
        args.k_phis = [0.3, 0.6, 0.9, 1.2]
        args.d_offsets = [0.05, 0.2]
    cfg = TASKS[args.task].config
    robot = RobotModel.load(args.robot or cfg.robot)
    bounds, dt = cfg.bounds, args.control_dt
    d_min = cfg.d_min if args.d_min is None else args.d_min
    base = DEFAULTS.get(robot.name, {})
    defaults = dict(D_offset=base.get("D_offset", 0.1), k_phi=base.get("k_phi", 1.0), eta=base.get("eta", 0.1))
    label = "← current defaults"
    if args.baseline is not None:
        defaults, label = dict(zip(("D_offset", "k_phi", "eta"), args.baseline)), "← baseline"
    grid = [dict(D_offset=a, k_phi=b, eta=c) for a, b, c in itertools.product(args.d_offsets, args.k_phis, args.etas)]
    bar = tqdm(total=1 + len(grid) + 2 * len(args.speeds), desc=f"{args.task}/{robot.name}", file=sys.stderr,
               disable=args.no_progress)
    default_row = evaluate(robot, bounds, dt, d_min, defaults, args, args.speed)
    bar.update()
    rows = []
    for setting in grid:
        rows.append(evaluate(robot, bounds, dt, d_min, setting, args, args.speed))
        bar.update()
    n_paired = pair_up([default_row] + rows)
    best = recommend(rows, args.tolerance, args.criterion)
    speed_rows = []
    for name, chosen in ((label.split()[-1], defaults), ("recommended", best)):
        for speed in args.speeds:
            if chosen is not None:
                setting = {k: chosen[k] for k in ("D_offset", "k_phi", "eta")}
                speed_rows.append(dict(evaluate(robot, bounds, dt, d_min, setting, args, speed), which=name))
            bar.update()
    bar.close()
    for speed in args.speeds:  # pair the defaults with the recommended setting at each speed
        pair_up([r for r in speed_rows if r["speed_fraction"] == speed])

    print(f"\n{args.task}: {robot.name}, d_min={d_min} m, t_s={dt} s, v_max={bounds.max_speed} m/s, "
          f"a_max={bounds.max_acceleration} m/s², keep-out r={bounds.keep_out_radius} m, hands={args.hands}; "
          f"{args.draws} draws and {args.rest_samples} rest states per setting, seed {args.seed}; "
          f"grid at speed fraction {args.speed}; paired over {n_paired} common draws (columns: module doc)\n")
    print(HEADER)
    print(fmt(default_row, label))
    for r in rows:
        print(fmt(r, "← recommended" if r is best else ""))
    print("\ntrade-off: rest-feasible settings no other beats on both standoff and paired%\n" + HEADER)
    for r in pareto([default_row] + rows):
        print(fmt(r, label if r is default_row else ("← recommended" if r is best else "")))
    print()
    for which, r in ((label.split()[-1], default_row), ("recommended", best)):
        if r is not None:
            print(f"per-capsule % with a row unsatisfiable alone ({which}): "
                  + ", ".join(f"{k.split('/')[-1]} {100 * v:.1f}" for k, v in r["per_capsule"].items()))
    if default_row["worst_pair"] is not None:
        print(f"worst state ({label.split()[-1]}): pair {default_row['worst_pair']}, "
              f"slack {default_row['worst_slack']:.4g} m², "
              f"q={default_row['worst_q']}, dq={default_row['worst_dq']}, hand {default_row['worst_hand']} "
              f"moving {default_row['worst_hand_velocity']}")
    print("\nspeed dependence (paired%: of the two settings at each speed)\n" + HEADER)
    for r in speed_rows:
        print(fmt(r, r["which"]))
    if args.json:
        def strip(r):
            return {k: v for k, v in r.items() if k != "flags"}

        with open(args.json, "w") as f:
            json.dump(dict(task=args.task, robot=robot.name, d_min=d_min, control_dt=dt, draws=args.draws,
                           rest_samples=args.rest_samples, seed=args.seed, hands=args.hands, n_paired=n_paired,
                           defaults=strip(default_row), grid=[strip(r) for r in rows],
                           pareto=[strip(r) for r in pareto([default_row] + rows)],
                           recommended=None if best is None else strip(best), speeds=[strip(r) for r in speed_rows]),
                      f, indent=1, default=lambda x: x.item() if isinstance(x, np.generic) else str(x))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
