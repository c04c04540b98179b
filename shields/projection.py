"""Projection onto ``Ω ∩ U_S`` (paper eq. 14) with OSQP, never trusting an unsolved result.

    u* = argmin_u ‖u − u_ref‖²_Q   s.t.  G u ≤ h  (U_S, eq. 12),   lo ≤ u ≤ hi  (Ω ∩ Γ-interval).

The OSQP workspace is set up once with a *fixed* sparsity pattern: ``max_rows`` dense rows for
``G`` (unused rows get ``G = 0, h = +∞``) stacked on the identity for the box; every call does
one update of ``q``, the values of ``A`` and the bounds, and a warm-started solve
(:class:`_Workspace`).

Status handling (a shield that returns an unsolved iterate is a safety bug):

1. ``"solved"``: OSQP reports solved and the solution satisfies the constraints within
   ``tolerance``; it is clipped into the box.
2. ``"fallback"`` otherwise (``U_S`` and the box do not intersect, or OSQP did not deliver): the
   slack-relaxed QP, one slack per row,

       min_{u, s}  ‖u − u_ref‖²_Q + w ‖s‖²   s.t.  G u − s ≤ h,  s ≥ 0,  lo ≤ u ≤ hi,

   which is always feasible. With ``w = slack_weight · max(Q)`` large it minimises the violation
   of ``U_S`` inside the box — for the sampled rows the predicted φ overshoot of every pair, in
   m² — and then stays close to ``u_ref``. It has its own persistent workspace (OSQP's scaling
   on: the weights 1 and ``w`` need it; ``10·eps``). Its solution, clipped into the box, is
   returned when OSQP reports it solved. ADMM can stall on such lexicographic weights (OSQP
   stops at ``max_iter`` on badly scaled instances); then the returned input is whichever of
   OSQP's last iterate (clipped) and maximal braking ``clip(−θ̇/t_s, lo, hi)`` has the smaller
   violation ``‖(G u − h)⁺‖²``, evaluated exactly: never worse than braking, and always finite.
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


class ProjectionResult(NamedTuple):
    """Result of :meth:`SafeProjection.solve`: ``u`` and ``status`` (``"solved"``/``"fallback"``)."""

    u: np.ndarray
    status: str
    osqp_status: str


def _settings(eps: float, well_scaled: bool) -> dict:
    settings = dict(eps_abs=eps, eps_rel=eps, polishing=True, verbose=False, warm_starting=True, max_iter=4000,
                    adaptive_rho=True)
    if well_scaled:
        # Measured on the active states of scripts/bench_shield.py (unit rows, Q ~ I): rho = 0.3
        # without Ruiz scaling and a termination check every 5 iterations halves the iterations
        # of OSQP's defaults; polishing then returns the active-set solution exactly. The
        # least-violation QP (an LP with a small quadratic term) keeps OSQP's scaling.
        settings.update(rho=0.3, scaling=0, check_termination=5)
    return settings


class _Workspace:
    """One OSQP problem with fixed sparsity, updated and solved through OSQP's compiled solver.

    ``osqp.OSQP.update`` and ``solve`` spend about 25 µs per call in Python (re-clipping the
    bounds, caching data for derivatives, building result namespaces) on top of a ~20 µs solve of
    this size; a shield calls them every control step, so after the public ``setup`` the
    extension's ``update_data_vec``/``update_data_mat``/``solve`` are called directly (the same
    calls ``osqp.OSQP`` makes). Bounds are kept within ``±OSQP_INFTY`` by the caller.
    """

    def __init__(self, P, q, A, lower, upper, eps: float, well_scaled: bool):
        self._qp = osqp.OSQP()
        self._qp.setup(P, q, A, lower, upper, **_settings(eps, well_scaled))
        self._solver = self._qp._solver

    def solve(
        self, q: np.ndarray, Ax: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> tuple[np.ndarray | None, bool, str]:
        """Update ``q``, the values of ``A`` (CSC order) and the bounds; solve warm-started.

        Returns:
            ``(x, solved, status)``: a copy of OSQP's last iterate (``None`` unless finite),
            whether OSQP reports it solved, and OSQP's status text.
        """
        solver = self._solver
        solver.update_data_vec(q=q, l=lower, u=upper)
        solver.update_data_mat(P_x=None, P_i=None, A_x=Ax, A_i=None)
        solver.solve()
        info = solver.info
        x = np.array(solver.solution.x)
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
        slack_weight: float = 1e7,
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
        m = max_rows
        # Primary QP: A = [G; I] with G dense (fixed pattern); CSC data order is, per column j,
        # G[0..m-1, j] then the identity's 1 (see _primary_data).
        A = sp.csc_matrix(np.vstack([np.ones((m, nv)), np.eye(nv)]))
        self._l = np.full(m + nv, -_INF)
        self._u = np.full(m + nv, _INF)
        P = sp.triu(sp.csc_matrix(Q), format="csc")
        self._qp = _Workspace(P, np.zeros(nv), A, self._l, self._u, eps, well_scaled=True)
        # Slack QP over z = [u; s]: P = Q ⊕ w I, A = [[G, −I]; [0, I]; [I, 0]]; CSC data order:
        # per column j < nv, G[:, j] then the box's 1 (as the primary); per slack column, −1, 1.
        w = slack_weight * float(np.max(np.diag(Q)))
        P2 = sp.triu(sp.block_diag([sp.csc_matrix(Q), w * sp.eye(m)], format="csc"), format="csc")
        A2 = sp.csc_matrix(np.block(
            [[np.ones((m, nv)), -np.eye(m)], [np.zeros((m, nv)), np.eye(m)], [np.eye(nv), np.zeros((nv, m))]]
        ))
        self._A2_val = A2.data.copy()
        self._l2 = np.concatenate([np.full(m, -_INF), np.zeros(m + nv)])
        self._u2 = np.full(2 * m + nv, _INF)
        self._q2 = np.zeros(nv + m)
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
        q = -self.Q @ u_ref
        # A row that no input in the box satisfies makes the QP infeasible: skip to the fallback
        # (whose slacks stay in the rows' own units, e.g. predicted φ overshoot in m²).
        Ax = _primary_data(G, h, lo, hi, m, self.tolerance, self._u)
        if Ax is None:
            return ProjectionResult(self._fallback(u_ref, q, G, h, lo, hi, brake), "fallback", "row infeasible in box")
        self._l[m:] = lo
        x, solved, status = self._qp.solve(q, Ax, self._l, self._u)
        if solved and x is not None:
            u = np.clip(x, lo, hi)
            if _satisfies(G, h, u, self.tolerance):
                return ProjectionResult(u, "solved", status)
        return ProjectionResult(self._fallback(u_ref, q, G, h, lo, hi, brake), "fallback", status)

    def _fallback(self, u_ref, q, G, h, lo, hi, brake) -> np.ndarray:
        """Slack-QP input (module doc, item 2): OSQP's, or braking if that violates less."""
        k, nv, m = G.shape[0], self.nv, self.m
        Ax = self._A2_val
        _slack_data(G, m, Ax)
        self._q2[:nv] = q
        self._u2[:k] = h
        self._u2[k:m] = _INF
        self._l2[2 * m :] = lo
        self._u2[2 * m :] = hi
        x, solved, _status = self._slack.solve(self._q2, Ax, self._l2, self._u2)
        u_brake = np.clip(np.nan_to_num(brake), lo, hi)
        if x is None:
            return u_brake
        u = np.clip(x[:nv], lo, hi)
        if solved or _violation(G, h, u) <= _violation(G, h, u_brake):
            return u
        return u_brake


@kernel
def _primary_data(G, h, lo, hi, m, tolerance, u_out):  # pragma: no cover - compiled
    """Values of ``A = [G_unit; I]`` in CSC order and the upper bounds, or ``None`` if a row is infeasible.

    A row ``g u ≤ h`` is infeasible in the box when ``Σ_j min(g_j lo_j, g_j hi_j) > h``. Rows are
    scaled to unit norm (the same set, better conditioned for OSQP); unused rows are ``0 ≤ ∞``.
    ``u_out`` receives ``[h_unit; ∞…; hi]``.
    """
    k, nv = G.shape
    scale = np.empty(k)
    for i in range(k):
        low, sq = 0.0, 0.0
        for j in range(nv):
            g = G[i, j]
            low += min(g * lo[j], g * hi[j])
            sq += g * g
        if low > h[i] + tolerance * (1.0 + abs(h[i])):
            return None
        scale[i] = 1.0 / max(np.sqrt(sq), 1e-12)
        u_out[i] = h[i] * scale[i] if h[i] < _INF else _INF
    for i in range(k, m):
        u_out[i] = _INF
    for j in range(nv):
        u_out[m + j] = hi[j]
    Ax = np.empty((m + 1) * nv)
    for j in range(nv):
        base = j * (m + 1)
        for i in range(k):
            Ax[base + i] = G[i, j] * scale[i]
        for i in range(k, m):
            Ax[base + i] = 0.0
        Ax[base + m] = 1.0
    return Ax


@kernel
def _slack_data(G, m, Ax):  # pragma: no cover - compiled
    """Write ``G`` (unused rows 0) into the ``u`` columns of the fallback's ``A`` (CSC values) in place."""
    k, nv = G.shape
    for j in range(nv):
        base = j * (m + 1)
        for i in range(k):
            Ax[base + i] = G[i, j]
        for i in range(k, m):
            Ax[base + i] = 0.0
        Ax[base + m] = 1.0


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
