"""Baseline solvers for :class:`planners.TrajectoryProblem`: SQP (SciPy SLSQP) and IPOPT (CasADi).

Both solve the *same* problem object as :class:`planners.CFS` — the same quadratic cost, the
same variable bounds (joint limits, fixed boundary poses), the same velocity rows and the same
non-convex collision constraints with the same analytic gradients — so the paper's comparison
(Section VII-B: CFS 0.341 s, SQP 3.726 s, ITP 2.384 s) is like for like:

- :class:`SLSQP`: ``scipy.optimize.minimize(method="SLSQP")`` with the exact cost gradient and
  constraint Jacobians (dense, as SLSQP requires); BFGS Hessian.
- :class:`IPOPT`: CasADi ``nlpsol("ipopt")``. The quadratic cost and the linear rows are CasADi
  expressions (exact); the collision constraints are a :class:`casadi.Callback` around
  :meth:`planners.TrajectoryProblem.linearize` with a sparse Jacobian callback, so IPOPT gets
  exactly CFS's derivatives. Second derivatives of the collision constraints are not available,
  hence ``hessian_approximation="limited-memory"`` (L-BFGS). The time to *build* the
  ``nlpsol`` object is reported separately (``setup_time``), not in ``solve_time``.

A constraint evaluation and its Jacobian at the same point share one kinematics pass (cache).
"""

from __future__ import annotations

import time

import numpy as np

from planners.errors import ProblemError, SolverError
from planners.problem import Linearization, TrajectoryProblem
from planners.results import PlanResult


class _LinearizationCache:
    """Evaluate ``problem.linearize`` once per distinct ``x`` (value and Jacobian share it)."""

    def __init__(self, problem: TrajectoryProblem):
        self.problem = problem
        self._key: bytes | None = None
        self._lin: Linearization | None = None
        self.time = 0.0
        self.evaluations = 0

    def __call__(self, x: np.ndarray) -> Linearization:
        x = np.ascontiguousarray(x, dtype=float)
        key = x.tobytes()
        if key != self._key:
            self._lin = self.problem.linearize(x)
            self._key = key
            self.time += self._lin.time
            self.evaluations += 1
        assert self._lin is not None
        return self._lin


def _result(problem: TrajectoryProblem, x: np.ndarray, solver: str, converged: bool, status: str,
            iterations: int, solve_time: float, convexify_time: float, tolerance: float) -> PlanResult:
    x = np.asarray(x, dtype=float).reshape(-1)  # as returned: violations are reported, not clipped away
    viol = problem.max_violation(x)
    return PlanResult(
        trajectory=x.reshape(problem.reference.shape).copy(),
        cost=problem.cost(x),
        max_violation=viol,
        feasible=viol <= tolerance,
        converged=converged,
        status=status,
        solver=solver,
        iterations=int(iterations),
        solve_time=solve_time,
        convexify_time=convexify_time,
    )


class SLSQP:
    """Sequential quadratic programming (SciPy SLSQP) on a :class:`planners.TrajectoryProblem`.

    Args:
        ftol: SLSQP's ``ftol`` (precision goal on the cost).
        max_iterations: SLSQP iteration limit.
        feasibility_tolerance: violation up to which the result counts as feasible.
    """

    name = "slsqp"

    def __init__(self, ftol: float = 1e-6, max_iterations: int = 300, feasibility_tolerance: float = 1e-4):
        self.ftol = float(ftol)
        self.max_iterations = int(max_iterations)
        self.feasibility_tolerance = float(feasibility_tolerance)

    def solve(self, problem: TrajectoryProblem, x0: np.ndarray | None = None) -> PlanResult:
        """Solve from ``x0`` (default: the reference); see :class:`planners.PlanResult`."""
        from scipy.optimize import Bounds, minimize

        if not isinstance(problem, TrajectoryProblem):
            raise ProblemError(f"SLSQP.solve expects a TrajectoryProblem, got {type(problem).__name__}")
        t_start = time.perf_counter()
        lo, hi = problem.variable_bounds()
        x_init = problem.initial_guess() if x0 is None else np.clip(problem.vector(x0), lo, hi)
        cache = _LinearizationCache(problem)
        V, vlo, vhi = problem.linear_constraints()
        Vd = V.toarray()
        P, q, c = problem.quadratic_cost()
        constraints = [
            {"type": "ineq", "fun": lambda x: np.concatenate([Vd @ x - vlo, vhi - Vd @ x]),
             "jac": lambda x: np.vstack([Vd, -Vd])},
        ]
        if problem.n_nonconvex:
            constraints.append({
                "type": "ineq",
                "fun": lambda x: cache(x).values.reshape(-1),
                "jac": lambda x: problem.nonconvex_jacobian(cache(x)).toarray(),
            })
        res = minimize(
            lambda x: 0.5 * x @ (P @ x) + q @ x + c,
            x_init,
            jac=lambda x: P @ x + q,
            method="SLSQP",
            bounds=Bounds(lo, hi),
            constraints=constraints,
            options={"ftol": self.ftol, "maxiter": self.max_iterations},
        )
        elapsed = time.perf_counter() - t_start
        status = "converged" if res.success else f"slsqp_{res.status}: {res.message}"
        return _result(problem, res.x, self.name, bool(res.success), status, res.nit, elapsed, cache.time,
                       self.feasibility_tolerance)


class IPOPT:
    """Interior-point method (IPOPT through CasADi) on a :class:`planners.TrajectoryProblem`.

    Args:
        tol: IPOPT ``tol`` (scaled KKT error).
        constr_viol_tol: IPOPT ``constr_viol_tol`` (absolute constraint violation).
        max_iterations: IPOPT ``max_iter``.
        feasibility_tolerance: violation up to which the result counts as feasible.
        hessian: ``"limited-memory"`` (L-BFGS, IPOPT's choice with first derivatives only) or
            ``"cost"``: the exact Hessian of ``J`` with the collision constraints' curvature taken
            as zero — the same second-order information CFS uses.
        ipopt_options: further ``ipopt.*`` options (e.g. ``{"mu_strategy": "adaptive"}``).
    """

    name = "ipopt"

    def __init__(self, tol: float = 1e-6, constr_viol_tol: float = 1e-5, max_iterations: int = 500,
                 feasibility_tolerance: float = 1e-4, hessian: str = "limited-memory",
                 ipopt_options: dict | None = None):
        if hessian not in ("limited-memory", "cost"):
            raise ProblemError(f"hessian must be 'limited-memory' or 'cost', got {hessian!r}")
        self.hessian = hessian
        self.name = "ipopt" if hessian == "limited-memory" else "ipopt-cost-hessian"
        self.tol = float(tol)
        self.constr_viol_tol = float(constr_viol_tol)
        self.max_iterations = int(max_iterations)
        self.feasibility_tolerance = float(feasibility_tolerance)
        self.ipopt_options = dict(ipopt_options or {})
        #: Seconds spent building the last ``nlpsol`` (not part of ``solve_time``).
        self.setup_time = 0.0

    def build(self, problem: TrajectoryProblem):
        """The CasADi ``nlpsol`` for ``problem`` and the callbacks it keeps alive."""
        import casadi as ca

        N = problem.size
        P, q, c = problem.quadratic_cost()
        x = ca.MX.sym("theta", N)
        Pc = ca.DM(_casadi_sparsity(P), P.tocsc().sorted_indices().data)
        f = 0.5 * ca.dot(x, ca.mtimes(Pc, x)) + ca.dot(ca.DM(q), x) + c
        V, vlo, vhi = problem.linear_constraints()
        Vc = ca.DM(_casadi_sparsity(V), V.tocsc().sorted_indices().data)
        g = [ca.mtimes(Vc, x)]
        lbg = [vlo]
        ubg = [vhi]
        cache = _LinearizationCache(problem)
        keep = []
        if problem.n_nonconvex:
            cb = _Constraints("g_collision", problem, cache, self.hessian == "cost")
            keep.append(cb)
            g.append(cb(x))
            lbg.append(np.zeros(problem.n_nonconvex))
            ubg.append(np.full(problem.n_nonconvex, np.inf))
        opts = {
            "ipopt.tol": self.tol,
            "ipopt.constr_viol_tol": self.constr_viol_tol,
            "ipopt.max_iter": self.max_iterations,
            "ipopt.hessian_approximation": "limited-memory" if self.hessian == "limited-memory" else "exact",
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
        }
        opts.update({f"ipopt.{k}": v for k, v in self.ipopt_options.items()})
        solver = ca.nlpsol("rsis_ipopt", "ipopt", {"x": x, "f": f, "g": ca.vertcat(*g)}, opts)
        return solver, np.concatenate(lbg), np.concatenate(ubg), cache, keep

    def solve(self, problem: TrajectoryProblem, x0: np.ndarray | None = None) -> PlanResult:
        """Solve from ``x0`` (default: the reference); see :class:`planners.PlanResult`."""
        if not isinstance(problem, TrajectoryProblem):
            raise ProblemError(f"IPOPT.solve expects a TrajectoryProblem, got {type(problem).__name__}")
        t0 = time.perf_counter()
        solver, lbg, ubg, cache, _keep = self.build(problem)
        self.setup_time = time.perf_counter() - t0
        lo, hi = problem.variable_bounds()
        x_init = problem.initial_guess() if x0 is None else np.clip(problem.vector(x0), lo, hi)
        t_start = time.perf_counter()
        try:
            sol = solver(x0=x_init, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
        except RuntimeError as err:  # e.g. an exception inside a callback
            raise SolverError(f"IPOPT failed without a result: {err}") from err
        elapsed = time.perf_counter() - t_start
        stats = solver.stats()
        ok = bool(stats.get("success", False))
        status = "converged" if ok else f"ipopt_{stats.get('return_status', 'unknown')}"
        x = np.asarray(sol["x"], dtype=float).reshape(-1)
        return _result(problem, x, self.name, ok, status, stats.get("iter_count", 0), elapsed, cache.time,
                       self.feasibility_tolerance)


def _casadi_sparsity(M):
    import casadi as ca

    M = M.tocsc().sorted_indices()
    return ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())


def _make_callbacks():
    """Define the CasADi callback classes lazily (CasADi is an optional dependency)."""
    import casadi as ca

    jacobian = _jacobian_callback(ca)
    return _constraints_callback(ca, jacobian), jacobian


def _constraints_callback(ca, Jacobian):  # noqa: N803 - the class its get_jacobian builds
    """The class of ``g(θ)``'s callback, its Jacobian given by ``Jacobian``."""

    class Constraints(ca.Callback):
        """``g(θ)`` of the problem's non-convex constraints, with an analytic sparse Jacobian."""

        def __init__(self, name, problem, cache, zero_curvature, opts=None):
            ca.Callback.__init__(self)
            self.problem, self.cache = problem, cache
            self.zero_curvature = zero_curvature
            h, m, n = problem.horizon, problem.rows_per_step, problem.n
            # Tag the row-major (q, m, n) gradient entries to find their CSC slots in ∂g/∂θ.
            tags = np.arange(1, h * m * n + 1, dtype=float).reshape(h, m, n)
            tag = problem.nonconvex_jacobian(Linearization(np.zeros((h, m)), tags)).tocsc().sorted_indices()
            self._jac_sparsity = ca.Sparsity(tag.shape[0], tag.shape[1], tag.indptr.tolist(), tag.indices.tolist())
            self._order = tag.data.astype(np.int64) - 1
            self._jac = None
            self.construct(name, opts or {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(self.problem.size, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(self.problem.n_nonconvex, 1)

        def eval(self, arg):
            return [ca.DM(self.cache(np.asarray(arg[0]).reshape(-1)).values.reshape(-1))]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            self._jac = Jacobian(name, self, opts)
            return self._jac

    return Constraints


def _jacobian_callback(ca):
    """The class of ``∂g/∂θ``'s callback."""

    class Jacobian(ca.Callback):
        """``∂g/∂θ`` as a sparse matrix (inputs: θ and the nominal output, as CasADi requires)."""

        def __init__(self, name, parent, opts=None):
            ca.Callback.__init__(self)
            self.parent = parent
            self.construct(name, opts or {})

        def get_n_in(self):
            return 2

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            p = self.parent.problem
            return ca.Sparsity.dense(p.size, 1) if i == 0 else ca.Sparsity.dense(p.n_nonconvex, 1)

        def get_sparsity_out(self, i):
            return self.parent._jac_sparsity

        def eval(self, arg):
            lin = self.parent.cache(np.asarray(arg[0]).reshape(-1))
            data = lin.gradients.reshape(-1)[self.parent._order]
            return [ca.DM(self.parent._jac_sparsity, data)]

        def has_jacobian(self):
            return self.parent.zero_curvature

        def get_jacobian(self, name, inames, onames, opts):
            # Second derivatives of g declared structurally zero ("cost" Hessian, like CFS).
            p = self.parent.problem
            N, m = p.size, p.n_nonconvex
            xs, gs = ca.MX.sym("x", N), ca.MX.sym("g", m)
            js = ca.MX.sym("J", self.parent._jac_sparsity)
            nnz = N * m
            return ca.Function(name, [xs, gs, js], [ca.MX(nnz, N), ca.MX(nnz, m)], inames, onames, opts)

    return Jacobian


_CALLBACKS = None


def _Constraints(name, problem, cache, zero_curvature):  # noqa: N802 - factory standing in for the class
    global _CALLBACKS
    if _CALLBACKS is None:
        _CALLBACKS = _make_callbacks()
    return _CALLBACKS[0](name, problem, cache, zero_curvature)


__all__ = ["IPOPT", "SLSQP"]
