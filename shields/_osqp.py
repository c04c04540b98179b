"""The OSQP adapter of the projection: a persistent workspace with fixed sparsity, and its data layout.

:class:`Workspace` holds one OSQP problem set up once and, per solve, updated (``q``, the values
of ``A``, the bounds) and warm-started through OSQP's public API (``osqp.OSQP.update``,
``warm_start``, ``solve``). The compiled writers fill the arrays an update takes:
:func:`write_qp` (``q``, ``G`` into ``A``'s values, the bounds) and :func:`unit_rows` (the rows
scaled to unit norm, and whether each is feasible in the box). Where the workspaces' matrices
come from and how the projection uses them: :mod:`shields.projection`.
"""

from __future__ import annotations

import numpy as np
import osqp

from shields._jit import kernel

#: OSQPINFTY: bounds beyond it are "no bound".
INF = 1e30
_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


def settings(eps: float, well_scaled: bool) -> dict:
    # Termination is checked every iteration: from the penalty-form start (module doc) OSQP
    # usually terminates after the first one; polishing then returns the active-set solution.
    settings = dict(eps_abs=eps, eps_rel=eps, polishing=True, verbose=False, warm_starting=True, max_iter=4000,
                    adaptive_rho=True, check_termination=1)
    if well_scaled:
        # Unit rows and Q ~ I need no Ruiz scaling; rho = 0.3 halves the iterations of OSQP's
        # defaults on the bench's states (scripts/bench_shield.py).
        settings.update(rho=0.3, scaling=0)
    else:
        # The least-violation QP (an LP with a small quadratic term) needs OSQP's Ruiz scaling,
        # which every update of A recomputes: 4 passes (not the default 10) are the fewest with
        # which ADMM still converged on the bench's fallback states, at a third of the update
        # time. Its start is its minimiser (the penalty form is the same objective), so
        # polishing finds nothing to improve and is skipped.
        settings.update(polishing=False, scaling=4)
    return settings


class Workspace:
    """One OSQP problem with fixed sparsity, updated, warm-started and solved through OSQP's public API.

    Bounds are kept within ``±OSQPINFTY`` by the caller. OSQP's solver cannot be pickled: a
    pickle or deep copy holds the setup data and sets the problem up afresh (what a new workspace
    would be; OSQP's adapted ρ does not carry over).
    """

    def __init__(self, P, q, A, lower, upper, eps: float, well_scaled: bool):
        # Copies: the caller reuses its q/lower/upper buffers as the per-solve data.
        self._setup = (P.copy(), np.array(q, dtype=float), A.copy(), np.array(lower, dtype=float),
                       np.array(upper, dtype=float), float(eps), bool(well_scaled))
        self._qp = osqp.OSQP()
        self._qp.setup(P, q, A, lower, upper, **settings(eps, well_scaled))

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
            ``(x, solved, status)``: OSQP's last iterate (``None`` unless finite), whether OSQP
            reports it solved, and OSQP's status text.
        """
        qp = self._qp
        qp.update(q=q, l=lower, u=upper, Ax=Ax)
        qp.warm_start(x=x0, y=y0)
        result = qp.solve(raise_error=False)
        x = np.array(result.x)  # our own copy: OSQP reuses its vector in the next solve
        return (x if np.isfinite(x).all() else None), result.info.status_val == _SOLVED, result.info.status


@kernel
def write_qp(G, h, lo, hi, u_ref, Q, m, box_row, q, Ax, lower, upper):  # pragma: no cover - compiled
    """Write one workspace's QP data in place (its warm start is :func:`shields._penalty.penalty_start`'s).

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
    write_columns(G, m, Ax)
    for i in range(m):
        upper[i] = h[i] if i < k else INF
    for j in range(nv):
        lower[box_row + j], upper[box_row + j] = lo[j], hi[j]


@kernel
def unit_rows(G, h, lo, hi, tolerance):  # pragma: no cover - compiled
    """Rows scaled to unit norm (the same set, better conditioned for OSQP) and whether each is feasible in the box.

    A row ``g u ≤ h`` is infeasible in the box when ``Σ_j min(g_j lo_j, g_j hi_j) > h``; rows
    with ``h = OSQPINFTY`` stay at ``OSQPINFTY``.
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
        h_unit[i] = h[i] * scale if h[i] < INF else INF
    return G_unit, h_unit, feasible


@kernel
def write_columns(G, m, Ax):  # pragma: no cover - compiled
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
