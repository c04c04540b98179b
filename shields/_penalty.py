"""The penalty form of the projection's QPs and its minimiser over the box (compiled).

``F(u) = ½(u − u_ref)ᵀQ(u − u_ref) + ½ w ‖(G u − h)⁺‖²`` over ``lo ≤ u ≤ hi``: for the
fallback's slack QP it *is* the QP (the slacks eliminated), for the primary QP with a large ``w``
it is within ``y/w`` of its optimum. :func:`penalty_newton` minimises it by a projected Newton
method (Bertsekas, "Projected Newton methods for optimization problems with simple
constraints", 1982); :func:`penalty_start` turns the minimiser into an OSQP warm start. Why and
how the projection uses them: :mod:`shields.projection`.
"""

from __future__ import annotations

import numpy as np

from shields._jit import kernel


@kernel
def penalty_newton(Q, u_ref, G, h, lo, hi, w, max_iter=30):  # pragma: no cover - compiled
    """Projected Newton method for ``min ½(u − u_ref)ᵀQ(u − u_ref) + ½ w ‖(G u − h)⁺‖²`` over ``[lo, hi]``.

    Bertsekas' method for simple bounds: from the clipped ``u_ref``, a Newton step on the joints
    not held at a bound by the gradient, on the quadratic piece of the current violated rows,
    then a projected Armijo backtracking. A joint within ``ε = min(10⁻⁶, ‖u − clip(u − ∇)‖∞)``
    of a bound its gradient pushes against counts as held (Bertsekas' ε-active set) and takes a
    diagonally scaled gradient step ``−∇_j / H_jj`` instead: with exact activity, a joint a hair
    inside its bound gets a Newton component through it, the projection cancels that component
    and what is left need not descend. The objective is a convex piecewise quadratic, so it
    ends, typically after 2–5 steps, on the minimiser.
    """
    nv = G.shape[1]
    u, trial = np.empty(nv), np.empty(nv)
    for j in range(nv):
        u[j] = min(max(u_ref[j], lo[j]), hi[j])
    f = penalty_value(Q, u_ref, G, h, w, u)
    grad, step, H, L = np.empty(nv), np.empty(nv), np.empty((nv, nv)), np.zeros((nv, nv))
    free = np.empty(nv, dtype=np.bool_)
    for _ in range(max_iter):
        _derivatives(Q, u_ref, G, h, w, u, grad, H)
        _free_joints(u, grad, lo, hi, free)
        _newton_direction(H, grad, free, L, step)
        accepted, f_trial = _projected_armijo(Q, u_ref, G, h, w, lo, hi, u, f, grad, step, trial)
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
def _derivatives(Q, u_ref, G, h, w, u, grad, H):  # pragma: no cover - compiled
    """Gradient and Hessian of the penalty form at ``u`` (the quadratic piece of the rows ``u`` violates), in place."""
    k, nv = G.shape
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


@kernel
def _free_joints(u, grad, lo, hi, free):  # pragma: no cover - compiled
    """``free[j]``: joint ``j`` is not in the ε-active set, ``ε = min(10⁻⁶, ‖u − clip(u − ∇)‖∞)`` (in place)."""
    eps = 0.0
    for j in range(u.shape[0]):
        eps = max(eps, abs(u[j] - min(max(u[j] - grad[j], lo[j]), hi[j])))
    eps = min(eps, 1e-6)
    for j in range(u.shape[0]):
        free[j] = not ((u[j] <= lo[j] + eps and grad[j] > 0.0) or (u[j] >= hi[j] - eps and grad[j] < 0.0))


@kernel
def _newton_direction(H, grad, free, L, step):  # pragma: no cover - compiled
    """``step``: Newton on the free joints (``H_FF = L Lᵀ``, ``L Lᵀ step_F = −∇_F``), ``−∇_j / H_jj`` on held ones."""
    nv = grad.shape[0]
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


@kernel
def _projected_armijo(Q, u_ref, G, h, w, lo, hi, u, f, grad, step, trial):  # pragma: no cover - compiled
    """Backtrack ``t = 1, ½, …`` (40 halvings) on the projected step: ``(accepted, F(trial))``, ``trial`` in place."""
    f_trial = f
    t = 1.0
    for _ in range(40):
        decrease = 0.0
        for j in range(u.shape[0]):
            trial[j] = min(max(u[j] + t * step[j], lo[j]), hi[j])
            decrease += grad[j] * (trial[j] - u[j])
        f_trial = penalty_value(Q, u_ref, G, h, w, trial)
        if f_trial <= f + 1e-4 * decrease:
            return True, f_trial
        t *= 0.5
    return False, f_trial


@kernel
def penalty_value(Q, u_ref, G, h, w, u):  # pragma: no cover - compiled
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
def penalty_start(Q, u_ref, G, h, lo, hi, w, m, slack, x, y):  # pragma: no cover - compiled
    """Warm start ``(x, y)`` of a workspace from the penalty form's minimiser ``u``, in place.

    Multipliers (OSQP's signs, ``P x + q + Aᵀ y = 0``): ``w (g_i u − h_i)⁺`` for the rows,
    ``−∇`` of the penalty form for the box, 0 for the slacks' ``s ≥ 0``. Layouts:
    ``x = u``, ``y = [rows (m); box]`` for the primary; ``x = [u; s]``,
    ``y = [rows (m); s ≥ 0 (m); box]`` with ``s = (G u − h)⁺`` for the slack QP.
    """
    k, nv = G.shape
    u = penalty_newton(Q, u_ref, G, h, lo, hi, w)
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
