"""Projection onto ``Ω ∩ U_S`` (paper eq. 14): certified closed forms, else OSQP; never an unsolved result.

    u* = argmin_u ‖u − u_ref‖²_Q   s.t.  G u ≤ h  (U_S, eq. 12),   lo ≤ u ≤ hi  (Ω ∩ Γ-interval).

The OSQP workspace is set up once with a *fixed* sparsity pattern: ``max_rows`` dense rows for
``G`` (unused rows get ``G = 0, h = +∞``) stacked on the identity for the box; a call that needs
OSQP does one update of ``q``, the values of ``A`` and the bounds, and a warm-started solve
(:class:`_Workspace`).

Warm start. ADMM's iteration count depends on its starting point: from the previous step's
solution OSQP needs ~45 iterations on the primary QP and 100–400 on the fallback's (whose
weights 1 and ``w`` differ by 10⁹). Every solve therefore starts from the minimiser of the
*penalty form* ``½‖u − u_ref‖²_Q + ½ w ‖(G u − h)⁺‖²`` over the box, found by a few steps of a
projected Newton method (:func:`_penalty_newton`; Bertsekas, "Projected Newton methods for
optimization problems with simple constraints", 1982), with the multipliers it implies
(``y = w (G u − h)⁺`` for the rows, ``−∇`` for the box). For the fallback the penalty form *is*
its QP (eliminate the slacks), so the start is its solution; for the primary (unit rows,
``w = 10⁹``) it is within ``y/w`` of the optimum and violates the rows with positive multipliers.

Certified solutions. Where a candidate can be *proved* optimal by the KKT conditions of its QP —
sufficient for these convex problems — it is returned without calling OSQP; where the proof
fails, OSQP solves the QP from the start above as before. :attr:`ProjectionResult.path` says
which path produced ``u``. The tests are those by which OSQP itself declares "solved" (primal
feasibility, and a dual residual ``e``: the stationarity residual with the box multipliers
chosen optimally, i.e. ``∇_j`` except at a bound its gradient pushes against), but with
``‖e‖∞ ≤ 10⁻¹² (1 + σ)``, ``σ`` the largest magnitude the gradient is summed from (so that
``10⁻¹⁶ σ`` bounds the rounding of the computed ``e``; measured ``≤ 2.5·10⁻¹⁶ σ``), where OSQP
stops at ``eps (1 + ‖Aᵀy‖∞)`` with ``eps = 10⁻⁶`` (primary) and ``10⁻⁵`` (fallback). With
multipliers of the right signs, ``u`` then exactly minimises the QP's cost minus ``eᵀu`` over its
feasible set, and strong monotonicity gives ``‖u − u*‖₂ ≤ ‖e‖₂ / λ_min(Q)``.

* Box projection: when ``Q`` is diagonal and the clipped ``u_ref`` already satisfies
  ``G u ≤ h`` (``u_ref`` left only the joint-limit box, about a quarter of the active steps),
  that clipped input is the exact solution (the box projection is separable in a diagonal norm,
  and optimal on the superset).
* Active set (primary, :func:`_active_set_solution`): the penalty start's violated rows ``A``
  and held joints ``B`` are taken as the active set; the equality-constrained QP on it gives
  ``u`` and row multipliers ``λ``, accepted when ``λ ≥ 0``, ``u`` lies in the box and satisfies
  every row within ``tolerance`` (the test OSQP's solutions must pass), and ``e`` is as small
  as above. Complementarity holds by construction (``λ = 0`` off ``A``, the rows of ``A`` are
  equalities, up to a rounding residual — measured ``≤ 1.5·10⁻¹⁴`` — by which ``h`` is shifted
  for ``u`` to be optimal). Measured on the states of two benchmark runs that need a QP: 445
  of 465 certified, within 7·10⁻¹⁴ of OSQP at ``eps = 10⁻¹⁰`` with polishing; OSQP solves the
  rest.
* Slack certificate (fallback, :func:`_kkt_certified`): with the slacks eliminated
  (``s = (G u − h)⁺`` is optimal for any ``u``) the slack QP of item 2 below is
  ``min F(u) = ½‖u − u_ref‖²_Q + ½ w ‖(G u − h)⁺‖²`` over the box, which the Newton point
  minimises; ``z = [u; (G u − h)⁺]`` with the start's multipliers (``w s`` for the rows, 0 for
  ``s ≥ 0``, ``−(∇F − e)`` for the box) is primal feasible, complementary and of the right
  signs exactly, and its stationarity residual is ``e``. Measured on the fallback states of two
  benchmark runs (1025): certified on all, ``σ ≤ 3·10⁶`` (so ``‖u − u*‖₂ ≤ 10⁻⁵`` rad/s²
  guaranteed), within 7·10⁻¹¹ of OSQP at ``eps = 10⁻¹⁰`` with polishing; on one of them the
  fallback workspace's single OSQP iteration from this start had returned a point 1.3 rad/s²
  away with a higher cost.

Status handling (a shield that returns an unsolved iterate is a safety bug):

1. ``"solved"``: a certified box projection or active-set solution (above), or OSQP reports
   solved and the solution satisfies the constraints within ``tolerance``; it is clipped into
   the box.
2. ``"fallback"`` otherwise (``U_S`` and the box do not intersect, or OSQP did not deliver): the
   slack-relaxed QP, one slack per row,

       min_{u, s}  ‖u − u_ref‖²_Q + w ‖s‖²   s.t.  G u − s ≤ h,  s ≥ 0,  lo ≤ u ≤ hi,

   which is always feasible. With ``w = slack_weight · max(Q)`` large it minimises the violation
   of ``U_S`` inside the box — for the sampled rows the predicted φ overshoot of every pair, in
   m² — and then stays close to ``u_ref``. Its certified minimiser is returned (above); else it
   is solved in its own persistent workspace (OSQP's scaling on: the weights 1 and ``w`` need
   it; ``10·eps``), and OSQP's solution, clipped into the box, is returned when OSQP reports it
   solved. ADMM can stall on such lexicographic weights (OSQP stops at ``max_iter`` on badly
   scaled instances); then the returned input is whichever of OSQP's last iterate (clipped) and
   maximal braking ``clip(−θ̇/t_s, lo, hi)`` has the smaller violation ``‖(G u − h)⁺‖²``,
   evaluated exactly: never worse than braking, and always finite.
   (Preferring braking over a *solved* slack solution whenever it violates the linearised rows
   less let the hand reach the arm in a closed-loop stress run: the rows are a one-period
   model, and braking gives up the evasive motion the slack solution keeps. One slack shared by
   all rows, minimising only the worst pair's overshoot, solves about twice as fast but let a
   cornered arm be reached in the closed-loop safety tests, where per-row slacks push every pair
   apart.)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from shields._jit import kernel
from shields.exceptions import ShieldInputError

_INF = 1e30  # OSQP_INFTY
_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
#: Penalty weight (relative to ``max(Q)``) of the primary's warm start on unit rows: the start
#: violates an active row by ``y/w``, i.e. 10⁻⁵ rad/s² for a multiplier of 10⁴.
_PRIMARY_PENALTY = 1e9
#: Threshold of the KKT certificates' stationarity residual, relative to the size of the terms of
#: the gradient (:func:`_kkt_certified`, :func:`_active_set_solution`): about 5000 times their
#: rounding error (module doc).
_CERTIFICATE = 1e-12
_ROW_INFEASIBLE, _BOX_SOLVES, _QP, _SLACK_CERTIFIED, _ACTIVE_SET = 0, 1, 2, 3, 4  # cases of _primary_data


class ProjectionResult(NamedTuple):
    """Result of :meth:`SafeProjection.solve`: ``u`` and ``status`` (``"solved"``/``"fallback"``).

    ``osqp_status`` is OSQP's status text of the primary QP, or ``"box projection"`` /
    ``"active set"`` (solved in closed form and certified, OSQP not called) or ``"row infeasible
    in box"`` (primary QP skipped). ``path`` says what produced ``u``: ``"box projection"``,
    ``"active set"``, ``"osqp"`` (OSQP solved the primary QP), or for a fallback ``"slack
    certificate"`` (the certified minimiser of the slack QP, OSQP not called), ``"slack osqp"``
    (OSQP solved the slack QP), ``"slack osqp iterate"`` or ``"braking"`` (OSQP did not solve
    it; module doc, item 2).
    """

    u: np.ndarray
    status: str
    osqp_status: str
    path: str


def _settings(eps: float, well_scaled: bool) -> dict:
    # Termination is checked every iteration: from the penalty-form start (module doc) OSQP
    # usually terminates after the first one; polishing then returns the active-set solution.
    settings = dict(eps_abs=eps, eps_rel=eps, polishing=True, verbose=False, warm_starting=True, max_iter=4000,
                    adaptive_rho=True, check_termination=1)
    if well_scaled:
        # Measured on the active states of scripts/bench_shield.py (unit rows, Q ~ I): rho = 0.3
        # without Ruiz scaling halves the iterations of OSQP's defaults.
        settings.update(rho=0.3, scaling=0)
    else:
        # The least-violation QP (an LP with a small quadratic term) needs OSQP's Ruiz scaling,
        # which every update of A recomputes: 4 passes instead of the default 10 cut the update
        # from ~16 to ~6 µs, and from a zero start (no Newton start) ADMM converged on all the
        # benchmark's fallback states with either (median 152 vs 162 iterations, same
        # violations); 2 passes did not. Its start is its minimiser (the penalty form is the same
        # objective), so polishing finds nothing to improve (measured: the same violations on
        # those states) and is skipped; it took a third of the fallback's time.
        settings.update(polishing=False, scaling=4)
    return settings


class _Workspace:
    """One OSQP problem with fixed sparsity, updated and solved through OSQP's compiled solver.

    ``osqp.OSQP.update`` and ``solve`` spend about 25 µs per call in Python (re-clipping the
    bounds, caching data for derivatives, building result namespaces) on top of a ~20 µs solve of
    this size; a shield calls them every control step, so after the public ``setup`` the
    extension's ``update_data_vec``/``update_data_mat``/``solve`` are called directly (the same
    calls ``osqp.OSQP`` makes). Bounds are kept within ``±OSQP_INFTY`` by the caller.

    The compiled solver cannot be pickled: a pickle or deep copy holds the setup data and sets
    the problem up afresh (what a new workspace would be; OSQP's adapted ρ does not carry over).
    """

    def __init__(self, P, q, A, lower, upper, eps: float, well_scaled: bool):
        # Copies: the caller reuses its q/lower/upper buffers as the per-solve data.
        self._setup = (P.copy(), np.array(q, dtype=float), A.copy(), np.array(lower, dtype=float),
                       np.array(upper, dtype=float), float(eps), bool(well_scaled))
        self._qp = osqp.OSQP()
        self._qp.setup(P, q, A, lower, upper, **_settings(eps, well_scaled))
        self._solver = self._qp._solver

    def __getstate__(self) -> dict:
        return {"setup": self._setup}

    def __setstate__(self, state: dict) -> None:
        self.__init__(*state["setup"])  # type: ignore[misc]  # rebuild the solver from the setup data

    def solve(
        self, q: np.ndarray, Ax: np.ndarray, lower: np.ndarray, upper: np.ndarray, x0: np.ndarray,
        y0: np.ndarray,
    ) -> tuple[np.ndarray | None, bool, str]:
        """Update ``q``, the values of ``A`` (CSC order) and the bounds; solve from ``(x0, y0)``.

        Returns:
            ``(x, solved, status)``: a copy of OSQP's last iterate (``None`` unless finite),
            whether OSQP reports it solved, and OSQP's status text.
        """
        solver = self._solver
        # Positional (q, l, u), (P_x, P_i, A_x, A_i), (x, y): pybind11's keyword matching costs more.
        solver.update_data_vec(q, lower, upper)
        solver.update_data_mat(None, None, Ax, None)
        solver.warm_start(x0, y0)
        solver.solve()
        info = solver.info
        x = solver.solution.x  # a copy (OSQP's own vector is reused by the next solve)
        return (x if np.isfinite(x).all() else None), info.status_val == _SOLVED, info.status


class SafeProjection:
    """Persistent OSQP solver for eq. (14) with fixed sparsity.

    Args:
        nv: number of joints.
        max_rows: constant number of ``U_S`` rows allocated.
        Q: ``(nv, nv)`` positive definite weight, or ``(nv,)`` diagonal.
        eps: OSQP ``eps_abs = eps_rel``.
        tolerance: accepted constraint violation of a "solved" result.
        slack_weight: weight ``w`` of the slacks in the fallback QP (relative to ``max(Q)``).
    """

    def __init__(
        self,
        nv: int,
        max_rows: int,
        Q: np.ndarray | None = None,
        eps: float = 1e-6,
        tolerance: float = 1e-6,
        slack_weight: float = 1e9,
    ):
        Q = np.eye(nv) if Q is None else np.asarray(Q, dtype=float)
        if Q.ndim == 1:
            Q = np.diag(Q)
        if Q.shape != (nv, nv) or not np.all(np.isfinite(Q)):
            raise ShieldInputError(f"Q must be a finite ({nv}, {nv}) matrix or ({nv},) diagonal, got {Q.shape}")
        Q = 0.5 * (Q + Q.T)
        if np.linalg.eigvalsh(Q).min() <= 0:
            raise ShieldInputError("Q must be positive definite")
        self.nv, self.m, self.Q = nv, max_rows, Q
        self.tolerance = tolerance
        self._diagonal = not np.any(Q - np.diag(np.diag(Q)))
        m = max_rows
        q_scale = float(np.max(np.diag(Q)))
        # Primary QP: A = [G; I] with G dense (fixed pattern); CSC data order is, per column j,
        # G[0..m-1, j] then the identity's 1 (see _write_columns). Rows enter scaled to unit norm.
        A = sp.csc_matrix(np.vstack([np.ones((m, nv)), np.eye(nv)]))
        self._A_val = A.data.copy()
        self._l = np.full(m + nv, -_INF)
        self._u = np.full(m + nv, _INF)
        self._q = np.zeros(nv)
        self._x = np.zeros(nv)
        self._y = np.zeros(m + nv)
        self._w_primary = _PRIMARY_PENALTY * q_scale
        P = sp.triu(sp.csc_matrix(Q), format="csc")
        self._qp = _Workspace(P, np.zeros(nv), A, self._l, self._u, eps, well_scaled=True)
        # Slack QP over z = [u; s]: P = Q ⊕ w I, A = [[G, −I]; [0, I]; [I, 0]]; CSC data order:
        # per column j < nv, G[:, j] then the box's 1 (as the primary); per slack column, −1, 1.
        self._w = slack_weight * q_scale
        P2 = sp.triu(sp.block_diag([sp.csc_matrix(Q), self._w * sp.eye(m)], format="csc"), format="csc")
        A2 = sp.csc_matrix(np.block(
            [[np.ones((m, nv)), -np.eye(m)], [np.zeros((m, nv)), np.eye(m)], [np.eye(nv), np.zeros((nv, m))]]
        ))
        self._A2_val = A2.data.copy()
        self._l2 = np.concatenate([np.full(m, -_INF), np.zeros(m + nv)])
        self._u2 = np.full(2 * m + nv, _INF)
        self._q2 = np.zeros(nv + m)
        self._x2 = np.zeros(nv + m)
        self._y2 = np.zeros(2 * m + nv)
        self._slack_buffers = (self._q2, self._A2_val, self._l2, self._u2, self._x2, self._y2)
        self._slack = _Workspace(P2, self._q2, A2, self._l2, self._u2, 10.0 * eps, well_scaled=False)

    def solve(
        self, u_ref: np.ndarray, G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray, brake: np.ndarray
    ) -> ProjectionResult:
        """Project ``u_ref`` onto ``{G u ≤ h} ∩ [lo, hi]``.

        Args:
            u_ref: reference input, ``(nv,)``.
            G: ``(k, nv)`` with ``k ≤ max_rows``.
            h: ``(k,)``; ``+inf`` allowed.
            lo: lower box bound, ``lo ≤ hi``.
            hi: upper box bound.
            brake: last-resort input (clipped into the box).

        Returns:
            :class:`ProjectionResult`.
        """
        k, m = G.shape[0], self.m
        if k > m:
            raise ShieldInputError(f"at most {m} safe-set rows were allocated, got {k}")
        G = np.ascontiguousarray(G, dtype=float)
        h = np.minimum(np.asarray(h, dtype=float), _INF)  # +inf → OSQP_INFTY (no row)
        case = _primary_data(G, h, lo, hi, u_ref, self.Q, self._diagonal, self._w_primary, self.tolerance, m,
                             self._q, self._A_val, self._l, self._u, self._x, self._y, self._w,
                             _CERTIFICATE, self._slack_buffers)
        if case == _SLACK_CERTIFIED:
            return ProjectionResult(self._x2[: self.nv].copy(), "fallback", "row infeasible in box",
                                    "slack certificate")
        if case == _ROW_INFEASIBLE:  # _primary_data has written the slack QP's data
            u, path = self._fallback(u_ref, G, h, lo, hi, brake, written=True)
            return ProjectionResult(u, "fallback", "row infeasible in box", path)
        if case == _BOX_SOLVES:
            return ProjectionResult(self._x.copy(), "solved", "box projection", "box projection")
        if case == _ACTIVE_SET:
            return ProjectionResult(self._x.copy(), "solved", "active set", "active set")
        x, solved, status = self._qp.solve(self._q, self._A_val, self._l, self._u, self._x, self._y)
        if solved and x is not None:
            u = np.minimum(np.maximum(x, lo), hi)
            if _satisfies(G, h, u, self.tolerance):
                return ProjectionResult(u, "solved", status, "osqp")
        u, path = self._fallback(u_ref, G, h, lo, hi, brake)
        return ProjectionResult(u, "fallback", status, path)

    def _fallback(self, u_ref, G, h, lo, hi, brake, written: bool = False) -> tuple[np.ndarray, str]:
        """Slack-QP input and its path (module doc, item 2): certified, OSQP's, or braking if that violates less.

        ``written``: the slack QP's data are in place and its start is not certified.
        """
        if not written and _slack_data(G, h, lo, hi, u_ref, self.Q, self._w, self.m, _CERTIFICATE,
                                       *self._slack_buffers):
            return self._x2[: self.nv].copy(), "slack certificate"
        x, solved, _status = self._slack.solve(self._q2, self._A2_val, self._l2, self._u2, self._x2, self._y2)
        u = None if x is None else np.minimum(np.maximum(x[: self.nv], lo), hi)
        if solved and u is not None:
            return u, "slack osqp"
        u_brake = np.clip(np.nan_to_num(brake), lo, hi)
        if u is not None and _violation(G, h, u) <= _violation(G, h, u_brake):
            return u, "slack osqp iterate"
        return u_brake, "braking"


@kernel
def _primary_data(G, h, lo, hi, u_ref, Q, diagonal, w, tolerance, m, q, Ax, lower, upper, x, y, w_slack,
                  certificate_tol, slack):  # pragma: no cover - compiled
    """Data and warm start of the primary workspace, in place; returns which case applies.

    ``_ROW_INFEASIBLE``/``_SLACK_CERTIFIED``: a row is infeasible in the box (:func:`_unit_rows`);
    the fallback's start is computed instead (:func:`_slack_data` with weight ``w_slack`` into the
    buffers ``slack``), saving the fallback a call: ``_SLACK_CERTIFIED`` if it is certified
    optimal (its ``u`` is then the fallback's solution), else ``_ROW_INFEASIBLE`` with the slack
    QP's data written too.
    ``_BOX_SOLVES``: ``Q`` is diagonal and the clipped ``u_ref`` satisfies the rows; it is the
    solution (module doc) and in ``x``. ``_ACTIVE_SET``: the start's active set gave a certified
    solution (:func:`_active_set_solution`), which is in ``x``. ``_QP``: ``q = −Q u_ref``,
    ``A = [G_unit; I]`` (CSC values), the bounds ``[−∞, h_unit] × [lo, hi]`` and the
    penalty-form start ``(x, y)``, for OSQP. ``certificate_tol``: the certificates' threshold
    (``_CERTIFICATE``).
    """
    k, nv = G.shape
    G_unit, h_unit, feasible = _unit_rows(G, h, lo, hi, tolerance)
    if not feasible:
        if _slack_data(G, h, lo, hi, u_ref, Q, w_slack, m, certificate_tol, slack[0], slack[1], slack[2], slack[3],
                       slack[4], slack[5]):
            return _SLACK_CERTIFIED
        return _ROW_INFEASIBLE
    for j in range(nv):
        x[j] = min(max(u_ref[j], lo[j]), hi[j])
    if diagonal and _satisfies(G, h, x, 0.0):
        return _BOX_SOLVES
    _penalty_start(Q, u_ref, G_unit, h_unit, lo, hi, w, m, False, x, y)
    if _active_set_solution(Q, u_ref, G_unit, h_unit, G, h, lo, hi, tolerance, certificate_tol, x):
        return _ACTIVE_SET
    _write_qp(G_unit, h_unit, lo, hi, u_ref, Q, m, m, q, Ax, lower, upper)  # only OSQP needs them
    return _QP


@kernel
def _active_set_solution(Q, u_ref, G, h, G_rows, h_rows, lo, hi, tolerance, certificate_tol,
                         x):  # pragma: no cover - compiled
    """Eq. (14) on the active set of the penalty start ``x``; written to ``x`` if its KKT conditions hold.

    The active set: the rows ``A`` of ``G u ≤ h`` (unit rows) that ``x`` violates and the joints
    ``B`` it holds at a bound. With ``u_B`` at those bounds, the stationary point of
    ``½‖u − u_ref‖²_Q`` on ``G_A u = h_A`` is ``u_F = v − M λ`` with ``M = Q_FF⁻¹ G_AFᵀ``,
    ``v = Q_FF⁻¹ (Q u_ref − Q_·B u_B)_F`` and ``(G_AF M) λ = G_AF v − (h_A − G_AB u_B)``. It is
    accepted (returns ``True``) when it satisfies the KKT conditions of eq. (14) (module doc):
    ``λ ≥ 0``, ``u_F`` in the box, every row of ``G_rows u ≤ h_rows`` within ``tolerance`` (the
    test OSQP's solutions pass), and the stationarity test of ``Q(u − u_ref) + G_Aᵀλ``
    (:func:`_stationary`). Returns ``False`` (``x`` unchanged) otherwise, or if ``|A| > |F|``
    or a factorisation fails.
    """
    k, nv = G.shape
    u, is_free = x.copy(), np.empty(nv, dtype=np.bool_)
    free, act = np.empty(nv, dtype=np.int64), np.empty(k, dtype=np.int64)
    nf, na = 0, 0
    for j in range(nv):
        is_free[j] = lo[j] < u[j] < hi[j]
        if is_free[j]:
            free[nf] = j
            nf += 1
        else:
            u[j] = lo[j] if u[j] <= lo[j] else hi[j]
    for i in range(k):
        acc = -h[i]
        for j in range(nv):
            acc += G[i, j] * u[j]
        if acc > 0.0:
            act[na] = i
            na += 1
    if na > nf:
        return False
    # [M, v] = Q_FF⁻¹ [G_AFᵀ, (Q u_ref − Q_·B u_B)_F]
    Q_FF, Mv = np.empty((nf, nf)), np.empty((nf, na + 1))
    for a in range(nf):
        j = free[a]
        for b in range(nf):
            Q_FF[a, b] = Q[j, free[b]]
        for p in range(na):
            Mv[a, p] = G[act[p], j]
        acc = 0.0
        for b in range(nv):
            acc += Q[j, b] * (u_ref[b] if is_free[b] else u_ref[b] - u[b])
        Mv[a, na] = acc
    if not _cholesky_solve(Q_FF, Mv):
        return False
    # (G_AF M) λ = G_AF v − (h_A − G_AB u_B)
    S, lam = np.empty((na, na)), np.empty((na, 1))
    for p in range(na):
        i = act[p]
        for r in range(na):
            acc = 0.0
            for a in range(nf):
                acc += G[i, free[a]] * Mv[a, r]
            S[p, r] = acc
        acc = -h[i]
        for a in range(nf):
            acc += G[i, free[a]] * Mv[a, na]
        for j in range(nv):
            if not is_free[j]:
                acc += G[i, j] * u[j]
        lam[p, 0] = acc
    if not _cholesky_solve(S, lam):
        return False
    for p in range(na):
        if not lam[p, 0] >= 0.0:  # also False for NaN
            return False
    for a in range(nf):
        acc = Mv[a, na]
        for p in range(na):
            acc -= Mv[a, p] * lam[p, 0]
        u[free[a]] = acc
        if not lo[free[a]] <= acc <= hi[free[a]]:
            return False
    mu = np.zeros(k)  # the rows' multipliers: λ on A, 0 elsewhere
    for p in range(na):
        mu[act[p]] = lam[p, 0]
    if not (_stationary(Q, u_ref, G, mu, np.abs(mu), lo, hi, u, certificate_tol)
            and _satisfies(G_rows, h_rows, u, tolerance)):
        return False
    x[:] = u
    return True


@kernel
def _stationary(Q, u_ref, G, mu, weight, lo, hi, u, tol):  # pragma: no cover - compiled
    """The stationarity test of both certificates (module doc) for ``u`` in the box and row multipliers ``mu``.

    ``e``: the gradient ``Q(u − u_ref) + Gᵀmu``, without the components of joints held at a
    bound by it (their box multipliers take them up); accepted when ``‖e‖∞ ≤ tol · (1 + ‖σ‖∞)``
    with ``σ_j = Σ_b |Q_jb| (|u_b| + |u_ref,b|) + Σ_i |G_ij| weight_i``, a bound on the magnitudes
    ``e_j`` is computed from (``weight_i ≥ |mu_i|``), so that ``10⁻¹⁶ σ_j`` bounds its rounding.
    """
    k, nv = G.shape
    residual, scale = 0.0, 0.0
    for a in range(nv):
        g, sigma = 0.0, 0.0
        for b in range(nv):
            g += Q[a, b] * (u[b] - u_ref[b])
            sigma += abs(Q[a, b]) * (abs(u[b]) + abs(u_ref[b]))
        for i in range(k):
            if weight[i] > 0.0:
                g += mu[i] * G[i, a]
                sigma += abs(G[i, a]) * weight[i]
        if not ((u[a] <= lo[a] and g >= 0.0) or (u[a] >= hi[a] and g <= 0.0)):
            residual = max(residual, abs(g))
        scale = max(scale, sigma)
    return residual <= tol * (1.0 + scale)


@kernel
def _cholesky_solve(M, B):  # pragma: no cover - compiled
    """``B ← M⁻¹ B`` for a symmetric positive definite ``M``, in place (``M`` becomes its Cholesky factor).

    Returns ``False`` (``B`` unchanged) when a pivot is not positive, relative to ``10⁻¹²`` of
    its diagonal entry: ``M`` is not (numerically) positive definite.
    """
    n = M.shape[0]
    for a in range(n):
        for b in range(a + 1):
            acc = M[a, b]
            for c in range(b):
                acc -= M[a, c] * M[b, c]
            if a == b:
                if not acc > 1e-12 * abs(M[a, a]):
                    return False
                M[a, a] = np.sqrt(acc)
            else:
                M[a, b] = acc / M[b, b]
    for col in range(B.shape[1]):
        for a in range(n):
            acc = B[a, col]
            for c in range(a):
                acc -= M[a, c] * B[c, col]
            B[a, col] = acc / M[a, a]
        for a in range(n - 1, -1, -1):
            acc = B[a, col]
            for c in range(a + 1, n):
                acc -= M[c, a] * B[c, col]
            B[a, col] = acc / M[a, a]
    return True


@kernel
def _slack_data(G, h, lo, hi, u_ref, Q, w, m, certificate_tol, q, Ax, lower, upper, x,
                y):  # pragma: no cover - compiled
    """Warm start of the fallback's slack QP over ``z = [u; s]``, and its data unless the start is certified.

    The penalty-form start ``(x, y)``; then, if :func:`_kkt_certified` (threshold
    ``certificate_tol``) does not accept its ``u = x[:nv]``, the data OSQP needs: ``q = [−Q u_ref;
    0]``, ``A``'s ``u`` columns ``[G; 0; I]`` (its slack columns are constant) and the bounds
    ``[−∞, h] × [0, ∞] × [lo, hi]``. Returns whether the start is certified.
    """
    _penalty_start(Q, u_ref, G, h, lo, hi, w, m, True, x, y)
    if _kkt_certified(Q, u_ref, G, h, lo, hi, w, x[: G.shape[1]], certificate_tol):
        return True
    _write_qp(G, h, lo, hi, u_ref, Q, m, 2 * m, q, Ax, lower, upper)  # only OSQP needs them
    return False


@kernel
def _kkt_certified(Q, u_ref, G, h, lo, hi, w, u, tol):  # pragma: no cover - compiled
    """Whether ``u`` minimises ``F = ½‖u − u_ref‖²_Q + ½ w ‖(G u − h)⁺‖²`` over ``[lo, hi]`` (module doc).

    ``u`` must lie in the box and the stationarity residual ``e`` (``∇F`` without the components
    of joints held at a bound by their gradient) satisfy ``‖e‖∞ ≤ tol · (1 + ‖σ‖∞)``, where
    ``σ_j = Σ_b |Q_jb| (|u_b| + |u_ref,b|) + w Σ_i |G_ij| (Σ_l |G_il u_l| + |h_i|)`` (violated
    rows ``i``) bounds the magnitudes ``∇_j F`` is computed from, so ``10⁻¹⁶ σ_j`` bounds its
    rounding error.
    """
    k, nv = G.shape
    for a in range(nv):
        if not lo[a] <= u[a] <= hi[a]:  # also False for NaN
            return False
    mu, weight = np.zeros(k), np.zeros(k)  # the rows' multipliers w (G u − h)⁺, and their size bound
    for i in range(k):
        acc, mag = -h[i], abs(h[i])
        for j in range(nv):
            acc += G[i, j] * u[j]
            mag += abs(G[i, j] * u[j])
        if acc > 0.0:
            mu[i], weight[i] = w * acc, w * mag
    return _stationary(Q, u_ref, G, mu, weight, lo, hi, u, tol)


@kernel
def _write_qp(G, h, lo, hi, u_ref, Q, m, box_row, q, Ax, lower, upper):  # pragma: no cover - compiled
    """Write one workspace's QP data in place (its warm start is :func:`_penalty_start`'s).

    ``q[:nv] = −Q u_ref``, ``G`` into ``A``'s ``u`` columns, the row bounds ``h`` (unused rows
    ``∞``) and the box ``[lo, hi]`` from row ``box_row`` on: every entry an update changes, so
    OSQP's data are whole after any call.
    """
    k, nv = G.shape
    for a in range(nv):
        acc = 0.0
        for b in range(nv):
            acc -= Q[a, b] * u_ref[b]
        q[a] = acc
    _write_columns(G, m, Ax)
    for i in range(m):
        upper[i] = h[i] if i < k else _INF
    for j in range(nv):
        lower[box_row + j], upper[box_row + j] = lo[j], hi[j]


@kernel
def _unit_rows(G, h, lo, hi, tolerance):  # pragma: no cover - compiled
    """Rows scaled to unit norm (the same set, better conditioned for OSQP) and whether each is feasible in the box.

    A row ``g u ≤ h`` is infeasible in the box when ``Σ_j min(g_j lo_j, g_j hi_j) > h``; rows
    with ``h = OSQP_INFTY`` stay at ``OSQP_INFTY``.
    """
    k, nv = G.shape
    G_unit, h_unit = np.empty((k, nv)), np.empty(k)
    feasible = True
    for i in range(k):
        low, sq = 0.0, 0.0
        for j in range(nv):
            g = G[i, j]
            low += min(g * lo[j], g * hi[j])
            sq += g * g
        if low > h[i] + tolerance * (1.0 + abs(h[i])):
            feasible = False
        scale = 1.0 / max(np.sqrt(sq), 1e-12)
        for j in range(nv):
            G_unit[i, j] = G[i, j] * scale
        h_unit[i] = h[i] * scale if h[i] < _INF else _INF
    return G_unit, h_unit, feasible


@kernel
def _write_columns(G, m, Ax):  # pragma: no cover - compiled
    """Write ``G`` (rows ``k..m-1``: 0) and the box's 1 into the ``u`` columns of a CSC ``A`` (values, in place).

    Both workspaces store, per column ``j < nv``, ``G[0..m-1, j]`` and then the box's 1.
    """
    k, nv = G.shape
    for j in range(nv):
        base = j * (m + 1)
        for i in range(k):
            Ax[base + i] = G[i, j]
        for i in range(k, m):
            Ax[base + i] = 0.0
        Ax[base + m] = 1.0


@kernel
def _penalty_newton(Q, u_ref, G, h, lo, hi, w, max_iter=30):  # pragma: no cover - compiled
    """Projected Newton method for ``min ½(u − u_ref)ᵀQ(u − u_ref) + ½ w ‖(G u − h)⁺‖²`` over ``[lo, hi]``.

    Bertsekas' method for simple bounds: from the clipped ``u_ref``, a Newton step on the joints
    not held at a bound by the gradient, on the quadratic piece of the current violated rows,
    then a projected Armijo backtracking. A joint within ``ε = min(10⁻⁶, ‖u − clip(u − ∇)‖∞)``
    of a bound its gradient pushes against counts as held (Bertsekas' ε-active set) and takes a
    diagonally scaled gradient step ``−∇_j / H_jj`` instead: with exact activity, a joint a hair
    inside its bound gets a Newton component through it, the projection cancels that component
    and what is left need not descend (measured: stalls on 1 of 520 fallback states). The
    objective is a convex piecewise quadratic, so it ends, typically after 2–5 steps, on the
    minimiser.
    """
    k, nv = G.shape
    u, trial = np.empty(nv), np.empty(nv)
    for j in range(nv):
        u[j] = min(max(u_ref[j], lo[j]), hi[j])
    f = _penalty_value(Q, u_ref, G, h, w, u)
    grad, step, H, L = np.empty(nv), np.empty(nv), np.empty((nv, nv)), np.zeros((nv, nv))
    free = np.empty(nv, dtype=np.bool_)
    for _ in range(max_iter):
        for a in range(nv):
            acc = 0.0
            for b in range(nv):
                acc += Q[a, b] * (u[b] - u_ref[b])
                H[a, b] = Q[a, b]
            grad[a] = acc
        for i in range(k):
            r = -h[i]
            for j in range(nv):
                r += G[i, j] * u[j]
            if r > 0.0:
                for a in range(nv):
                    grad[a] += w * r * G[i, a]
                    for b in range(nv):
                        H[a, b] += w * G[i, a] * G[i, b]
        eps = 0.0  # ε-active set: ε = min(10⁻⁶, ‖u − clip(u − ∇)‖∞)
        for j in range(nv):
            eps = max(eps, abs(u[j] - min(max(u[j] - grad[j], lo[j]), hi[j])))
        eps = min(eps, 1e-6)
        for j in range(nv):
            free[j] = not ((u[j] <= lo[j] + eps and grad[j] > 0.0) or (u[j] >= hi[j] - eps and grad[j] < 0.0))
        # Newton step on the free joints: Cholesky H_FF = L Lᵀ, then L Lᵀ step_F = −grad_F.
        for a in range(nv):
            step[a] = -grad[a] / H[a, a]
            if not free[a]:
                continue
            for b in range(a + 1):
                if free[b]:
                    acc = H[a, b]
                    for c in range(b):
                        if free[c]:
                            acc -= L[a, c] * L[b, c]
                    L[a, b] = np.sqrt(max(acc, 1e-300)) if a == b else acc / L[b, b]
        for a in range(nv):
            if free[a]:
                acc = -grad[a]
                for c in range(a):
                    if free[c]:
                        acc -= L[a, c] * step[c]
                step[a] = acc / L[a, a]
        for a in range(nv - 1, -1, -1):
            if free[a]:
                acc = step[a]
                for c in range(a + 1, nv):
                    if free[c]:
                        acc -= L[c, a] * step[c]
                step[a] = acc / L[a, a]
        t, accepted = 1.0, False
        for _ in range(40):
            decrease = 0.0
            for j in range(nv):
                trial[j] = min(max(u[j] + t * step[j], lo[j]), hi[j])
                decrease += grad[j] * (trial[j] - u[j])
            f_trial = _penalty_value(Q, u_ref, G, h, w, trial)
            if f_trial <= f + 1e-4 * decrease:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            break
        moved, size = 0.0, 0.0
        for j in range(nv):
            moved = max(moved, abs(trial[j] - u[j]))
            size = max(size, abs(trial[j]))
            u[j] = trial[j]
        f = f_trial
        if moved <= 1e-12 * (1.0 + size):
            break
    return u


@kernel
def _penalty_value(Q, u_ref, G, h, w, u):  # pragma: no cover - compiled
    """``½(u − u_ref)ᵀQ(u − u_ref) + ½ w ‖(G u − h)⁺‖²``."""
    k, nv = G.shape
    total = 0.0
    for a in range(nv):
        acc = 0.0
        for b in range(nv):
            acc += Q[a, b] * (u[b] - u_ref[b])
        total += 0.5 * (u[a] - u_ref[a]) * acc
    for i in range(k):
        r = -h[i]
        for j in range(nv):
            r += G[i, j] * u[j]
        if r > 0.0:
            total += 0.5 * w * r * r
    return total


@kernel
def _penalty_start(Q, u_ref, G, h, lo, hi, w, m, slack, x, y):  # pragma: no cover - compiled
    """Warm start ``(x, y)`` of a workspace from the penalty form's minimiser ``u`` (module doc), in place.

    Multipliers (OSQP's signs, ``P x + q + Aᵀ y = 0``): ``w (g_i u − h_i)⁺`` for the rows,
    ``−∇`` of the penalty form for the box, 0 for the slacks' ``s ≥ 0``. Layouts:
    ``x = u``, ``y = [rows (m); box]`` for the primary; ``x = [u; s]``,
    ``y = [rows (m); s ≥ 0 (m); box]`` with ``s = (G u − h)⁺`` for the slack QP.
    """
    k, nv = G.shape
    u = _penalty_newton(Q, u_ref, G, h, lo, hi, w)
    box = 2 * m if slack else m
    for a in range(nv):
        x[a] = u[a]
        acc = 0.0
        for b in range(nv):
            acc += Q[a, b] * (u[b] - u_ref[b])
        y[box + a] = -acc
    for i in range(m):
        s = 0.0
        if i < k:
            r = -h[i]
            for j in range(nv):
                r += G[i, j] * u[j]
            s = max(r, 0.0)
        y[i] = w * s
        for a in range(nv):
            if i < k:
                y[box + a] -= w * s * G[i, a]
        if slack:
            x[nv + i] = s
            y[m + i] = 0.0


@kernel
def _satisfies(G, h, u, tolerance):  # pragma: no cover - compiled
    """``G u ≤ h`` within ``tolerance · (1 + |h|)`` for every row."""
    for i in range(G.shape[0]):
        acc = 0.0
        for j in range(G.shape[1]):
            acc += G[i, j] * u[j]
        if acc > h[i] + tolerance * (1.0 + abs(h[i])):
            return False
    return True


@kernel
def _violation(G, h, u):  # pragma: no cover - compiled
    """``‖(G u − h)⁺‖²``."""
    total = 0.0
    for i in range(G.shape[0]):
        acc = -h[i]
        for j in range(G.shape[1]):
            acc += G[i, j] * u[j]
        if acc > 0.0:
            total += acc * acc
    return total
