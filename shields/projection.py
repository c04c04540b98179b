"""Projection onto ``Ω ∩ U_S`` (paper eq. 14) with OSQP, never trusting an unsolved result.

    u* = argmin_u ‖u − u_ref‖²_Q   s.t.  G u ≤ h  (U_S, eq. 12),   lo ≤ u ≤ hi  (Ω ∩ Γ-interval).

The OSQP workspace is set up once with a *fixed* sparsity pattern: ``max_rows`` dense rows for
``G`` (unused rows get ``G = 0, h = +∞``) stacked on the identity for the box; every call does
one ``update(q, Ax, l, u)`` and a warm-started solve.

Status handling (a shield that returns an unsolved iterate is a safety bug):

1. ``"solved"``: OSQP reports solved and the solution satisfies the constraints within
   ``tolerance``; it is clipped into the box.
2. ``"fallback"`` otherwise: the slack-relaxed QP ``min ‖u − u_ref‖²_Q + w ‖s‖², G u − s ≤ h,
   s ≥ 0, lo ≤ u ≤ hi`` (always feasible: it minimises the violation of ``U_S`` inside the box)
   is solved with its own persistent workspace; if that also fails, maximal braking
   ``u = clip(−θ̇/t_s, lo, hi)`` is returned. The result is always finite.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from shields.exceptions import ShieldInputError

_INF = 1e30
_SOLVED = osqp.SolverStatus.OSQP_SOLVED


class ProjectionResult(NamedTuple):
    """Result of :meth:`SafeProjection.solve`: ``u`` and ``status`` (``"solved"``/``"fallback"``)."""

    u: np.ndarray
    status: str
    osqp_status: str


def _settings(eps: float) -> dict:
    return dict(
        eps_abs=eps,
        eps_rel=eps,
        polishing=True,
        verbose=False,
        warm_starting=True,
        max_iter=4000,
        adaptive_rho=True,
    )


class SafeProjection:
    """Persistent OSQP solver for eq. (14) with fixed sparsity.

    Args:
        nv: number of joints.
        max_rows: constant number of ``U_S`` rows allocated.
        Q: ``(nv, nv)`` positive definite weight, or ``(nv,)`` diagonal.
        eps: OSQP ``eps_abs = eps_rel``.
        tolerance: accepted constraint violation of a "solved" result.
        slack_weight: weight ``w`` of the slack in the fallback QP (relative to ``max(Q)``).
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
        # Primary QP: A = [G; I] with G dense (fixed pattern).
        pattern = np.vstack([np.ones((m, nv)), np.eye(nv)])
        A = sp.csc_matrix(pattern)
        self._flat = _csc_flat_index(A)
        self._A_val = pattern.copy()
        self._l = np.full(m + nv, -_INF)
        self._u = np.full(m + nv, _INF)
        self._qp = osqp.OSQP()
        self._qp.setup(sp.triu(sp.csc_matrix(Q), format="csc"), np.zeros(nv), A, self._l, self._u, **_settings(eps))
        # Fallback QP over z = [u; s]: A = [[G, −I]; [0, I]; [I, 0]].
        w = slack_weight * float(np.max(np.diag(Q)))
        P2 = sp.block_diag([sp.csc_matrix(Q), w * sp.eye(m)], format="csc")
        pattern2 = np.block(
            [[np.ones((m, nv)), -np.eye(m)], [np.zeros((m, nv)), np.eye(m)], [np.eye(nv), np.zeros((nv, m))]]
        )
        A2 = sp.csc_matrix(pattern2)
        self._flat2 = _csc_flat_index(A2)
        self._A2_val = pattern2.copy()
        self._l2 = np.concatenate([np.full(m, -_INF), np.zeros(m), np.zeros(nv)])
        self._u2 = np.full(2 * m + nv, _INF)
        self._q2 = np.zeros(nv + m)
        self._slack = osqp.OSQP()
        self._slack.setup(sp.triu(P2, format="csc"), self._q2, A2, self._l2, self._u2, **_settings(eps))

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
        h = np.minimum(np.where(np.isfinite(h), h, _INF), _INF)
        q = -self.Q @ u_ref
        # A row that no input in the box satisfies makes the QP infeasible: skip to the fallback
        # (whose slacks stay in the rows' own units, e.g. predicted φ overshoot in m²).
        if np.any(np.minimum(G * lo, G * hi).sum(axis=1) > h + self.tolerance * (1.0 + np.abs(h))):
            return ProjectionResult(self._fallback(u_ref, q, G, h, lo, hi, brake), "fallback", "row infeasible in box")
        G_raw, h_raw = G, h
        # Unit rows for the primary QP: the same set, better conditioned for OSQP.
        scale = 1.0 / np.maximum(np.sqrt((G * G).sum(axis=1)), 1e-12)
        G = G * scale[:, None]
        h = np.where(h < _INF, h * scale, _INF)
        A = self._A_val
        A[:k] = G
        A[k:m] = 0.0
        self._u[:k] = h
        self._u[k:m] = _INF
        self._l[m:] = lo
        self._u[m:] = hi
        self._qp.update(q=q, Ax=A.take(self._flat), l=self._l, u=self._u)
        res = self._qp.solve(raise_error=False)
        status = res.info.status
        if res.info.status_val == _SOLVED and res.x is not None and np.all(np.isfinite(res.x)):
            u = np.clip(res.x, lo, hi)
            if np.all(G_raw @ u <= h_raw + self.tolerance * (1.0 + np.abs(h_raw))):
                return ProjectionResult(u, "solved", status)
        return ProjectionResult(self._fallback(u_ref, q, G_raw, h_raw, lo, hi, brake), "fallback", status)

    def _fallback(self, u_ref, q, G, h, lo, hi, brake) -> np.ndarray:
        """Slack-relaxed QP (minimum violation of ``U_S`` inside the box), else braking."""
        k, nv, m = G.shape[0], self.nv, self.m
        A = self._A2_val
        A[:k, :nv] = G
        A[k:m, :nv] = 0.0
        self._q2[:nv] = q
        self._u2[:k] = h
        self._u2[k:m] = _INF
        self._l2[2 * m :] = lo
        self._u2[2 * m :] = hi
        self._slack.update(q=self._q2, Ax=A.take(self._flat2), l=self._l2, u=self._u2)
        res = self._slack.solve(raise_error=False)
        if res.info.status_val == _SOLVED and res.x is not None and np.all(np.isfinite(res.x[:nv])):
            return np.clip(res.x[:nv], lo, hi)
        return np.clip(np.nan_to_num(brake), lo, hi)


def _csc_flat_index(A: sp.csc_matrix) -> np.ndarray:
    """Index into the row-major dense matrix of every stored entry of ``A``, in CSC data order."""
    cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
    return A.indices * A.shape[1] + cols
