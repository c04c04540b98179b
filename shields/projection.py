"""Projection onto ``Ω ∩ U_S`` (paper eq. 14): certified closed forms, else OSQP; never an unsolved result.

    u* = argmin_u ‖u − u_ref‖²_Q   s.t.  G u ≤ h  (U_S, eq. 12),   lo ≤ u ≤ hi  (Ω ∩ Γ-interval).

The OSQP workspace is set up once with a *fixed* sparsity pattern: ``max_rows`` dense rows for
``G`` (unused rows get ``G = 0, h = +∞``) stacked on the identity for the box; a call that needs
OSQP does one update of ``q``, the values of ``A`` and the bounds, and a warm-started solve
(:class:`shields._osqp.Workspace`).

Warm start. ADMM's iteration count depends on its starting point: from the previous step's
solution OSQP needs ~45 iterations on the primary QP and 100–400 on the fallback's (whose
weights 1 and ``w`` differ by 10⁹). Every solve therefore starts from the minimiser of the
*penalty form* ``½‖u − u_ref‖²_Q + ½ w ‖(G u − h)⁺‖²`` over the box, found by a few steps of a
projected Newton method (:func:`shields._penalty.penalty_newton`; Bertsekas, "Projected Newton methods for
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
* Active set (primary, :func:`shields._certificates.active_set_solution`): the penalty start's violated rows ``A``
  and held joints ``B`` are taken as the active set; the equality-constrained QP on it gives
  ``u`` and row multipliers ``λ``, accepted when ``λ ≥ 0``, ``u`` lies in the box and satisfies
  every row within ``tolerance`` (the test OSQP's solutions must pass), and ``e`` is as small
  as above. Complementarity holds by construction (``λ = 0`` off ``A``, the rows of ``A`` are
  equalities, up to a rounding residual — measured ``≤ 1.5·10⁻¹⁴`` — by which ``h`` is shifted
  for ``u`` to be optimal). Measured on the states of two benchmark runs that need a QP: 445
  of 465 certified, within 7·10⁻¹⁴ of OSQP at ``eps = 10⁻¹⁰`` with polishing; OSQP solves the
  rest.
* Slack certificate (fallback, :func:`shields._certificates.kkt_certified`): with the slacks eliminated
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
import scipy.sparse as sp

from shields._certificates import CERTIFICATE, active_set_solution, kkt_certified, satisfies
from shields._jit import kernel
from shields._osqp import INF, Workspace, unit_rows, write_qp
from shields._penalty import penalty_start
from shields.exceptions import ShieldInputError

#: Penalty weight (relative to ``max(Q)``) of the primary's warm start on unit rows: the start
#: violates an active row by ``y/w``, i.e. 10⁻⁵ rad/s² for a multiplier of 10⁴.
_PRIMARY_PENALTY = 1e9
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
        self._l = np.full(m + nv, -INF)
        self._u = np.full(m + nv, INF)
        self._q = np.zeros(nv)
        self._x = np.zeros(nv)
        self._y = np.zeros(m + nv)
        self._w_primary = _PRIMARY_PENALTY * q_scale
        P = sp.triu(sp.csc_matrix(Q), format="csc")
        self._qp = Workspace(P, np.zeros(nv), A, self._l, self._u, eps, well_scaled=True)
        # Slack QP over z = [u; s]: P = Q ⊕ w I, A = [[G, −I]; [0, I]; [I, 0]]; CSC data order:
        # per column j < nv, G[:, j] then the box's 1 (as the primary); per slack column, −1, 1.
        self._w = slack_weight * q_scale
        P2 = sp.triu(sp.block_diag([sp.csc_matrix(Q), self._w * sp.eye(m)], format="csc"), format="csc")
        A2 = sp.csc_matrix(np.block(
            [[np.ones((m, nv)), -np.eye(m)], [np.zeros((m, nv)), np.eye(m)], [np.eye(nv), np.zeros((nv, m))]]
        ))
        self._A2_val = A2.data.copy()
        self._l2 = np.concatenate([np.full(m, -INF), np.zeros(m + nv)])
        self._u2 = np.full(2 * m + nv, INF)
        self._q2 = np.zeros(nv + m)
        self._x2 = np.zeros(nv + m)
        self._y2 = np.zeros(2 * m + nv)
        self._slack_buffers = (self._q2, self._A2_val, self._l2, self._u2, self._x2, self._y2)
        self._slack = Workspace(P2, self._q2, A2, self._l2, self._u2, 10.0 * eps, well_scaled=False)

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
        h = np.minimum(np.asarray(h, dtype=float), INF)  # +inf → OSQPINFTY (no row)
        case = _primary_data(G, h, lo, hi, u_ref, self.Q, self._diagonal, self._w_primary, self.tolerance, m,
                             self._q, self._A_val, self._l, self._u, self._x, self._y, self._w,
                             CERTIFICATE, self._slack_buffers)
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
            if satisfies(G, h, u, self.tolerance):
                return ProjectionResult(u, "solved", status, "osqp")
        u, path = self._fallback(u_ref, G, h, lo, hi, brake)
        return ProjectionResult(u, "fallback", status, path)

    def _fallback(self, u_ref, G, h, lo, hi, brake, written: bool = False) -> tuple[np.ndarray, str]:
        """Slack-QP input and its path (module doc, item 2): certified, OSQP's, or braking if that violates less.

        ``written``: the slack QP's data are in place and its start is not certified.
        """
        if not written and _slack_data(G, h, lo, hi, u_ref, self.Q, self._w, self.m, CERTIFICATE,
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

    ``_ROW_INFEASIBLE``/``_SLACK_CERTIFIED``: a row is infeasible in the box (:func:`shields._osqp.unit_rows`);
    the fallback's start is computed instead (:func:`_slack_data` with weight ``w_slack`` into the
    buffers ``slack``), saving the fallback a call: ``_SLACK_CERTIFIED`` if it is certified
    optimal (its ``u`` is then the fallback's solution), else ``_ROW_INFEASIBLE`` with the slack
    QP's data written too.
    ``_BOX_SOLVES``: ``Q`` is diagonal and the clipped ``u_ref`` satisfies the rows; it is the
    solution (module doc) and in ``x``. ``_ACTIVE_SET``: the start's active set gave a certified
    solution (:func:`shields._certificates.active_set_solution`), which is in ``x``. ``_QP``: ``q = −Q u_ref``,
    ``A = [G_unit; I]`` (CSC values), the bounds ``[−∞, h_unit] × [lo, hi]`` and the
    penalty-form start ``(x, y)``, for OSQP. ``certificate_tol``: the certificates' threshold
    (``CERTIFICATE``).
    """
    k, nv = G.shape
    G_unit, h_unit, feasible = unit_rows(G, h, lo, hi, tolerance)
    if not feasible:
        if _slack_data(G, h, lo, hi, u_ref, Q, w_slack, m, certificate_tol, slack[0], slack[1], slack[2], slack[3],
                       slack[4], slack[5]):
            return _SLACK_CERTIFIED
        return _ROW_INFEASIBLE
    for j in range(nv):
        x[j] = min(max(u_ref[j], lo[j]), hi[j])
    if diagonal and satisfies(G, h, x, 0.0):
        return _BOX_SOLVES
    penalty_start(Q, u_ref, G_unit, h_unit, lo, hi, w, m, False, x, y)
    if active_set_solution(Q, u_ref, G_unit, h_unit, G, h, lo, hi, tolerance, certificate_tol, x):
        return _ACTIVE_SET
    write_qp(G_unit, h_unit, lo, hi, u_ref, Q, m, m, q, Ax, lower, upper)  # only OSQP needs them
    return _QP



@kernel
def _slack_data(G, h, lo, hi, u_ref, Q, w, m, certificate_tol, q, Ax, lower, upper, x,
                y):  # pragma: no cover - compiled
    """Warm start of the fallback's slack QP over ``z = [u; s]``, and its data unless the start is certified.

    The penalty-form start ``(x, y)``; then, if :func:`shields._certificates.kkt_certified` (threshold
    ``certificate_tol``) does not accept its ``u = x[:nv]``, the data OSQP needs: ``q = [−Q u_ref;
    0]``, ``A``'s ``u`` columns ``[G; 0; I]`` (its slack columns are constant) and the bounds
    ``[−∞, h] × [0, ∞] × [lo, hi]``. Returns whether the start is certified.
    """
    penalty_start(Q, u_ref, G, h, lo, hi, w, m, True, x, y)
    if kkt_certified(Q, u_ref, G, h, lo, hi, w, x[: G.shape[1]], certificate_tol):
        return True
    write_qp(G, h, lo, hi, u_ref, Q, m, 2 * m, q, Ax, lower, upper)  # only OSQP needs them
    return False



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
