"""Compiled kernels of the planners' per-iteration work (Numba, the shield's options: :mod:`shields._jit`).

CFS linearises the collision constraints (eq. 22c) once per iteration on a few dozen numbers
per time step, where each NumPy call costs about a microsecond of overhead however little it
computes; the kernels are scalar loops compiled once (``cache=True`` keeps the machine code
beside the module, so only the first import on a machine compiles). ``fastmath`` stays off: the
constraint values are compared against the feasibility tolerance exactly as written.

The kinematics stay Pinocchio's: a kernel receives the joint placements and Jacobians of one
Pinocchio pass (:class:`planners.problem._JointPoses`) and only does the geometry on top.
"""

from __future__ import annotations

import math

import numpy as np

from shields._jit import kernel  # the compile options of every rsis kernel, in one place

_EPS = 1e-12  # as rsis_gym.geometry: shortest segment length², smallest distance


@kernel
def capsule_sphere_rows(placement, joint, local, jac, support, capsule_radius, centre, sphere_radius,
                        clearance):  # pragma: no cover - compiled
    """Values and gradients of ``‖c_k − p_i‖ − r_k − r_i − clearance ≥ 0`` at every step (eq. 22c).

    ``c_k`` is the point of capsule ``k``'s axis closest to sphere centre ``p_i``; the gradient is
    ``nᵀ J_lin + (c × n)ᵀ J_ang`` with ``n = (c − p)/‖c − p‖`` and the world-origin joint twists
    ``J`` (Danskin: the closest point may be held fixed), masked to the dofs that move capsule ``k``.

    Args:
        placement: ``(h, njoints, 4, 4)`` homogeneous joint placements.
        joint: ``(K,)`` joint index of each capsule's frame.
        local: ``(K, 4, 2)`` homogeneous axis end points ``[a b]`` in that frame.
        jac: ``(h, 6, n)`` joint Jacobians (rows 0–2 linear, 3–5 angular, world origin).
        support: ``(K, n)`` 1 where a dof moves the capsule, else 0.
        capsule_radius: ``(K,)`` [m].
        centre: ``(h, P, 3)`` sphere centres [m].
        sphere_radius: ``(P,)`` [m].
        clearance: ``(h, K, P)`` [m].

    Returns:
        ``(values, gradients)``: ``(h, K·P)`` [m] and ``(h, K·P, n)``, rows ordered ``(capsule, part)``.
    """
    h, n = jac.shape[0], jac.shape[2]
    K, P = joint.shape[0], centre.shape[1]
    values = np.empty((h, K * P))
    grads = np.empty((h, K * P, n))
    a = np.empty(3)
    ab = np.empty(3)
    for q in range(h):
        for k in range(K):
            M = placement[q, joint[k]]
            for r in range(3):
                a[r] = M[r, 0] * local[k, 0, 0] + M[r, 1] * local[k, 1, 0] + M[r, 2] * local[k, 2, 0] + M[r, 3]
                b_r = M[r, 0] * local[k, 0, 1] + M[r, 1] * local[k, 1, 1] + M[r, 2] * local[k, 2, 1] + M[r, 3]
                ab[r] = b_r - a[r]
            ab2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]
            for i in range(P):
                p0, p1, p2 = centre[q, i, 0], centre[q, i, 1], centre[q, i, 2]
                t = ((p0 - a[0]) * ab[0] + (p1 - a[1]) * ab[1] + (p2 - a[2]) * ab[2]) / max(ab2, _EPS)
                t = min(max(t, 0.0), 1.0)
                c0, c1, c2 = a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]
                d0, d1, d2 = c0 - p0, c1 - p1, c2 - p2
                dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                row = k * P + i
                values[q, row] = dist - capsule_radius[k] - sphere_radius[i] - clearance[q, k, i]
                inv = 1.0 / max(dist, _EPS)
                n0, n1, n2 = d0 * inv, d1 * inv, d2 * inv
                l0, l1, l2 = c1 * n2 - c2 * n1, c2 * n0 - c0 * n2, c0 * n1 - c1 * n0  # c × n
                for j in range(n):
                    g = (n0 * jac[q, 0, j] + n1 * jac[q, 1, j] + n2 * jac[q, 2, j]
                         + l0 * jac[q, 3, j] + l1 * jac[q, 4, j] + l2 * jac[q, 5, j])
                    grads[q, row, j] = g * support[k, j]
    return values, grads


@kernel
def box_and_step_violation(x, lower, upper, step_bound):  # pragma: no cover - compiled
    """Largest violation of ``lower ≤ x ≤ upper`` and ``|x^{q+1} − x^q| ≤ step_bound`` (eq. 21b), ≥ 0.

    Args:
        x: stacked trajectory ``(n(h+1),)``.
        lower: ``(n(h+1),)`` lower bounds.
        upper: ``(n(h+1),)`` upper bounds.
        step_bound: ``(n,)`` largest change of each joint between consecutive steps.
    """
    n = step_bound.shape[0]
    worst = 0.0
    for i in range(x.shape[0]):
        worst = max(worst, lower[i] - x[i], x[i] - upper[i])
        if i >= n:
            worst = max(worst, abs(x[i] - x[i - n]) - step_bound[i % n])
    return worst


@kernel
def row_violation(z, A, lower, upper, split):  # pragma: no cover - compiled
    """Largest violations of ``lower ≤ [z; A z] ≤ upper`` (simple bounds first, then the rows of ``A``).

    Returns:
        ``(first, rest)``: the largest violation (≥ 0) of the simple bounds and rows ``< split``,
        and of rows ``≥ split``; both NaN if any entry of ``z`` is NaN or infinite.
    """
    m = z.shape[0]
    for j in range(m):
        if not np.isfinite(z[j]):
            return np.nan, np.nan
    first = 0.0
    rest = 0.0
    for i in range(m + A.shape[0]):
        if i < m:
            v = z[i]
        else:
            v = 0.0
            for j in range(m):
                v += A[i - m, j] * z[j]
        e = max(lower[i] - v, v - upper[i])
        if i < m + split:
            first = max(first, e)
        else:
            rest = max(rest, e)
    return first, rest


@kernel
def linearized_rows(gradients, values, x, column, x_fixed, A, lower):  # pragma: no cover - compiled
    """The rows ``∇g E z ≥ ∇g x − g − ∇g F θ_F`` of eq. (19b) over the free variables ``z``.

    Args:
        gradients: ``(h, m, n)`` ``∂g(θ^q)/∂θ^q`` for steps ``q = 1…h``.
        values: ``(h, m)`` ``g(θ^q)``.
        x: the stacked iterate ``(n(h+1),)``.
        column: ``(n(h+1),)`` each variable's column among the free ones, −1 if fixed.
        x_fixed: ``(n(h+1),)`` the fixed values (read where ``column`` is −1).
        A: ``(h·m, n_free)`` output rows; entries of fixed or other steps' variables are left alone.
        lower: ``(h·m,)`` output lower bounds.
    """
    h, m, n = gradients.shape
    for q in range(h):
        for i in range(m):
            row = q * m + i
            s = -values[q, i]
            for j in range(n):
                v = (q + 1) * n + j
                g = gradients[q, i, j]
                if column[v] >= 0:
                    A[row, column[v]] = g
                    s += g * x[v]
                else:
                    s += g * (x[v] - x_fixed[v])
            lower[row] = s


@kernel
def all_finite(x):  # pragma: no cover - compiled
    """Whether every entry of ``x`` (any shape) is finite."""
    for v in x.flat:
        if not np.isfinite(v):
            return False
    return True


@kernel
def quadratic_value(x, P, q, c):  # pragma: no cover - compiled
    """``½ xᵀ P x + qᵀ x + c`` for a dense symmetric ``P``."""
    total = 0.0
    for i in range(x.shape[0]):
        row = 0.0
        for j in range(x.shape[0]):
            row += P[i, j] * x[j]
        total += x[i] * (0.5 * row + q[i])
    return total + c


def _warm_up() -> None:
    """Load (or compile) each kernel for the array types CFS passes, so no solve pays for it."""
    f = np.zeros
    capsule_sphere_rows(np.tile(np.eye(4), (1, 1, 1, 1)), f(1, np.int64), np.ones((1, 4, 2)), f((1, 6, 1)),
                        np.ones((1, 1)), f(1), np.ones((1, 1, 3)), f(1), f((1, 1, 1)))
    box_and_step_violation(f(2), f(2), f(2), np.ones(1))
    row_violation(f(1), f((1, 1)), f(2), f(2), 1)
    linearized_rows(f((1, 1, 1)), f((1, 1)), f(2), np.array([-1, 0]), f(2), f((1, 1)), f(1))
    all_finite(f(1))
    all_finite(f((1, 1)))
    P = f((1, 1))
    P.flags.writeable = False  # as TrajectoryProblem.quadratic_cost_dense
    quadratic_value(f(1), P, f(1), 0.0)


_warm_up()
