"""KKT certificates of the projection's QPs: proofs that a closed-form candidate is optimal (compiled).

A candidate ``u`` is returned without calling OSQP only if the KKT conditions of its QP hold,
with the stationarity residual tested at ``CERTIFICATE`` relative to the size of the terms it is
summed from (:func:`stationary`): :func:`active_set_solution` for eq. (14) on the penalty start's
active set, :func:`kkt_certified` for the fallback's slack QP with the slacks eliminated. The
argument why these tests suffice is in :mod:`shields.projection`.
"""

from __future__ import annotations

import numpy as np

from shields._jit import kernel

#: Threshold of the certificates' stationarity residual, relative to the size of the terms of the
#: gradient: about 5000 times their rounding error (:mod:`shields.projection`).
CERTIFICATE = 1e-12


@kernel
def active_set_solution(Q, u_ref, G, h, G_rows, h_rows, lo, hi, tolerance, certificate_tol,
                        x):  # pragma: no cover - compiled
    """Eq. (14) on the active set of the penalty start ``x``; written to ``x`` if its KKT conditions hold.

    The active set: the rows ``A`` of ``G u ≤ h`` (unit rows) that ``x`` violates and the joints
    ``B`` it holds at a bound (:func:`_active_set`). With ``u_B`` at those bounds, the stationary
    point of ``½‖u − u_ref‖²_Q`` on ``G_A u = h_A`` is ``u_F = v − M λ`` (:func:`_equality_qp`).
    It is accepted (returns ``True``) when it satisfies the KKT conditions of eq. (14):
    ``λ ≥ 0``, ``u_F`` in the box, every row of ``G_rows u ≤ h_rows`` within ``tolerance`` (the
    test OSQP's solutions pass), and the stationarity test of ``Q(u − u_ref) + G_Aᵀλ``
    (:func:`stationary`). Returns ``False`` (``x`` unchanged) otherwise, or if ``|A| > |F|``
    or a factorisation fails.
    """
    k, nv = G.shape
    u, is_free = x.copy(), np.empty(nv, dtype=np.bool_)
    free, act = np.empty(nv, dtype=np.int64), np.empty(k, dtype=np.int64)
    nf, na = _active_set(G, h, lo, hi, u, is_free, free, act)
    if na > nf:
        return False
    solved, Mv, lam = _equality_qp(Q, u_ref, G, h, u, is_free, free[:nf], act[:na])
    if not solved:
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
    if not (stationary(Q, u_ref, G, mu, np.abs(mu), lo, hi, u, certificate_tol)
            and satisfies(G_rows, h_rows, u, tolerance)):
        return False
    x[:] = u
    return True


@kernel
def _active_set(G, h, lo, hi, u, is_free, free, act):  # pragma: no cover - compiled
    """Joints inside the box (``free``; the rest moved onto their bound in ``u``) and rows ``u`` violates (``act``).

    Returns ``(nf, na)``: how many entries of ``free`` and ``act`` were written.
    """
    k, nv = G.shape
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
    return nf, na


@kernel
def _equality_qp(Q, u_ref, G, h, u, is_free, free, act):  # pragma: no cover - compiled
    """``(solved, [M, v], λ)`` of ``min ½‖u − u_ref‖²_Q`` s.t. ``G_A u = h_A``, ``u_B`` fixed (``A``: act, ``F``: free).

    ``[M, v] = Q_FF⁻¹ [G_AFᵀ, (Q u_ref − Q_·B u_B)_F]`` and ``(G_AF M) λ = G_AF v − (h_A − G_AB u_B)``;
    ``solved`` is ``False`` when a factorisation fails.
    """
    nv, nf, na = u.shape[0], free.shape[0], act.shape[0]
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
    S, lam = np.empty((na, na)), np.empty((na, 1))
    if not cholesky_solve(Q_FF, Mv):
        return False, Mv, lam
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
    return cholesky_solve(S, lam), Mv, lam


@kernel
def stationary(Q, u_ref, G, mu, weight, lo, hi, u, tol):  # pragma: no cover - compiled
    """The stationarity test of both certificates for ``u`` in the box and row multipliers ``mu``.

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
def cholesky_solve(M, B):  # pragma: no cover - compiled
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
def kkt_certified(Q, u_ref, G, h, lo, hi, w, u, tol):  # pragma: no cover - compiled
    """Whether ``u`` minimises ``F = ½‖u − u_ref‖²_Q + ½ w ‖(G u − h)⁺‖²`` over ``[lo, hi]``.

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
    return stationary(Q, u_ref, G, mu, weight, lo, hi, u, tol)


@kernel
def satisfies(G, h, u, tolerance):  # pragma: no cover - compiled
    """``G u ≤ h`` within ``tolerance · (1 + |h|)`` for every row."""
    for i in range(G.shape[0]):
        acc = 0.0
        for j in range(G.shape[1]):
            acc += G[i, j] * u[j]
        if acc > h[i] + tolerance * (1.0 + abs(h[i])):
            return False
    return True
