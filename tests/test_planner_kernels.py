"""The planners' compiled kernels against plain NumPy versions of the same formulas.

(The collision linearisation is also checked against finite differences and against
``RobotModel.kinematics`` in ``test_planner_problem.py``.)
"""

import numpy as np
import pytest

from planners._kernels import (
    all_finite,
    box_and_step_violation,
    capsule_sphere_rows,
    linearized_rows,
    quadratic_value,
    row_violation,
)
from planners._poses import CapsuleAxes
from planners.problem import CapsuleSphereCollision, HumanPrediction, TrajectoryProblem
from rsis_gym.geometry import segment_point
from rsis_gym.state import Payload


def _numpy_capsule_sphere_rows(axes, theta, centre, sphere_radius, clearance):
    """The vectorised NumPy formulation CFS used before the kernel (eq. 22c and ∂d/∂θ = nᵀ J_c)."""
    h = theta.shape[0]
    a, b, jac = axes(theta)
    sp = segment_point(a[:, :, None], b[:, :, None], centre[:, None])
    values = sp.distance - axes.radius[None, :, None] - sphere_radius[None, None, :] - clearance
    normal = (sp.closest - centre[:, None]) / np.maximum(sp.distance, 1e-12)[..., None]
    lever = np.cross(sp.closest, normal)
    grads = normal.reshape(h, -1, 3) @ jac[:, :3] + lever.reshape(h, -1, 3) @ jac[:, 3:6]
    grads *= np.repeat(axes.support, centre.shape[1], axis=0)[None]
    return values.reshape(h, -1), grads


@pytest.mark.parametrize("with_payload", [False, True])
def test_capsule_sphere_rows_match_the_numpy_formulation(arm, with_payload):
    rng = np.random.default_rng(5)
    h, parts = 5, 3
    theta = np.clip(arm.neutral + rng.uniform(-1.2, 1.2, size=(h, arm.nq)), arm.limits.lower, arm.limits.upper)
    centre = rng.uniform([0.1, -0.6, 0.0], [0.8, 0.6, 0.8], size=(h, parts, 3))
    radius = np.array([0.06, 0.1, 0.0])
    payload = Payload(joint=arm.nq, a=np.array([0.14, 0.0, 0.0]), b=np.array([0.17, 0.0, 0.02]), radius=0.035)
    payload = payload if with_payload else None
    caps = np.arange(1, arm.n_capsules + with_payload)
    axes = CapsuleAxes(arm, caps, payload)
    clearance = rng.uniform(0.0, 0.1, size=(h, caps.size, parts))
    placement, jac = axes.poses(theta)
    values, grads = capsule_sphere_rows(placement, axes.joint, axes.local, jac, axes.support, axes.radius,
                                        centre, radius, clearance)
    ref_values, ref_grads = _numpy_capsule_sphere_rows(axes, theta, centre, radius, clearance)
    np.testing.assert_allclose(values, ref_values, rtol=0, atol=1e-13)
    np.testing.assert_allclose(grads, ref_grads, rtol=0, atol=1e-13)
    # Through the constraint object too (steps 1…h of a prediction over 0…h).
    pos = np.concatenate([centre[:1], centre])
    collision = CapsuleSphereCollision(arm, HumanPrediction(pos, radius), clearance, caps, payload)
    np.testing.assert_array_equal(collision.evaluate(theta)[0], values)


def test_sphere_centre_on_a_capsule_axis_gives_a_zero_gradient_not_nan(arm):
    axes = CapsuleAxes(arm, np.array([1]), None)
    theta = arm.neutral[None]
    a, b, _ = axes(theta)
    centre = 0.5 * (a + b)  # (h, parts, 3) = (1, 1, 3): on the axis
    placement, jac = axes.poses(theta)
    values, grads = capsule_sphere_rows(placement, axes.joint, axes.local, jac, axes.support, axes.radius,
                                        centre, np.zeros(1), np.zeros((1, 1, 1)))
    assert values[0, 0] == pytest.approx(-axes.radius[0], abs=1e-12)
    np.testing.assert_array_equal(grads, 0.0)


def test_box_and_step_violation_matches_the_sparse_rows(arm):
    rng = np.random.default_rng(6)
    ref = np.clip(arm.neutral + rng.uniform(-0.3, 0.3, size=(5, arm.nq)), arm.limits.lower, arm.limits.upper)
    problem = TrajectoryProblem(arm, ref, 0.1)
    lo, hi = problem.variable_bounds()
    A, alo, ahi = problem.linear_constraints()
    step = problem.linear_constraints().upper[: arm.nq]
    for scale in (0.0, 0.05, 0.5, 3.0):
        x = problem.initial_guess() + scale * rng.standard_normal(problem.size)
        expected = max(0.0, *(lo - x), *(x - hi), *(alo - A @ x), *(A @ x - ahi))
        assert box_and_step_violation(x, lo, hi, step) == pytest.approx(expected, abs=1e-15)
        assert problem.max_violation(x) == pytest.approx(expected, abs=1e-15)


def test_row_violation_splits_rows_and_flags_nan():
    rng = np.random.default_rng(7)
    z = rng.standard_normal(4)
    A = rng.standard_normal((5, 4))
    r = np.concatenate([z, A @ z])
    lower, upper = r - rng.uniform(-0.2, 1.0, 9), r + rng.uniform(-0.2, 1.0, 9)
    excess = np.maximum(lower - r, r - upper)
    first, rest = row_violation(z, A, lower, upper, 2)
    assert first == pytest.approx(max(0.0, excess[:6].max()))
    assert rest == pytest.approx(max(0.0, excess[6:].max()))
    z[1] = np.inf
    assert all(np.isnan(v) for v in row_violation(z, A, lower, upper, 2))


def test_linearized_rows_match_the_dense_linearisation():
    """``∇g E z ≥ ∇g x − g − ∇g F θ_F`` with fixed variables on the first and last step."""
    rng = np.random.default_rng(8)
    h, m, n = 4, 3, 2
    N = n * (h + 1)
    grads, values, x = rng.standard_normal((h, m, n)), rng.standard_normal((h, m)), rng.standard_normal(N)
    fixed = np.zeros(N, bool)
    fixed[:n] = fixed[-n:] = True
    x_fixed = np.where(fixed, rng.standard_normal(N), 0.0)
    column = np.full(N, -1)
    column[~fixed] = np.arange((~fixed).sum())
    G = np.zeros((h * m, N))  # the full Jacobian: step q's rows read the block of θ^q
    for q in range(h):
        G[q * m : (q + 1) * m, (q + 1) * n : (q + 2) * n] = grads[q]
    A, lower = np.zeros((h * m, (~fixed).sum())), np.zeros(h * m)
    linearized_rows(grads, values, x, column, x_fixed, A, lower)
    np.testing.assert_allclose(A, G[:, ~fixed], atol=1e-15)
    np.testing.assert_allclose(lower, G @ x - values.reshape(-1) - G[:, fixed] @ x_fixed[fixed], atol=1e-13)


def test_quadratic_value_and_all_finite():
    rng = np.random.default_rng(9)
    B = rng.standard_normal((6, 6))
    P, q, x = B + B.T, rng.standard_normal(6), rng.standard_normal(6)
    assert quadratic_value(x, P, q, 0.7) == pytest.approx(0.5 * x @ P @ x + q @ x + 0.7, rel=1e-13)
    assert all_finite(x) and all_finite(P)
    for bad in (np.nan, np.inf, -np.inf):
        y = P.copy()
        y[2, 3] = bad
        assert not all_finite(y)
