"""The QP of one CFS iteration (paper eq. 20) and the two solvers that take it.

At the iterate ``θ^(k)`` CFS solves

    min_θ ½ θᵀPθ + qᵀθ   s.t.  θ_min ≤ θ ≤ θ_max (fixed boundary poses: θ_min = θ_max),
                               velocity rows (21b),  ∇g θ ≥ ∇g θ^(k) − g   (19b)

with the same ``P``, ``q``, bounds and velocity rows at every iteration; only the linearised
collision rows change. Both backends keep one workspace per problem structure and share one
interface (:meth:`load`, :meth:`set_convex_feasible_set`, :meth:`solve`):

- :class:`OsqpQP` — sparse ADMM (OSQP). The constraint matrix ``[V; I; ∇g]`` has a fixed sparsity,
  so the workspace is updated in place and warm-started. Its cost grows gently with the horizon.
- :class:`DaqpQP` — dense dual active-set (DAQP). The fixed variables (``θ^0``, and ``θ^h`` with
  ``fix_end``) are eliminated, so the Hessian is positive definite and factorised once per
  problem; each iteration only replaces the collision rows, and the solver starts from the
  previous QP's working set (consecutive CFS QPs share most of their active constraints). The
  solution is exact up to DAQP's primal tolerance, and each solve costs microseconds on a few
  dozen variables, but the dense work grows with the cube of the size.

Neither result is trusted blindly: :meth:`solve` returns ``x = None`` with the solver's status
unless the solver reports an optimum and (DAQP) the returned point satisfies every row of the QP.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import daqp
import numpy as np
import osqp
import scipy.sparse as sp

from planners._kernels import linearized_rows, row_violation
from planners.problem import Linearization, TrajectoryProblem

_OSQP_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_INF = 1e30  # OSQP_INFTY and DAQP_INF
_DAQP_OPTIMAL = 1  # DAQP's EXIT_OPTIMAL; 2 (soft optimum) cannot occur without soft rows
_DAQP_PRIMAL_TOL = 1e-6  # DAQP's default primal_tol
#: Largest violation of a QP row [rad or m] at which a DAQP solution is accepted (10 × its primal_tol).
DAQP_ROW_TOLERANCE = 1e-5


class QPSolution(NamedTuple):
    """What a CFS QP backend returns.

    Attributes:
        x: the minimiser ``(n(h+1),)``, or ``None`` if the solver did not certify one.
        status: the solver's status, e.g. ``"solved"``, ``"daqp_exitflag_-1"``.
    """

    x: np.ndarray | None
    status: str


class CFSQP(Protocol):
    """One workspace of a CFS QP backend for a problem structure."""

    name: str

    def fits(self, problem: TrajectoryProblem) -> bool:
        """Whether ``problem`` has this workspace's structure (it can be :meth:`load`-ed)."""
        ...

    def load(self, problem: TrajectoryProblem) -> None:
        """Switch to another problem of the same structure (new cost, bounds)."""
        ...

    def set_convex_feasible_set(self, x: np.ndarray, lin: Linearization) -> None:
        """Rows ``∇g θ ≥ ∇g x − g`` of eq. (19b) at the iterate ``x``."""
        ...

    def solve(self, x: np.ndarray) -> QPSolution:
        """Solve the current QP (warm- or hot-started at ``x`` / the last working set)."""
        ...


class OsqpQP:
    """OSQP workspace: ``min ½θᵀPθ + qᵀθ  s.t.  l ≤ [V; I; G] θ ≤ u`` (sparse, updated in place).

    Args:
        problem: the first problem of this structure.
        eps: ``eps_abs`` and ``eps_rel``.
        max_iter: OSQP iteration limit per QP.
        polishing: OSQP solution polishing (accurate active sets).
    """

    name = "osqp"

    def __init__(self, problem: TrajectoryProblem, eps: float, max_iter: int, polishing: bool):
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
        self._signature = problem.structure
        self._values = np.concatenate([self._constant, np.zeros(h * m * n)])
        A = sp.csc_matrix((self._values[self._order], tag.indices, tag.indptr), shape=(n_rows, N))
        self.l = np.full(n_rows, -_INF)
        self.u = np.full(n_rows, _INF)
        self._fill_bounds(problem)
        self.qp = osqp.OSQP()
        self.qp.setup(
            P, problem.quadratic_cost().q, A, self.l, self.u,
            eps_abs=eps, eps_rel=eps, polishing=polishing, verbose=False,
            warm_starting=True, max_iter=int(max_iter), adaptive_rho=True,
        )
        self.problem = problem
        self._cost_update: dict[str, np.ndarray] = {}

    def fits(self, problem: TrajectoryProblem) -> bool:
        """Same sizes, rows per step and sparsity of ``P`` (:attr:`TrajectoryProblem.structure`)."""
        return problem.structure == self._signature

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
        self._values[self._constant.size :] = lin.gradients.reshape(-1)
        theta = x.reshape(-1, lin.gradients.shape[2])[1:]
        self.l[self._n_fixed_rows :] = (np.einsum("qmn,qn->qm", lin.gradients, theta) - lin.values).reshape(-1)

    def solve(self, x: np.ndarray) -> QPSolution:
        """Update the QP with the current rows (and a new problem's cost) and solve it, warm-started at ``x``."""
        self.qp.update(Ax=self._values[self._order], l=self.l, u=self.u, **self._cost_update)
        self._cost_update = {}
        self.qp.warm_start(x=x)
        res = self.qp.solve(raise_error=False)
        if res.info.status_val != _OSQP_SOLVED or res.x is None or not np.all(np.isfinite(res.x)):
            return QPSolution(None, str(res.info.status).replace(" ", "_"))
        return QPSolution(res.x, "solved")


class _DaqpModel:
    """One DAQP workspace and what changed since its last solve (DAQP keeps its working set across updates)."""

    def __init__(self):
        self.daqp = daqp.Model()
        self.ready = False  # set up (factorised)
        self.new_hessian = True
        self.new_problem = True

    def solve(self, H, f, A, upper, lower) -> tuple[np.ndarray | None, int]:
        """Pass what changed (at least ``A`` and ``lower``: the collision rows) and solve; ``(z, exitflag)``."""
        if not self.ready:
            flag, _ = self.daqp.setup(H, f, A, upper, lower)
        elif self.new_hessian:
            flag = self.daqp.update(H=H, f=f, A=A, bupper=upper, blower=lower)
        elif self.new_problem:
            flag = self.daqp.update(f=f, A=A, bupper=upper, blower=lower)
        else:
            flag = self.daqp.update(A=A, blower=lower)
        self.ready = flag >= 0
        self.new_hessian = self.new_problem = False
        if flag < 0:
            return None, flag
        z, _, flag, _ = self.daqp.solve()
        if flag != _DAQP_OPTIMAL:
            self.ready = False  # start afresh next time
            return None, flag
        return np.asarray(z, dtype=float), flag


class DaqpQP:
    """DAQP workspace: the QP over the free variables ``z`` only, dense.

    With ``θ = E z + F θ_F`` (``θ_F`` the fixed boundary values), the QP reads
    ``min ½ zᵀ H z + fᵀ z`` with ``H = Eᵀ P E`` and ``f = Eᵀ(q + P F θ_F)``, simple bounds on ``z``
    and the rows ``[G; V] E z`` shifted by ``[G; V] F θ_F`` (``G`` the collision rows of eq. 19b,
    ``V`` the velocity rows of eq. 21b). ``H`` is positive definite whenever ``P`` is on the free
    variables (``w1 S > 0``); if DAQP cannot factorise it, :meth:`solve` reports the failure.

    The velocity rows are added lazily: each QP is first solved without them (half the rows,
    half of DAQP's per-update work), and only if its solution breaks one of them by more than
    DAQP's primal tolerance is the QP solved again with all rows; from then on the problem keeps
    them. A relaxation's minimiser that satisfies the dropped rows minimises the full QP too, so
    the answer is the same either way. On the bench scenarios no velocity row is ever near its bound.

    Args:
        problem: the first problem of this shape.
    """

    name = "daqp"

    def __init__(self, problem: TrajectoryProblem):
        h, m = problem.horizon, problem.rows_per_step
        lo, hi = problem.variable_bounds()
        is_fixed = lo == hi
        self._signature = self._shape(problem)
        self._is_fixed = is_fixed
        self._free = np.flatnonzero(~is_fixed)
        self._fixed = np.flatnonzero(is_fixed)
        self._column = np.full(problem.size, -1, dtype=np.int64)
        self._column[self._free] = np.arange(self._free.size)
        self._x_fixed = np.zeros(problem.size)
        n_free, n_g = self._free.size, h * m
        V = problem.linear_constraints().A.toarray()  # θ^{q+1} − θ^q: the same for every problem of this shape
        #: ``[G; V] E``: collision rows first, so that the QP without velocity rows is a prefix.
        self.A = np.zeros((n_g + V.shape[0], n_free))
        self.A[n_g:] = V[:, self._free]
        self._V_fixed = V[:, self._fixed]
        self._n_g = n_g
        #: bounds of ``[z; A z]``.
        self.lower = np.full(n_free + self.A.shape[0], -_INF)
        self.upper = np.full(n_free + self.A.shape[0], _INF)
        self._models = {False: _DaqpModel(), True: _DaqpModel()}  # without / with the velocity rows
        self._velocity_rows = False
        self.H = np.zeros((0, 0))
        self.problem = problem
        self._load_constant_parts(problem)

    @staticmethod
    def _shape(problem: TrajectoryProblem) -> tuple[int, ...]:
        # Dense matrices: the sizes fix the workspace, not P's sparsity (TrajectoryProblem.structure).
        return problem.size, problem.horizon, problem.n, problem.rows_per_step, problem.linear_constraints().A.shape[0]

    def fits(self, problem: TrajectoryProblem) -> bool:
        """Same sizes and the same fixed variables (which are eliminated)."""
        lo, hi = problem.variable_bounds()
        return self._shape(problem) == self._signature and np.array_equal(lo == hi, self._is_fixed)

    def _load_constant_parts(self, problem: TrajectoryProblem) -> None:
        """``H``, ``f``, the simple bounds and the velocity rows of ``problem`` (fixed values eliminated)."""
        free, fixed = self._free, self._fixed
        lo, hi = problem.variable_bounds()
        x_fixed = lo[fixed]
        self._x_fixed[fixed] = x_fixed
        P_free = problem.quadratic_cost_dense[free]  # dense: SciPy's sparse fancy indexing costs ~100 µs here
        H = P_free[:, free]
        new_hessian = not np.array_equal(H, self.H)  # else DAQP keeps its factorisation
        self.H = H
        self.f = problem.quadratic_cost().q[free] + P_free[:, fixed] @ x_fixed
        _, vlo, vhi = problem.linear_constraints()
        shift = self._V_fixed @ x_fixed
        n_free, k = free.size, free.size + self._n_g
        self.lower[:n_free] = np.maximum(lo[free], -_INF)
        self.upper[:n_free] = np.minimum(hi[free], _INF)
        self.lower[k:] = vlo - shift
        self.upper[k:] = vhi - shift
        for model in self._models.values():
            model.new_problem = True
            model.new_hessian |= new_hessian
        self._velocity_rows = False

    def load(self, problem: TrajectoryProblem) -> None:
        """Switch to another problem of the same shape (new cost, bounds, boundary values).

        DAQP keeps the last QP's working set as the first QP's starting guess.
        """
        if problem is self.problem:
            return
        self._load_constant_parts(problem)
        self.problem = problem

    def set_convex_feasible_set(self, x: np.ndarray, lin: Linearization) -> None:
        """Rows ``∇g E z ≥ ∇g x − g − ∇g F θ_F`` of eq. (19b) at the iterate ``x`` (one compiled loop)."""
        n_free = self._free.size
        linearized_rows(lin.gradients, lin.values, x.reshape(-1), self._column, self._x_fixed, self.A,
                        self.lower[n_free : n_free + self._n_g])

    def _solve(self, velocity_rows: bool) -> tuple[np.ndarray | None, str, float, float]:
        """One DAQP solve with or without the velocity rows: ``(z, status, violation of the rows solved, of V)``."""
        k = self._n_g + (self.A.shape[0] - self._n_g) * velocity_rows  # rows passed to DAQP
        n = self._free.size + k
        z, flag = self._models[velocity_rows].solve(self.H, self.f, self.A[:k], self.upper[:n], self.lower[:n])
        if z is None:
            return None, f"daqp_exitflag_{flag}", np.inf, np.inf
        solved, velocity = row_violation(z, self.A, self.lower, self.upper, self._n_g)  # NaN if z is not finite
        if velocity_rows:
            solved = max(solved, velocity)
        return z, "solved", solved, velocity

    def solve(self, x: np.ndarray) -> QPSolution:
        """Solve the current QP, starting from the last QP's working set; ``x`` fills the fixed variables.

        The solution is returned only if DAQP reports an optimum and every row of the QP holds to
        :data:`DAQP_ROW_TOLERANCE`.
        """
        z, status, solved, velocity = self._solve(self._velocity_rows)
        if z is not None and not self._velocity_rows and not velocity <= _DAQP_PRIMAL_TOL:
            self._velocity_rows = True  # the relaxation broke a velocity row: solve the full QP
            z, status, solved, velocity = self._solve(True)
        if z is None:
            return QPSolution(None, status)
        if not solved <= DAQP_ROW_TOLERANCE:  # also NaN
            self._models[self._velocity_rows].ready = False
            return QPSolution(None, f"daqp_row_violation_{solved:.1e}")
        out = np.array(x, dtype=float)
        out[self._free] = z
        out[self._fixed] = self._x_fixed[self._fixed]
        return QPSolution(out, "solved")
