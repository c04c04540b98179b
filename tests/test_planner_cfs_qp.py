"""The QP backends of CFS (eq. 20): DAQP and a tightly converged OSQP solve the same QP to the same point.

Also: an uncertified DAQP answer is never returned (OSQP re-solves it inside CFS), the lazily added
velocity rows give the full QP's answer, and ``qp_solver="auto"`` picks the backend by size.
"""

import numpy as np
import pytest
from test_planner_cfs import arm_crossing, fig7, planar_crossing

import planners.cfs_qp as cfs_qp
from planners import CFS, TrajectoryProblem
from planners.cfs import AUTO_DENSE_MAX_VARIABLES
from planners.cfs_qp import DaqpQP, OsqpQP


def _problem(planar, arm, case):
    """A problem and an iterate to linearise at (the reference, or Fig. 7's feasible start)."""
    if case == "fig7":
        return fig7(planar)
    if case == "planar_crossing":
        problem = planar_crossing(planar)
    elif case == "arm_crossing":
        problem = arm_crossing(arm, h=6)
    else:
        base = arm_crossing(arm, h=6)
        if case == "arm_fix_end":  # θ^h fixed too: the collision rows of step h read fixed variables
            problem = TrajectoryProblem(arm, base.reference, base.ts, base.prediction, d_min=0.05, margin=0.05,
                                        fix_end=True)
        else:  # "arm_slow": every joint only 5 % faster than the reference's fastest, so detours hit the limit
            speed = np.abs(np.diff(base.reference, axis=0)).max() / base.ts
            problem = TrajectoryProblem(arm, base.reference, base.ts, base.prediction, d_min=0.05, margin=0.05,
                                        velocity_limit=np.full(arm.nq, 1.05 * speed))
    return problem, problem.initial_guess()


CASES = ["fig7", "planar_crossing", "arm_crossing", "arm_fix_end", "arm_slow"]


def _qp_solution(ws, problem, x):
    ws.set_convex_feasible_set(x, problem.linearize(x))
    res = ws.solve(problem.vector(x))
    assert res.x is not None, res.status
    return res.x


@pytest.mark.parametrize("case", CASES)
def test_daqp_and_a_tightly_converged_osqp_give_the_same_qp_solution(planar, arm, case):
    problem, x = _problem(planar, arm, case)
    dense = DaqpQP(problem)
    x_daqp = _qp_solution(dense, problem, x)
    x_osqp = _qp_solution(OsqpQP(problem, eps=1e-10, max_iter=200000, polishing=True), problem, x)
    np.testing.assert_allclose(x_daqp, x_osqp, atol=1e-6)
    lo, hi = problem.variable_bounds()
    fixed = lo == hi
    np.testing.assert_array_equal(x_daqp[fixed], lo[fixed])  # fixed poses eliminated, put back exactly
    # The velocity rows enter only when the QP without them breaks one ("arm_slow").
    assert dense._velocity_rows == (case == "arm_slow")
    steps = np.abs(np.diff(x_daqp.reshape(problem.reference.shape), axis=0))
    assert np.all(steps <= problem.linear_constraints().upper.reshape(steps.shape) + 1e-6)


@pytest.mark.parametrize("case", CASES)
def test_cfs_with_daqp_matches_cfs_with_a_tight_osqp(planar, arm, case):
    problem, x = _problem(planar, arm, case)
    x0 = x if case == "fig7" else None
    dense = CFS(qp_solver="daqp").solve(problem, x0)
    sparse = CFS(qp_solver="osqp", eps=1e-10, osqp_max_iter=200000).solve(problem, x0)
    assert dense.qp_solver == "daqp" and sparse.qp_solver == "osqp"
    assert dense.converged and sparse.converged and dense.feasible
    assert dense.iterations == sparse.iterations
    np.testing.assert_allclose(dense.cost_history, sparse.cost_history, rtol=1e-7)
    np.testing.assert_allclose(dense.trajectory, sparse.trajectory, atol=1e-5)
    viol = np.array(dense.violation_history)
    first = int(np.argmax(viol <= 1e-4))
    assert np.all(viol[first:] <= 1e-4)
    assert np.all(np.diff(dense.cost_history[first:]) <= 1e-9)


def test_an_uncertified_daqp_answer_is_resolved_by_osqp(planar, monkeypatch):
    """DAQP failing every QP: CFS still returns OSQP's plan and says so in ``qp_solver``."""
    problem = planar_crossing(planar)
    reference = CFS(qp_solver="osqp").solve(problem)
    monkeypatch.setattr(cfs_qp._DaqpModel, "solve", lambda self, *args: (None, -1))  # DAQP's EXIT_INFEASIBLE
    result = CFS(qp_solver="daqp").solve(problem)
    assert result.qp_solver == f"daqp+osqp×{result.iterations}"
    assert result.converged and result.feasible
    np.testing.assert_array_equal(result.trajectory, reference.trajectory)


@pytest.mark.parametrize("bad", ["violates rows", "nan"])
def test_daqp_solution_breaking_a_row_is_not_returned(planar, monkeypatch, bad):
    """An 'optimal' exit flag with a point outside the QP's rows (or NaN) is reported, not returned."""
    problem, x = fig7(planar)
    ws = DaqpQP(problem)
    ws.set_convex_feasible_set(problem.vector(x), problem.linearize(x))
    n_free = int(np.count_nonzero(problem.variable_bounds()[0] != problem.variable_bounds()[1]))
    z = np.full(n_free, np.nan) if bad == "nan" else np.full(n_free, 10.0)  # beyond the joint limits
    monkeypatch.setattr(cfs_qp._DaqpModel, "solve", lambda self, *args: (z, 1))
    res = ws.solve(problem.vector(x))
    assert res.x is None and res.status.startswith("daqp_row_violation")


def test_auto_picks_daqp_for_small_problems_and_osqp_for_large_ones(arm):
    cfs = CFS()
    small = arm_crossing(arm, h=6)
    assert cfs.qp_solver_for(small) == "daqp"
    h = AUTO_DENSE_MAX_VARIABLES // arm.nq + 1  # free variables n·h > the threshold
    large = TrajectoryProblem(arm, np.repeat(small.reference[:1], h + 1, axis=0), 0.1)
    assert cfs.qp_solver_for(large) == "osqp"
    assert CFS(qp_solver="daqp").qp_solver_for(large) == "daqp"
    assert cfs.solve(small).qp_solver == "daqp"


def test_daqp_workspace_is_rebuilt_when_other_variables_are_fixed(arm):
    """Same sizes but θ^h fixed in one problem and free in the other: not one workspace."""
    free_end, _ = _problem(None, arm, "arm_crossing")
    fixed_end, _ = _problem(None, arm, "arm_fix_end")
    cfs = CFS(qp_solver="daqp")
    cfs.solve(free_end)
    first = cfs._workspace
    result = cfs.solve(fixed_end)
    assert cfs._workspace is not first
    np.testing.assert_array_equal(result.trajectory[-1], fixed_end.reference[-1])
