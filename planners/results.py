"""What every solver of a :class:`planners.problem.TrajectoryProblem` returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What every solver of a :class:`TrajectoryProblem` returns.

    Attributes:
        trajectory: ``(h+1, n)`` joint positions [rad]; for a CFS that did not converge, its last
            feasible iterate (if it ever had one).
        cost: ``J`` of ``trajectory``.
        max_violation: largest violation of any constraint by ``trajectory`` ([rad] or [m]).
        feasible: ``max_violation ≤`` the solver's feasibility tolerance.
        converged: the solver's own convergence test passed.
        status: short solver status (``"converged"``, ``"max_iterations"``, ``"infeasible"``, …).
        solver: ``"cfs"``, ``"slsqp"`` or ``"ipopt"``.
        iterations: outer iterations (CFS: QPs solved; SLSQP/IPOPT: their iteration count).
        solve_time: wall time of the solve [s].
        convexify_time: time spent evaluating constraints and their gradients [s].
        qp_time: CFS only, time spent in the QP solver (DAQP or OSQP, see ``qp_solver``) [s].
        cost_history: cost of each accepted iterate (CFS: starting with the initial guess).
        violation_history: max violation of each accepted iterate (CFS).
        qp_solver: CFS only, the QP backend: ``"daqp"`` or ``"osqp"``; ``"daqp+osqp×k"`` when OSQP
            re-solved ``k`` QPs that DAQP did not certify.
    """

    trajectory: np.ndarray
    cost: float
    max_violation: float
    feasible: bool
    converged: bool
    status: str
    solver: str
    iterations: int
    solve_time: float
    convexify_time: float = 0.0
    qp_time: float = 0.0
    cost_history: tuple[float, ...] = ()
    violation_history: tuple[float, ...] = ()
    qp_solver: str = ""
