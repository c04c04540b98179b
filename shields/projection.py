"""Projection onto ``Ω ∩ U_S`` (paper eq. 14): certified closed forms, else OSQP; never an unsolved result.

    u* = argmin_u ‖u − u_ref‖²_Q   s.t.  G u ≤ h  (U_S, eq. 12),   lo ≤ u ≤ hi  (Ω ∩ Γ-interval).

Every solve starts from the minimiser of the penalty form ``½‖u − u_ref‖²_Q + ½ w ‖(G u − h)⁺‖²``
over the box (projected Newton, :mod:`shields._penalty`). Where the KKT conditions prove a
candidate optimal (:mod:`shields._certificates`: the clipped reference, the equality QP on the
start's active set, the fallback's penalty minimiser) it is returned without OSQP; otherwise
OSQP solves the QP warm-started from there in a workspace of fixed sparsity
(:class:`shields._osqp.Workspace`). :attr:`ProjectionResult.path` says which.

Status: ``"solved"`` (certified, or OSQP solved and the rows hold within ``tolerance``) or
``"fallback"``: the slack-relaxed QP ``min ‖u − u_ref‖²_Q + w ‖s‖²`` s.t. ``G u − s ≤ h, s ≥ 0``,
``lo ≤ u ≤ hi`` (always feasible; with ``w = slack_weight · max(Q)`` it minimises the violation
of ``U_S`` in the box first), and if OSQP does not deliver that either, whichever of its last
iterate and maximal braking violates the rows less: never worse than braking, always finite.

The derivation (warm start, the certificates' tolerances, why per-row slacks) is in
``docs/projection.md``.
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
