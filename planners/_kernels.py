"""Compiled kernels of the planners' per-iteration work (Numba, the shield's options: :mod:`shields._jit`).

CFS linearises the collision constraints (eq. 22c) once per iteration on a few dozen numbers
per time step, where each NumPy call costs about a microsecond of overhead however little it
computes; the kernels are scalar loops compiled once (``cache=True`` keeps the machine code
beside the module, so only the first import on a machine compiles). ``fastmath`` stays off: the
constraint values are compared against the feasibility tolerance exactly as written.

The kinematics stay Pinocchio's: a kernel receives the joint placements and Jacobians of one
Pinocchio pass (:class:`planners._poses.JointPoses`) and only does the geometry on top.
"""

from __future__ import annotations

import numpy as np

from shields._capsule_pairs import capsule_sphere, normal_jacobian  # the shield's geometry, shared
from shields._jit import kernel  # the compile options of every rsis kernel, in one place
from shields.safe_set import part_worst_approach


@kernel
def capsule_sphere_rows(placement, joint, local, jac, support, capsule_radius, centre, sphere_radius,
                        clearance):  # pragma: no cover - compiled
    """Values and gradients of ``‖c_k − p_i‖ − r_k − r_i − clearance ≥ 0`` at every step (eq. 22c).

    ``c_k`` is the point of capsule ``k``'s axis closest to sphere centre ``p_i``; the gradient is
    ``nᵀ J_lin + (c × n)ᵀ J_ang`` with ``n = (c − p)/‖c − p‖`` and the world-origin joint twists
    ``J`` (Danskin: the closest point may be held fixed), masked to the dofs that move capsule ``k``:
    the shield's capsule–sphere geometry (:mod:`shields._capsule_pairs`), so both layers linearise
    the same distance.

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
    h = jac.shape[0]
    K, P = joint.shape[0], centre.shape[1]
    values = np.empty((h, K * P))
    grads = np.empty((h, K * P, jac.shape[2]))
    for q in range(h):
        for k in range(K):
            M = placement[q, joint[k]]
            a0, a1, a2 = _transform(M, local[k], 0)
            b0, b1, b2 = _transform(M, local[k], 1)
            u0, u1, u2 = b0 - a0, b1 - a1, b2 - a2
            for i in range(P):
                dist, x0, x1, x2, n0, n1, n2 = capsule_sphere(a0, a1, a2, u0, u1, u2, centre[q, i, 0],
                                                              centre[q, i, 1], centre[q, i, 2])
                row = k * P + i
                values[q, row] = dist - capsule_radius[k] - sphere_radius[i] - clearance[q, k, i]
                normal_jacobian(jac[q], support[k], x0, x1, x2, n0, n1, n2, grads[q, row])
    return values, grads


@kernel
def _transform(M, local, end):  # pragma: no cover - compiled
    """World coordinates of the homogeneous point ``local[:, end]`` under the placement ``M`` (4×4)."""
    p0, p1, p2 = local[0, end], local[1, end], local[2, end]
    return (M[0, 0] * p0 + M[0, 1] * p1 + M[0, 2] * p2 + M[0, 3],
            M[1, 0] * p0 + M[1, 1] * p1 + M[1, 2] * p2 + M[1, 3],
            M[2, 0] * p0 + M[2, 1] * p1 + M[2, 2] * p2 + M[2, 3])


@kernel
def worst_approach(w, a_max, v_max, speed_bound, dt):  # pragma: no cover - compiled
    """The shield's worst-case approach over one period for every approach speed in ``w`` (1-D), each with its bounds.

    :func:`shields.safe_set.part_worst_approach` (no predictor cap) element by element: the
    per-part bounds ``a_max``, ``v_max`` and ``speed_bound`` (``−inf``: the part has an
    acceleration bound) as the shield's sampled rows read them.

    Returns:
        ``(travel, final)``: the displacement ``Δ_h`` [m] and final approach speed ``w₁`` [m/s].
    """
    travel, final = np.empty(w.shape[0]), np.empty(w.shape[0])
    for i in range(w.shape[0]):
        travel[i], final[i] = part_worst_approach(w[i], speed_bound[i], a_max[i], v_max[i], dt, np.inf)
    return travel, final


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
    worst_approach(f(1), f(1), f(1), f(1), 1.0)
    all_finite(f(1))
    all_finite(f((1, 1)))
    P = f((1, 1))
    P.flags.writeable = False  # as TrajectoryProblem.quadratic_cost_dense
    quadratic_value(f(1), P, f(1), 0.0)


_warm_up()
