"""The Convex Feasible Set algorithm (paper Section V-B, eq. 19–20) with OSQP.

Starting from ``θ^(0)`` (the reference), CFS repeats

1. *convexify*: linearise every non-convex constraint around the iterate,
   ``g(θ^(k)) + ∇g(θ^(k))(θ − θ^(k)) ≥ 0`` (eq. 19b) — with the joint-limit and velocity
   constraints this is the convex feasible set ``F(θ^(k))``;
2. *solve* the QP ``θ^(k+1) = argmin_{θ ∈ F(θ^(k))} J(θ)`` (eq. 20) with OSQP,

until "either the solution converges or the descent of cost is small" (Section V-B): the step
``‖θ^(k+1) − θ^(k)‖_∞`` falls below ``step_tolerance``, or the descent between two consecutive
feasible iterates falls below ``cost_tolerance`` relative to the cost,
``|J(θ^(k)) − J(θ^(k+1))| ≤ cost_tolerance · |J(θ^(k+1))|``. Near a local optimum CFS converges
linearly (each QP slides the iterate along the curved constraint surface by a fraction of the
remaining way), so stopping at a relative descent ``ε`` leaves the cost about ``ε r/(1 − r)``
above the converged one for a rate ``r``; with the default ``ε = 10⁻³`` the bench scenarios
(``scripts/bench_planners.py``, h = 6 and 20) end within 0.15 % of the fully converged cost.
Gradients are analytic (:meth:`planners.TrajectoryProblem.linearize`), not numerical — the paper
spent 98.1 % of CFS time on numerical derivatives.

``F(θ^(k))`` is an inner approximation of the feasible set only where ``g`` is convex in ``θ``
(the paper's Fig. 7 example); for capsules on a 6-DOF arm the distance is not convex in joint
space and a full step may leave the true feasible set by a second-order amount. Because
``θ^(k) ∈ F(θ^(k))`` and ``J`` is convex, every point between ``θ^(k)`` and the QP solution
costs no more than ``θ^(k)``; the optional *safeguard* therefore halves the step towards the last
feasible iterate until the true constraints hold again, which keeps the accepted iterates
feasible and their cost non-increasing. An iterate counts as feasible when its largest
violation is at most ``feasibility_tolerance``.

The QP has a fixed sparsity (``A = [velocity rows; I; ∇g]``) so one OSQP workspace is kept and
updated in place (``update(Px, q, Ax, l, u)``, warm-started) for every iteration and for every
later problem of the same structure (replanning).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from planners.problem import Linearization, PlanResult, ProblemError, TrajectoryProblem

_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_INF = 1e30  # OSQP_INFTY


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


class _Workspace:
    """One OSQP workspace for a problem structure: ``min ½θᵀPθ + qᵀθ  s.t.  l ≤ [V; I; G] θ ≤ u``."""

    def __init__(self, problem: TrajectoryProblem, options: CFSOptions):
        N = problem.size
        P = problem.quadratic_cost_upper
        V = problem.linear_constraints().A.tocoo()
        h, m, n = problem.horizon, problem.rows_per_step, problem.n
        # Non-convex rows: row (q−1)·m + i depends on the block of step q (q = 1…h).
        g_rows = np.repeat(np.arange(h * m), n)
        g_cols = ((np.arange(1, h + 1)[:, None, None] * n + np.arange(n)).repeat(m, axis=1)).reshape(-1)
        rows = np.concatenate([V.row, V.shape[0] + np.arange(N), V.shape[0] + N + g_rows])
        cols = np.concatenate([V.col, np.arange(N), g_cols])
        self._constant = np.concatenate([V.data, np.ones(N)])
        n_rows = V.shape[0] + N + h * m
        # Encode each entry's position in the COO list as its value to find its CSC slot.
        tag = sp.csc_matrix((np.arange(1, rows.size + 1, dtype=float), (rows, cols)), shape=(n_rows, N))
        tag.sort_indices()
        self._order = tag.data.astype(np.int64) - 1  # CSC slot → COO entry
        self._n_fixed_rows = V.shape[0] + N
        self.signature = problem.structure
        self._values = np.concatenate([self._constant, np.zeros(h * m * n)])
        A = sp.csc_matrix((self._values[self._order], tag.indices, tag.indptr), shape=(n_rows, N))
        self.l = np.full(n_rows, -_INF)
        self.u = np.full(n_rows, _INF)
        self._fill_bounds(problem)
        self.qp = osqp.OSQP()
        self.qp.setup(
            P, problem.quadratic_cost().q, A, self.l, self.u,
            eps_abs=options.eps, eps_rel=options.eps, polishing=options.polishing, verbose=False,
            warm_starting=True, max_iter=int(options.osqp_max_iter), adaptive_rho=True,
        )
        self.problem = problem
        self._cost_update: dict[str, np.ndarray] = {}

    def _fill_bounds(self, problem: TrajectoryProblem) -> None:
        _, vlo, vhi = problem.linear_constraints()
        blo, bhi = problem.variable_bounds()
        k = vlo.size
        self.l[:k], self.u[:k] = vlo, vhi
        self.l[k : k + blo.size], self.u[k : k + bhi.size] = blo, bhi

    def load(self, problem: TrajectoryProblem) -> None:
        """Switch to another problem of the same structure (new cost, bounds).

        The new ``P`` goes into OSQP with the first QP's rows, so one KKT refactorisation covers both.
        """
        if problem is self.problem:
            return
        self._fill_bounds(problem)
        self._cost_update = {"Px": problem.quadratic_cost_upper.data, "q": problem.quadratic_cost().q}
        self.problem = problem

    def set_convex_feasible_set(self, x: np.ndarray, lin: Linearization) -> None:
        """Rows ``∇g θ ≥ ∇g x − g`` of eq. (19b) at the iterate ``x`` (data only; QP not touched)."""
        n = lin.gradients.shape[2]
        theta = x.reshape(-1, n)[1:]
        self._values[self._constant.size :] = lin.gradients.reshape(-1)
        lower = np.einsum("qmn,qn->qm", lin.gradients, theta) - lin.values
        self.l[self._n_fixed_rows :] = lower.reshape(-1)

    def solve(self, x: np.ndarray):
        """Update the QP with the current rows (and a new problem's cost) and solve it, warm-started at ``x``."""
        self.qp.update(Ax=self._values[self._order], l=self.l, u=self.u, **self._cost_update)
        self._cost_update = {}
        self.qp.warm_start(x=x)
        return self.qp.solve(raise_error=False)  # the status is checked by the caller


class CFS:
    """Convex Feasible Set solver for :class:`planners.TrajectoryProblem` (eq. 19–20).

    Build once, call :meth:`solve` for each problem; the OSQP workspace is reused while the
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
        self._workspace: _Workspace | None = None

    def reset(self) -> None:
        """Drop the OSQP workspace, so the next solve starts from nothing carried over.

        Within a run, reusing the workspace warm-starts OSQP's duals and step size from the last
        QP; a caller that must give the same answers whatever it solved before (an episode that
        depends only on its seed) resets between runs.
        """
        self._workspace = None

    def _workspace_for(self, problem: TrajectoryProblem) -> _Workspace:
        ws = self._workspace
        if ws is not None and problem.structure == ws.signature:
            ws.load(problem)
            return ws
        self._workspace = _Workspace(problem, self.options)
        return self._workspace

    def solve(self, problem: TrajectoryProblem, x0: np.ndarray | None = None) -> PlanResult:
        """Run CFS from ``x0`` (default: the reference).

        ``x0`` is first projected onto the variable bounds (joint limits and the fixed boundary
        poses). It need not satisfy the collision constraints: the first QPs push it out, and
        from the first feasible iterate on, iterates stay feasible (with ``safeguard``).

        Returns:
            :class:`planners.PlanResult`. ``converged`` is ``False`` when the iteration limit was
            hit (``status="max_iterations"``), a QP failed (``"qp_<osqp status>"``) or the
            safeguard could not restore feasibility (``"stalled"``); the trajectory is then the last
            feasible iterate. ``feasible`` is ``False`` (``status="infeasible"``) if no iterate ever
            was; the trajectory is then the last iterate.
        """
        if not isinstance(problem, TrajectoryProblem):
            raise ProblemError(f"CFS.solve expects a TrajectoryProblem, got {type(problem).__name__}")
        opt = self.options
        t_start = time.perf_counter()
        lo, hi = problem.variable_bounds()
        fixed = lo == hi
        x = problem.initial_guess() if x0 is None else np.clip(problem.vector(x0), lo, hi)
        t_conv = 0.0
        t_qp = 0.0
        lin = problem.linearize(x)
        t_conv += lin.time
        viol = problem.max_violation(x, lin)
        cost = problem.cost(x)
        tol = opt.feasibility_tolerance
        best = (x, cost, viol) if viol <= tol else None
        costs, viols = [cost], [viol]
        t0 = time.perf_counter()
        ws = self._workspace_for(problem)
        t_qp += time.perf_counter() - t0
        status, converged, iterations = "max_iterations", False, 0
        while iterations < opt.max_iterations:
            iterations += 1
            t0 = time.perf_counter()
            ws.set_convex_feasible_set(x, lin)
            t1 = time.perf_counter()
            res = ws.solve(x)
            t2 = time.perf_counter()
            t_conv += t1 - t0
            t_qp += t2 - t1
            if res.info.status_val != _SOLVED or res.x is None or not np.all(np.isfinite(res.x)):
                status = "qp_" + str(res.info.status).replace(" ", "_")
                break
            x_qp = np.clip(res.x, lo, hi)
            x_qp[fixed] = lo[fixed]
            direction = x_qp - x
            step = float(np.abs(direction).max())
            alpha = 1.0
            x_new = x_qp
            lin_new = problem.linearize(x_new)
            t_conv += lin_new.time
            viol_new = problem.max_violation(x_new, lin_new)
            if opt.safeguard and best is not None and viol_new > tol:
                for _ in range(opt.max_backtracks):
                    alpha *= 0.5
                    x_new = x + alpha * direction
                    lin_new = problem.linearize(x_new)
                    t_conv += lin_new.time
                    viol_new = problem.max_violation(x_new, lin_new)
                    if viol_new <= tol:
                        break
                else:
                    status = "stalled"
                    break
            cost_new = problem.cost(x_new)
            descent = cost - cost_new
            was_feasible = viol <= tol
            x, lin, viol, cost = x_new, lin_new, viol_new, cost_new
            costs.append(cost)
            viols.append(viol)
            if viol <= tol:
                best = (x, cost, viol)
                # The paper's rule: stop when the solution converges or the descent of J is small.
                small = step <= opt.step_tolerance or (
                    was_feasible and abs(descent) <= opt.cost_tolerance * abs(cost)
                )
                if alpha == 1.0 and small:
                    status, converged = "converged", True
                    break
        if best is None:
            traj, cost_out, viol_out, feasible = x, cost, viol, False
            if status == "max_iterations":
                status = "infeasible"
        else:
            traj, cost_out, viol_out = best
            feasible = True
        return PlanResult(
            trajectory=traj.reshape(problem.reference.shape).copy(),
            cost=float(cost_out),
            max_violation=float(viol_out),
            feasible=feasible,
            converged=converged,
            status=status,
            solver=self.name,
            iterations=iterations,
            solve_time=time.perf_counter() - t_start,
            convexify_time=t_conv,
            qp_time=t_qp,
            cost_history=tuple(costs),
            violation_history=tuple(viols),
        )
