"""CFS (eq. 19–20): feasible, monotone iterates; agreement with SLSQP and IPOPT; failure flags.

Every behaviour is checked with both QP backends (DAQP, OSQP).
"""

import numpy as np
import pytest

from planners import CFS, IPOPT, SLSQP, FrameHalfspace, HumanPrediction, ProblemError, TrajectoryProblem
from planners.reference import linear_reference


@pytest.fixture(params=["daqp", "osqp"])
def qp_solver(request):
    """The QP backend CFS runs with."""
    return request.param


def fig7(planar):
    """Move from (π/4, π/4) towards (0.1, 0.1), deep in the danger zone x ≥ 1.7 (Fig. 7)."""
    start = np.array([np.pi / 4, np.pi / 4])
    ref, _ = linear_reference(start, np.array([0.1, 0.1]), 1.0, 0.1)
    zone = FrameHalfspace(planar, "robot/ee", (1.0, 0.0, 0.0), 1.7)
    problem = TrajectoryProblem(planar, ref, 0.1, constraints=(zone,), w2=1e-3)
    return problem, np.repeat(start[None], ref.shape[0], axis=0)  # a feasible start: stay put


def planar_crossing(planar):
    """The planar arm sweeps through a sphere that moves across its path."""
    h, ts = 10, 0.1
    ref, _ = linear_reference(np.array([0.8, 0.3]), np.array([-0.8, -0.3]), 1.0, ts)
    t = np.arange(h + 1) * ts
    pos = np.stack([np.full_like(t, 1.3), 0.9 - 0.6 * t, np.zeros_like(t)], axis=-1)
    return TrajectoryProblem(planar, ref, ts, HumanPrediction(pos[:, None], np.array([0.1])), d_min=0.05, margin=0.02)


def arm_crossing(arm, h=6):
    """6-DOF arm moves across the table while a sphere crosses its path (the bench scenario)."""
    from planners.ik import solve_ik

    qa = solve_ik(arm, np.array([0.5, -0.35, 0.25]), arm.neutral)
    qb = solve_ik(arm, np.array([0.5, 0.35, 0.25]), qa)
    ts = 2.0 / h
    ref = np.linspace(qa, qb, h + 1)
    mid = arm.frame_position(ref[h // 2], "robot/tcp")
    t = np.arange(h + 1) * ts
    pos = mid + (t - t[h // 2])[:, None] * np.array([-0.3, 0.0, 0.0])
    return TrajectoryProblem(arm, ref, ts, HumanPrediction(pos[:, None], np.array([0.06])), d_min=0.05, margin=0.05)


def test_fig7_iterates_stay_feasible_and_cost_does_not_increase(planar, qp_solver):
    problem, x0 = fig7(planar)
    # Plain CFS (no safeguard): F(r) is an inner approximation here, so feasibility is structural.
    result = CFS(safeguard=False, qp_solver=qp_solver).solve(problem, x0)
    assert result.qp_solver == qp_solver
    assert result.converged and result.status == "converged"
    assert max(result.violation_history) <= 1e-6
    assert np.all(np.diff(result.cost_history) <= 1e-9)
    assert result.cost < result.cost_history[0]
    # The optimum presses against the danger zone: the end point stops at x = 1.7.
    g = problem.linearize(result.trajectory).values[:, 0]
    assert g.min() == pytest.approx(0.0, abs=1e-6)


def test_safeguarded_iterates_on_the_arm_are_feasible_and_monotone(arm, qp_solver):
    problem = arm_crossing(arm, h=10)
    result = CFS(qp_solver=qp_solver).solve(problem)  # starts at the (colliding) reference
    assert result.violation_history[0] > 0.05
    viol = np.array(result.violation_history)
    first = int(np.argmax(viol <= 1e-4))
    assert np.all(viol[first:] <= 1e-4)
    assert np.all(np.diff(result.cost_history[first:]) <= 1e-9)
    assert result.converged and result.feasible and result.max_violation <= 1e-4
    assert result.convexify_time > 0 and result.qp_time > 0
    assert result.convexify_time + result.qp_time <= result.solve_time


@pytest.mark.parametrize("case", ["fig7", "planar_crossing", "arm_crossing"])
def test_cfs_slsqp_and_ipopt_reach_the_same_local_optimum(planar, arm, case, qp_solver):
    if case == "fig7":
        problem, x0 = fig7(planar)
    elif case == "planar_crossing":
        problem, x0 = planar_crossing(planar), None
    else:
        problem, x0 = arm_crossing(arm, h=6), None
    results = [s.solve(problem, x0) for s in (CFS(qp_solver=qp_solver), SLSQP(), IPOPT(), IPOPT(hessian="cost"))]
    for r in results:
        assert r.converged, (r.solver, r.status)
        assert r.max_violation <= 1e-4, r.solver
    costs = np.array([r.cost for r in results])
    # Same local optimum: costs agree to 0.1 % and trajectories to 1 mrad.
    np.testing.assert_allclose(costs, costs[0], rtol=1e-3)
    for r in results[1:]:
        np.testing.assert_allclose(r.trajectory, results[0].trajectory, atol=1e-3)


@pytest.mark.parametrize("case", ["planar_crossing", "arm_crossing", "arm_crossing_h20"])
def test_small_descent_stops_within_the_stated_gap_of_the_converged_cost(planar, arm, case, qp_solver):
    """The default rule (relative descent ≤ 10⁻³) ends within 0.15 % of the fully converged cost, sooner."""
    problem = {"planar_crossing": lambda: planar_crossing(planar), "arm_crossing": lambda: arm_crossing(arm, h=6),
               "arm_crossing_h20": lambda: arm_crossing(arm, h=20)}[case]()
    early = CFS(qp_solver=qp_solver).solve(problem)
    full = CFS(cost_tolerance=1e-12, step_tolerance=1e-10, max_iterations=300, qp_solver=qp_solver).solve(problem)
    assert early.converged and full.converged and early.feasible
    # (1 − 1e-6): the planar iterates reach feasibility from outside, where the later ones gain a
    # little cost as their violation shrinks below the 1e-4 feasibility tolerance.
    assert full.cost * (1 - 1e-6) <= early.cost <= full.cost * (1 + 1.5e-3)
    assert early.iterations <= full.iterations
    # It stopped because the last descent between feasible iterates was small, and not before.
    descents = -np.diff(early.cost_history)
    assert descents[-1] <= 1e-3 * early.cost
    feasible = np.array(early.violation_history) <= 1e-4
    before = [d for k, d in enumerate(descents[:-1]) if feasible[k] and feasible[k + 1]]
    assert all(d > 1e-3 * c for d, c in zip(before, early.cost_history[2:]))


def test_not_converged_returns_last_feasible_iterate_flagged(planar, qp_solver):
    problem, x0 = fig7(planar)
    full = CFS(qp_solver=qp_solver).solve(problem, x0)
    one = CFS(max_iterations=1, qp_solver=qp_solver).solve(problem, x0)
    assert not one.converged and one.status == "max_iterations"
    assert one.feasible and one.max_violation <= 1e-6
    assert one.cost == pytest.approx(one.cost_history[-1])
    assert one.cost > full.cost  # it stopped early
    assert one.iterations == 1


def test_no_feasible_iterate_is_flagged_not_raised(planar, qp_solver):
    # A sphere that swallows the whole arm from step 1 on: nothing is feasible.
    ref = np.zeros((4, 2))
    pred = HumanPrediction.static(np.array([1.0, 0.0, 0.0]), 1.5, horizon=3)
    problem = TrajectoryProblem(planar, ref, 0.1, pred, d_min=0.05)
    result = CFS(max_iterations=5, qp_solver=qp_solver).solve(problem)
    assert not result.feasible and not result.converged
    assert result.status in ("infeasible",) or result.status.startswith("qp_")
    assert result.trajectory.shape == (4, 2) and np.all(np.isfinite(result.trajectory))


def test_workspace_is_reused_for_problems_of_the_same_structure(planar, qp_solver):
    problem = planar_crossing(planar)
    cfs = CFS(qp_solver=qp_solver)
    first = cfs.solve(problem)
    ws = cfs._workspace
    shifted = TrajectoryProblem(planar, problem.reference + 0.01, problem.ts, problem.prediction,
                                d_min=problem.d_min, margin=problem.margin)
    again = cfs.solve(shifted)
    assert cfs._workspace is ws
    fresh = CFS(qp_solver=qp_solver).solve(shifted)
    assert again.cost == pytest.approx(fresh.cost, rel=1e-6)
    assert first.converged and again.converged


def test_reset_makes_a_solve_independent_of_the_solves_before(planar, arm, qp_solver):
    """After reset() a solve returns exactly what a new CFS returns (no warm-start state carried over)."""
    cfs = CFS(qp_solver=qp_solver)
    cfs.solve(arm_crossing(arm))
    problem = planar_crossing(planar)
    shifted = TrajectoryProblem(planar, problem.reference + 0.01, problem.ts, problem.prediction,
                                d_min=problem.d_min, margin=problem.margin)
    cfs.solve(problem)
    cfs.reset()
    assert cfs._workspace is None
    np.testing.assert_array_equal(cfs.solve(shifted).trajectory, CFS(qp_solver=qp_solver).solve(shifted).trajectory)


def test_bad_options_and_inputs(planar):
    with pytest.raises(ProblemError, match="unknown CFS option"):
        CFS(max_iter=3)
    with pytest.raises(ProblemError, match="step_tolerance must be a positive"):
        CFS(step_tolerance=0.0)
    with pytest.raises(ProblemError, match="qp_solver must be one of"):
        CFS(qp_solver="quadprog")
    with pytest.raises(ProblemError, match="expects a TrajectoryProblem"):
        CFS().solve(np.zeros(3))
    problem, _ = fig7(planar)
    with pytest.raises(ProblemError, match="trajectory must have shape"):
        CFS().solve(problem, np.zeros(5))
