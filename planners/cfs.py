"""The Convex Feasible Set algorithm (paper Section V-B, eq. 19–20) with a dense or sparse QP solver.

Starting from ``θ^(0)`` (the reference), CFS repeats

1. *convexify*: linearise every non-convex constraint around the iterate,
   ``g(θ^(k)) + ∇g(θ^(k))(θ − θ^(k)) ≥ 0`` (eq. 19b) — with the joint-limit and velocity
   constraints this is the convex feasible set ``F(θ^(k))``;
2. *solve* the QP ``θ^(k+1) = argmin_{θ ∈ F(θ^(k))} J(θ)`` (eq. 20) with DAQP (dense active set,
   small problems) or OSQP (sparse, larger ones), see :mod:`planners.cfs_qp`,

until "either the solution converges or the descent of cost is small" (Section V-B): the step
``‖θ^(k+1) − θ^(k)‖_∞`` falls below ``step_tolerance``, or the descent between two consecutive
feasible iterates falls below ``cost_tolerance`` relative to the cost,
``|J(θ^(k)) − J(θ^(k+1))| ≤ cost_tolerance · |J(θ^(k+1))|``. Near a local optimum CFS converges
linearly (each QP slides the iterate along the curved constraint surface by a fraction of the
remaining way), so stopping at a relative descent ``ε`` leaves the cost about ``ε r/(1 − r)``
above the converged one for a rate ``r`` (``scripts/bench_planners.py`` prints the gap on its
scenarios). Gradients are analytic (:meth:`planners.TrajectoryProblem.linearize`), not numerical:
the paper reports most of its CFS time spent on numerical derivatives.

``F(θ^(k))`` is an inner approximation of the feasible set only where ``g`` is convex in ``θ``
(the paper's Fig. 7 example); for capsules on a 6-DOF arm the distance is not convex in joint
space and a full step may leave the true feasible set by a second-order amount. Because
``θ^(k) ∈ F(θ^(k))`` and ``J`` is convex, every point between ``θ^(k)`` and the QP solution
costs no more than ``θ^(k)``; the optional *safeguard* therefore halves the step towards the last
feasible iterate until the true constraints hold again, which keeps the accepted iterates
feasible and their cost non-increasing. An iterate counts as feasible when its largest
violation is at most ``feasibility_tolerance``.

Only the collision rows of the QP change between iterations, so one QP workspace is kept and
updated in place for every iteration and for every later problem of the same structure
(replanning). A QP that DAQP does not certify is solved again by OSQP (counted in
:attr:`PlanResult.qp_solver`); a QP that neither solves ends CFS with status ``"qp_<status>"``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from planners.cfs_qp import CFSQP, DaqpQP, OsqpQP
from planners.errors import ProblemError
from planners.problem import TrajectoryProblem
from planners.results import PlanResult

#: ``qp_solver="auto"`` takes DAQP up to this many free variables, OSQP above: DAQP's dense
#: ``O(rows · n²)`` work per QP catches up with OSQP's sparse factorisation at about 250 on the
#: bench problems (``scripts/bench_planners.py --solvers cfs``, docs/benchmarks.md).
AUTO_DENSE_MAX_VARIABLES = 200
_QP_SOLVERS = ("auto", "daqp", "osqp")


@dataclass(frozen=True)
class CFSOptions:
    """Settings of :class:`CFS`.

    Attributes:
        max_iterations: QPs solved at most.
        cost_tolerance: stop when ``|J_k − J_{k+1}| ≤ cost_tolerance · |J_{k+1}|`` for two
            consecutive feasible iterates (full step): the paper's "descent of cost is small".
        step_tolerance: stop when ``‖θ^(k+1) − θ^(k)‖_∞ ≤ step_tolerance`` [rad] (full step).
        feasibility_tolerance: largest constraint violation an iterate may have and still count
            as feasible [m for collisions, rad for joint constraints].
        safeguard: backtrack towards the last feasible iterate when a step leaves the feasible set.
        max_backtracks: step halvings before CFS gives up with status ``"stalled"``.
        qp_solver: ``"daqp"`` (dense active set), ``"osqp"`` (sparse ADMM) or ``"auto"``: DAQP for
            problems with at most :data:`AUTO_DENSE_MAX_VARIABLES` free variables, else OSQP.
        eps: OSQP ``eps_abs`` and ``eps_rel``.
        osqp_max_iter: OSQP iteration limit per QP.
        polishing: OSQP solution polishing (accurate active sets).
    """

    max_iterations: int = 30
    cost_tolerance: float = 1e-3
    step_tolerance: float = 1e-4
    feasibility_tolerance: float = 1e-4
    safeguard: bool = True
    max_backtracks: int = 8
    qp_solver: str = "auto"
    eps: float = 1e-6
    osqp_max_iter: int = 10000
    polishing: bool = True

    def __post_init__(self):
        if int(self.max_iterations) < 1:
            raise ProblemError(f"max_iterations must be ≥ 1, got {self.max_iterations!r}")
        for name in ("cost_tolerance", "step_tolerance", "feasibility_tolerance", "eps"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ProblemError(f"{name} must be a positive finite number, got {value!r}")
        if int(self.max_backtracks) < 0 or int(self.osqp_max_iter) < 1:
            raise ProblemError("max_backtracks must be ≥ 0 and osqp_max_iter ≥ 1")
        if self.qp_solver not in _QP_SOLVERS:
            raise ProblemError(f"qp_solver must be one of {list(_QP_SOLVERS)}, got {self.qp_solver!r}")


class CFS:
    """Convex Feasible Set solver for :class:`planners.TrajectoryProblem` (eq. 19–20).

    Build once, call :meth:`solve` for each problem; the QP workspace is reused while the
    problem structure (size, horizon, constraint rows) stays the same.

    Args:
        **options: fields of :class:`CFSOptions`.

    Example:
        >>> result = CFS(max_iterations=20).solve(problem)  # doctest: +SKIP
        >>> result.converged, result.iterations, result.convexify_time, result.qp_time  # doctest: +SKIP
    """

    name = "cfs"

    def __init__(self, **options):
        unknown = set(options) - set(CFSOptions.__dataclass_fields__)
        if unknown:
            raise ProblemError(
                f"unknown CFS option(s) {sorted(unknown)}; expected {sorted(CFSOptions.__dataclass_fields__)}"
            )
        self.options = CFSOptions(**options)
        self._workspace: CFSQP | None = None
        self._fallback: OsqpQP | None = None

    def reset(self) -> None:
        """Drop the QP workspaces, so the next solve starts from nothing carried over.

        Within a run, reusing a workspace warm-starts the QP solver from the last QP (DAQP's
        working set, OSQP's duals and step size); a caller that must give the same answers whatever
        it solved before (an episode that depends only on its seed) resets between runs.
        """
        self._workspace = None
        self._fallback = None

    def qp_solver_for(self, problem: TrajectoryProblem) -> str:
        """The QP backend CFS uses first for ``problem``: ``"daqp"`` or ``"osqp"``."""
        choice = self.options.qp_solver
        if choice == "auto":
            lo, hi = problem.variable_bounds()
            return "daqp" if int(np.count_nonzero(lo != hi)) <= AUTO_DENSE_MAX_VARIABLES else "osqp"
        return choice

    def _workspace_for(self, problem: TrajectoryProblem) -> CFSQP:
        ws = self._workspace
        if ws is not None and ws.fits(problem):
            ws.load(problem)
            return ws
        if self.qp_solver_for(problem) == "daqp":
            self._workspace = DaqpQP(problem)
        else:
            self._workspace = self._osqp(problem)
        return self._workspace

    def _osqp(self, problem: TrajectoryProblem) -> OsqpQP:
        opt = self.options
        return OsqpQP(problem, opt.eps, opt.osqp_max_iter, opt.polishing)

    def _fallback_for(self, problem: TrajectoryProblem) -> OsqpQP:
        """The OSQP workspace that re-solves a QP DAQP did not certify."""
        ws = self._fallback
        if ws is not None and ws.fits(problem):
            ws.load(problem)
            return ws
        self._fallback = self._osqp(problem)
        return self._fallback

    def solve(self, problem: TrajectoryProblem, x0: np.ndarray | None = None) -> PlanResult:
        """Run CFS from ``x0`` (default: the reference).

        ``x0`` is first projected onto the variable bounds (joint limits and the fixed boundary
        poses). It need not satisfy the collision constraints: the first QPs push it out, and
        from the first feasible iterate on, iterates stay feasible (with ``safeguard``).

        Returns:
            :class:`planners.PlanResult`. ``converged`` is ``False`` when the iteration limit was
            hit (``status="max_iterations"``), a QP failed (``"qp_<solver status>"``) or the
            safeguard could not restore feasibility (``"stalled"``); the trajectory is then the last
            feasible iterate. ``feasible`` is ``False`` (``status="infeasible"``) if no iterate ever
            was; the trajectory is then the last iterate.
        """
        if not isinstance(problem, TrajectoryProblem):
            raise ProblemError(f"CFS.solve expects a TrajectoryProblem, got {type(problem).__name__}")
        opt = self.options
        run = _Run(time.perf_counter(), opt.feasibility_tolerance)
        lo, hi = problem.variable_bounds()
        fixed = np.flatnonzero(lo == hi)
        x = problem.initial_guess() if x0 is None else np.clip(problem.vector(x0), lo, hi)
        lin = problem.linearize(x)
        run.t_conv = lin.time
        viol, cost = problem.max_violation(x, lin), problem.cost(x)
        run.record(x, cost, viol)
        t0 = time.perf_counter()
        ws = self._workspace_for(problem)
        run.t_qp += time.perf_counter() - t0
        status, converged, iterations = "max_iterations", False, 0
        while iterations < opt.max_iterations:
            iterations += 1
            res, used_backup, dt_conv, dt_qp = self._solve_qp(problem, ws, x, lin)
            run.fallbacks += used_backup
            run.t_conv += dt_conv
            run.t_qp += dt_qp
            if res.x is None:
                status = "qp_" + res.status
                break
            x_qp = np.minimum(np.maximum(res.x, lo), hi)  # np.clip's result, at half its overhead
            x_qp[fixed] = lo[fixed]
            step = float(np.abs(x_qp - x).max())
            alpha, x_new, lin_new, viol_new, dt_conv = self._accepted_step(problem, x, x_qp, run.best is not None)
            run.t_conv += dt_conv
            if alpha == 0.0:
                status = "stalled"
                break
            cost_new = problem.cost(x_new)
            # The paper's rule: stop when the solution converges or the descent of J is small.
            small = step <= opt.step_tolerance or (
                viol <= run.tol and abs(cost - cost_new) <= opt.cost_tolerance * abs(cost_new)
            )
            x, lin, viol, cost = x_new, lin_new, viol_new, cost_new
            run.record(x, cost, viol)
            if viol <= run.tol and alpha == 1.0 and small:
                status, converged = "converged", True
                break
        return run.result(problem, (x, cost, viol), status, converged, iterations, self.name,
                          ws.name + (f"+osqp×{run.fallbacks}" if run.fallbacks else ""))

    def _solve_qp(self, problem: TrajectoryProblem, ws, x: np.ndarray, lin) -> tuple:
        """The QP (19) at ``x``: ``(result, OSQP re-solved it, convexification time, QP time)``.

        A backend that does not certify its answer hands the same QP to OSQP.
        """
        t0 = time.perf_counter()
        ws.set_convex_feasible_set(x, lin)
        t1 = time.perf_counter()
        res = ws.solve(x)
        used_backup = False
        if res.x is None and ws.name != "osqp":  # not certified: OSQP solves the same QP
            used_backup = True
            backup = self._fallback_for(problem)
            backup.set_convex_feasible_set(x, lin)
            res = backup.solve(x)
        return res, used_backup, t1 - t0, time.perf_counter() - t1

    def _accepted_step(self, problem: TrajectoryProblem, x: np.ndarray, x_qp: np.ndarray, had_feasible: bool) -> tuple:
        """The next iterate from ``x`` towards the QP's ``x_qp``, and its linearisation and violation.

        The full step, unless the safeguard applies (on, a feasible iterate seen, the full step
        infeasible): then halve it until the iterate is feasible again. Returns ``(alpha, x_new,
        lin_new, viol_new, convexification time)``; ``alpha = 0`` when ``max_backtracks`` halvings
        found no feasible iterate (CFS stalls).
        """
        opt = self.options
        tol = opt.feasibility_tolerance
        lin = problem.linearize(x_qp)
        t_conv = lin.time
        viol = problem.max_violation(x_qp, lin)
        if not (opt.safeguard and had_feasible and viol > tol):
            return 1.0, x_qp, lin, viol, t_conv
        direction = x_qp - x
        alpha = 1.0
        for _ in range(opt.max_backtracks):
            alpha *= 0.5
            x_new = x + alpha * direction
            lin = problem.linearize(x_new)
            t_conv += lin.time
            viol = problem.max_violation(x_new, lin)
            if viol <= tol:
                return alpha, x_new, lin, viol, t_conv
        return 0.0, x, lin, viol, t_conv


@dataclass
class _Run:
    """Bookkeeping of one CFS solve: timers, the accepted iterates' history and the best feasible one."""

    t_start: float
    tol: float
    t_conv: float = 0.0
    t_qp: float = 0.0
    fallbacks: int = 0
    best: tuple | None = None
    costs: list = field(default_factory=list)
    viols: list = field(default_factory=list)

    def record(self, x: np.ndarray, cost: float, viol: float) -> None:
        """An accepted iterate: its cost and violation, and it as the best if it is feasible."""
        self.costs.append(cost)
        self.viols.append(viol)
        if viol <= self.tol:
            self.best = (x, cost, viol)

    def result(self, problem: TrajectoryProblem, last: tuple, status: str, converged: bool, iterations: int,
               solver: str, qp_solver: str) -> PlanResult:
        """The plan: the last feasible iterate, else (``status="infeasible"`` if no QP failed) the last one."""
        feasible = self.best is not None
        if not feasible and status == "max_iterations":
            status = "infeasible"
        traj, cost, viol = self.best if self.best is not None else last
        return PlanResult(
            trajectory=traj.reshape(problem.reference.shape).copy(), cost=float(cost), max_violation=float(viol),
            feasible=feasible, converged=converged, status=status, solver=solver, iterations=iterations,
            solve_time=time.perf_counter() - self.t_start, convexify_time=self.t_conv, qp_time=self.t_qp,
            qp_solver=qp_solver, cost_history=tuple(self.costs), violation_history=tuple(self.viols),
        )
