"""The long-term trajectory-optimisation problem of RSIS (paper eq. 17, 21, 22).

One object, :class:`TrajectoryProblem`, holds the discretised problem

    min_θ  J(θ) = w1 ‖θ − r‖²_S + w2 ‖θ‖²_R                                        (22a)
    s.t.   θ^0 = r^0 (and optionally θ^h = r^h),  θ_min ≤ θ^q ≤ θ_max,
           |θ^{q+1} − θ^q| / t_s ≤ θ̇_max                                          (21b, 22b)
           ‖p^q_r − p‖ ≥ d_min + margin   for all p ∈ C(θ^q), all q                (21c, 22c)

over the stacked joint trajectory ``θ = [θ^0; …; θ^h] ∈ R^{n(h+1)}`` with sampling time ``t_s``.
``‖θ‖²_R`` is the squared joint acceleration by finite differences,
``(θ^{q+1} − 2θ^q + θ^{q−1}) / t_s²`` (eq. 21a). The robot geometry ``C(θ)`` is the robot's
capsules (Fig. 9a) and the predicted human parts are spheres; ``margin`` is the long-term margin
of Section III-C that keeps the long-term plan clear of the short-term shield.

The cost is quadratic and the joint-limit and velocity constraints are linear; only the
collision constraints ``g(θ^q) ≥ 0`` are non-convex. They are plug-in :class:`StateConstraint`
objects with *analytic* gradients (Pinocchio point Jacobians, ``∂d/∂θ = nᵀ J_c`` at the witness
point), so every solver — CFS (:mod:`planners.cfs`), SLSQP and IPOPT (:mod:`planners.baselines`)
— reads the same cost, the same constraints and the same derivatives.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from planners._checks import as_float_array, check_in_limits, check_positive
from planners._kernels import all_finite, box_and_step_violation, quadratic_value
from planners.constraints import (
    CapsuleAbovePlane,
    CapsuleSphereCollision,
    FrameCone,
    FrameHalfspace,
    StateConstraint,
)
from planners.errors import InfeasibleStartError, PlannerError, ProblemError, SolverError
from planners.prediction import HumanPrediction
from planners.results import PlanResult
from rsis_gym.robot import RobotModel
from rsis_gym.state import Payload

#: Names that lived here before the split (errors, results, constraints, the prediction), still
#: importable from this module.
__all__ = [
    "CapsuleAbovePlane",
    "CapsuleSphereCollision",
    "FrameCone",
    "FrameHalfspace",
    "HumanPrediction",
    "InfeasibleStartError",
    "LinearConstraints",
    "Linearization",
    "PlanResult",
    "PlannerError",
    "ProblemError",
    "QuadraticCost",
    "SolverError",
    "StateConstraint",
    "TrajectoryProblem",
    "acceleration_operator",
]


class LinearConstraints(NamedTuple):
    """``lower ≤ A θ ≤ upper`` with a sparse ``A`` (CSC) of shape ``(m, n(h+1))``."""

    A: sp.csc_matrix
    lower: np.ndarray
    upper: np.ndarray


class QuadraticCost(NamedTuple):
    """``J(θ) = ½ θᵀ P θ + qᵀ θ + c`` with ``P`` symmetric positive semidefinite (CSC, full)."""

    P: sp.csc_matrix
    q: np.ndarray
    c: float


class Linearization(NamedTuple):
    """The non-convex constraints ``g(θ) ≥ 0`` and their gradient at one trajectory.

    Attributes:
        values: ``(h, m)`` constraint values ``g(θ^q)`` for steps ``q = 1…h`` (``≥ 0`` is feasible);
            for collisions ``d − (d_min + margin)`` in [m].
        gradients: ``(h, m, n)`` ``∂g(θ^q)/∂θ^q`` (each row depends on one time step only).
        time: seconds spent computing them.
    """

    values: np.ndarray
    gradients: np.ndarray
    time: float = 0.0


@dataclass(frozen=True, eq=False)
class TrajectoryProblem:
    """The discretised long-term planning problem (eq. 21/22); build once, hand to any solver.

    Decision variable: ``θ ∈ R^{n(h+1)}``, time-major (``θ[q n + j]`` is joint ``j`` at step ``q``).
    The non-convex constraints apply at steps ``1…h``: ``θ^0 = r^0`` is the measured state, which
    no plan can change (a start already inside ``d_min + margin`` is the shield's business).

    Attributes:
        robot: the robot model (limits Γ from ``robot.limits``).
        reference: ``r``, ``(h+1, n)`` joint positions [rad]; ``r^0`` is the current pose.
        ts: sampling time ``t_s`` [s].
        prediction: predicted human spheres (horizon ``h``) or ``None`` for no collision constraint.
        d_min: minimum distance [m] (eq. 8).
        margin: long-term margin added to ``d_min`` [m] (Section III-C).
        clearance: collision clearance [m] of steps ``1…h`` per step and part ``(h, n_parts)`` or per
            step, capsule and part ``(h, len(capsules), n_parts)`` (see :class:`CapsuleSphereCollision`);
            replaces ``d_min + margin`` in eq. (22c) when given (e.g. a margin that depends on the
            predicted human speed, or on what the short-term layer will enforce).
        w1: weight of ``‖θ − r‖²_S`` [1/rad²].
        w2: weight of ``‖θ‖²_R``, the squared finite-difference acceleration [s⁴/rad²].
        S: diagonal of ``S``, broadcastable to ``(h+1, n)``.
        velocity0: current joint velocity [rad/s]; if given, the acceleration at step 0,
            ``(θ^1 − θ^0 − t_s θ̇_0)/t_s²``, is penalised too (smooth replanning).
        fix_end: also impose ``θ^h = r^h`` (eq. 22b).
        payload: carried workpiece capsule for the collision constraints.
        capsules: capsule indices for the collision constraints (default: all movable).
        velocity_limit: ``θ̇`` bound (n,) [rad/s]; default ``robot.limits.velocity``.
        constraints: extra :class:`StateConstraint` objects (e.g. :class:`FrameHalfspace`).

    Raises:
        ProblemError: bad shapes, NaN/inf, ``h < 2``, non-positive ``ts`` or weights.
        InfeasibleStartError: ``r^0`` (or ``r^h`` with ``fix_end``) outside the joint limits, or
            ``r^h`` not reachable from ``r^0`` within the velocity limits.
    """

    robot: RobotModel
    reference: np.ndarray
    ts: float
    prediction: HumanPrediction | None = None
    d_min: float = 0.05
    margin: float = 0.0
    clearance: np.ndarray | float | None = None
    w1: float = 1.0
    w2: float = 1e-3
    S: np.ndarray | float = 1.0
    velocity0: np.ndarray | None = None
    fix_end: bool = False
    payload: Payload | None = None
    capsules: tuple[int, ...] | None = None
    velocity_limit: np.ndarray | None = None
    constraints: tuple[StateConstraint, ...] = ()
    # Derived in __post_init__.
    _cost: QuadraticCost = field(init=False, repr=False)
    _linear: LinearConstraints = field(init=False, repr=False)
    _bounds: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)
    _step_bound: np.ndarray = field(init=False, repr=False)
    _all_constraints: tuple[StateConstraint, ...] = field(init=False, repr=False)

    def __post_init__(self):
        ref = self._checked_reference()
        h, n = ref.shape[0] - 1, ref.shape[1]
        ts = check_positive(self.ts, "ts")
        object.__setattr__(self, "ts", ts)
        S, v0, vmax = self._checked_weights(ref)
        self._check_prediction(h)
        lo, hi = self.robot.limits.lower, self.robot.limits.upper
        check_in_limits(ref[0], lo, hi, "r^0 (the start pose)")
        if self.fix_end:
            check_in_limits(ref[h], lo, hi, "r^h (the end pose)")
            steps = np.abs(ref[h] - ref[0]) / (h * ts)
            if (steps > vmax * (1 + 1e-9)).any():
                raise InfeasibleStartError(
                    f"r^h is not reachable from r^0 in {h} steps of {ts} s within the velocity limits: needs "
                    f"{steps.round(3).tolist()} rad/s, limits {vmax.round(3).tolist()}"
                )
        object.__setattr__(self, "_cost", _build_cost(ref, ts, self.w1, self.w2, S, v0))
        object.__setattr__(self, "_linear", _build_velocity_rows(h, n, ts, vmax))
        object.__setattr__(self, "_step_bound", ts * vmax)  # the velocity rows' bound on θ^{q+1} − θ^q
        blo = np.tile(lo, h + 1)
        bhi = np.tile(hi, h + 1)
        blo[:n] = bhi[:n] = ref[0]
        if self.fix_end:
            blo[-n:] = bhi[-n:] = ref[h]
        object.__setattr__(self, "_bounds", (blo, bhi))
        object.__setattr__(self, "_all_constraints", self._state_constraints())

    def _checked_reference(self) -> np.ndarray:
        """The reference as a read-only ``(h+1, n)`` float array with ``h ≥ 2`` (stored back)."""
        n = self.robot.nq
        ref = as_float_array(self.reference, "reference")
        if ref.ndim != 2 or ref.shape[1] != n:
            raise ProblemError(f"reference must have shape (h+1, {n}) for {self.robot.name}, got {ref.shape}")
        h = ref.shape[0] - 1
        if h < 2:
            raise ProblemError(f"horizon h must be ≥ 2 (reference of ≥ 3 poses), got h = {h}")
        if not np.isfinite(ref).all():
            raise ProblemError("reference must be finite, got NaN/inf")
        ref.flags.writeable = False
        object.__setattr__(self, "reference", ref)
        return ref

    def _checked_weights(self, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """``(S, θ̇_0, θ̇_max)`` checked: weights, distances, the diagonal ``S``, start velocity and speed limit."""
        n = ref.shape[1]
        for name in ("w1", "w2"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ProblemError(f"{name} must be a finite number ≥ 0, got {value!r}")
        if self.w1 + self.w2 <= 0:
            raise ProblemError("w1 + w2 must be > 0")
        for name in ("d_min", "margin"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ProblemError(f"{name} must be a distance ≥ 0 in metres, got {value!r}")
        try:
            S = np.broadcast_to(np.asarray(self.S, dtype=float), ref.shape)
        except ValueError as err:
            raise ProblemError(f"S must broadcast to {ref.shape}, got shape {np.shape(self.S)}") from err
        if not (np.isfinite(S).all() and (S >= 0).all()):
            raise ProblemError("S must be finite and ≥ 0")
        v0 = None
        if self.velocity0 is not None:
            v0 = as_float_array(self.velocity0, "velocity0").reshape(-1)
            if v0.shape != (n,) or not np.isfinite(v0).all():
                raise ProblemError(f"velocity0 must be a finite ({n},) vector, got shape {v0.shape}")
        vmax = self.robot.limits.velocity if self.velocity_limit is None else self.velocity_limit
        vmax = as_float_array(vmax, "velocity_limit").reshape(-1)
        if vmax.shape != (n,) or not (np.isfinite(vmax).all() and (vmax > 0).all()):
            raise ProblemError(f"velocity_limit must be a positive finite ({n},) vector, got {vmax}")
        return S, v0, vmax

    def _check_prediction(self, h: int) -> None:
        if self.prediction is None:
            return
        if not isinstance(self.prediction, HumanPrediction):
            raise ProblemError(f"prediction must be a HumanPrediction, got {type(self.prediction).__name__}")
        if self.prediction.horizon != h:
            raise ProblemError(
                f"prediction must cover the reference's horizon h = {h} (shape ({h + 1}, n_parts, 3)), "
                f"got h = {self.prediction.horizon}"
            )

    def _state_constraints(self) -> tuple[StateConstraint, ...]:
        """The collision constraint of the prediction (if any), then the extra constraints."""
        extra = tuple(self.constraints)
        for c in extra:
            if not hasattr(c, "evaluate") or not hasattr(c, "rows"):
                raise ProblemError(f"constraints must be StateConstraint objects, got {type(c).__name__}")
        if self.prediction is None:
            return extra
        clearance = self.d_min + self.margin if self.clearance is None else self.clearance
        return (CapsuleSphereCollision(self.robot, self.prediction, clearance, self.capsules, self.payload), *extra)

    # --- sizes ---------------------------------------------------------------------------------
    @property
    def horizon(self) -> int:
        """``h``."""
        return self.reference.shape[0] - 1

    @property
    def n(self) -> int:
        """Joints per step."""
        return self.reference.shape[1]

    @property
    def size(self) -> int:
        """Number of decision variables ``n(h+1)``."""
        return self.reference.size

    @property
    def rows_per_step(self) -> int:
        """Non-convex constraints per time step ``m``."""
        return sum(c.rows for c in self._all_constraints)

    @property
    def n_nonconvex(self) -> int:
        """Number of non-convex constraints ``h · m``."""
        return self.horizon * self.rows_per_step

    # --- inputs --------------------------------------------------------------------------------
    def vector(self, x: np.ndarray) -> np.ndarray:
        """``x`` as the stacked ``(n(h+1),)`` vector; accepts ``(h+1, n)`` too.

        Raises:
            ProblemError: wrong size or NaN/inf.
        """
        x = np.asarray(x, dtype=float)
        if not ((x.ndim == 1 and x.size == self.size) or x.shape == self.reference.shape):
            raise ProblemError(
                f"trajectory must have shape ({self.size},) or {self.reference.shape}, got {x.shape}"
            )
        if not all_finite(x):
            raise ProblemError("trajectory must be finite, got NaN/inf")
        return x.reshape(-1)

    def initial_guess(self) -> np.ndarray:
        """The reference ``r``, stacked (CFS's starting point, Section V-B)."""
        return self.reference.reshape(-1).copy()

    # --- cost (22a) ----------------------------------------------------------------------------
    def quadratic_cost(self) -> QuadraticCost:
        """``(P, q, c)`` with ``J(θ) = ½ θᵀPθ + qᵀθ + c``."""
        return self._cost

    @cached_property
    def quadratic_cost_upper(self) -> sp.csc_matrix:
        """The upper triangle of ``P`` (CSC, sorted indices), as QP solvers such as OSQP take it (cached).

        Masked straight from the CSC arrays (a fifth of ``scipy.sparse.triu``'s time, which goes
        through COO); every new plan needs it once.
        """
        P = self._cost.P if self._cost.P.has_sorted_indices else self._cost.P.sorted_indices()
        cols = np.repeat(np.arange(P.shape[1]), np.diff(P.indptr))
        keep = P.indices <= cols
        indptr = np.zeros(P.shape[1] + 1, dtype=P.indptr.dtype)
        np.cumsum(np.bincount(cols[keep], minlength=P.shape[1]), out=indptr[1:])
        return sp.csc_matrix((P.data[keep], P.indices[keep], indptr), shape=P.shape)

    @cached_property
    def structure(self) -> tuple:
        """What fixes a QP's sparsity: sizes, horizon, rows per step and ``P``'s pattern (cached).

        Two problems with equal structures can share one solver workspace (replanning).
        """
        P = self.quadratic_cost_upper
        n_rows = self._linear.A.shape[0] + self.size + self.n_nonconvex
        return (self.size, n_rows, P.indptr.tobytes(), P.indices.tobytes(), self.horizon, self.rows_per_step, self.n)

    @cached_property
    def quadratic_cost_dense(self) -> np.ndarray:
        """``P`` as a dense (read-only) array, for dense QP solvers and small products (cached)."""
        P = np.ascontiguousarray(self._cost.P.toarray())  # C order, read-only: the kernels' warmed-up type
        P.flags.writeable = False
        return P

    def cost(self, x: np.ndarray) -> float:
        """``J(θ) = w1 ‖θ − r‖²_S + w2 ‖θ‖²_R`` (eq. 22a)."""
        x = self.vector(x)
        P, q, c = self._cost
        if self.size <= 256:  # dense, one compiled loop: a fifth of a sparse product's time at this size
            return quadratic_value(x, self.quadratic_cost_dense, q, c)
        return float(0.5 * x @ (P @ x) + q @ x + c)

    def cost_gradient(self, x: np.ndarray) -> np.ndarray:
        """``∇J(θ) = P θ + q``."""
        x = self.vector(x)
        return self._cost.P @ x + self._cost.q

    # --- convex constraints (21b, 22b) ---------------------------------------------------------
    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-variable ``(lower, upper)``: joint limits, and ``lower = upper`` on fixed boundaries."""
        return self._bounds

    def linear_constraints(self) -> LinearConstraints:
        """Velocity limits by finite differences, ``−t_s θ̇̄ ≤ θ^{q+1} − θ^q ≤ t_s θ̇̄`` (q = 0…h−1)."""
        return self._linear

    # --- non-convex constraints (21c, 22c) -----------------------------------------------------
    def linearize(self, x: np.ndarray) -> Linearization:
        """Values ``g(θ^q)`` and gradients of every non-convex constraint at steps ``1…h``."""
        t0 = time.perf_counter()
        theta = self.vector(x).reshape(self.reference.shape)[1:]
        if not self._all_constraints:
            return Linearization(np.zeros((self.horizon, 0)), np.zeros((self.horizon, 0, self.n)), 0.0)
        if len(self._all_constraints) == 1:
            values, grads = self._all_constraints[0].evaluate(theta)
        else:
            parts = [c.evaluate(theta) for c in self._all_constraints]
            values = np.concatenate([p[0] for p in parts], axis=1)
            grads = np.concatenate([p[1] for p in parts], axis=1)
        return Linearization(values, grads, time.perf_counter() - t0)

    def nonconvex_values(self, x: np.ndarray) -> np.ndarray:
        """``g(θ)`` stacked, shape ``(h·m,)``."""
        return self.linearize(x).values.reshape(-1)

    def nonconvex_jacobian(self, lin: Linearization) -> sp.csr_matrix:
        """The sparse ``(h·m, n(h+1))`` Jacobian of ``g`` from a :class:`Linearization`."""
        h, m, n = lin.gradients.shape
        rows = np.arange(h * m)
        cols = (np.arange(1, h + 1)[:, None, None] * n + np.arange(n)[None, None, :]).repeat(m, axis=1)
        indptr = np.arange(0, h * m * n + 1, n)
        return sp.csr_matrix((lin.gradients.reshape(-1), cols.reshape(-1), indptr), shape=(rows.size, self.size))

    def convex_feasible_set(self, x: np.ndarray, lin: Linearization | None = None) -> LinearConstraints:
        """The linearised constraints of eq. (19b) around ``x``: ``g(x) + ∇g(x)(θ − x) ≥ 0``.

        Returned as ``∇g(x) θ ≥ ∇g(x) x − g(x)`` (upper bound ``+inf``). With the linear
        constraints and bounds this is ``F(x)`` of eq. (19); it is an inner approximation of the
        feasible set where ``g`` is convex in ``θ``.
        """
        x = self.vector(x)
        lin = self.linearize(x) if lin is None else lin
        theta = x.reshape(self.reference.shape)[1:]
        lower = np.einsum("qmn,qn->qm", lin.gradients, theta) - lin.values
        J = self.nonconvex_jacobian(lin).tocsc()
        return LinearConstraints(J, lower.reshape(-1), np.full(lower.size, np.inf))

    def max_violation(self, x: np.ndarray, lin: Linearization | None = None) -> float:
        """Largest violation of any constraint: bounds/boundary/velocity [rad], collision [m].

        The velocity rows ``−t_s θ̇̄ ≤ θ^{q+1} − θ^q ≤ t_s θ̇̄`` are evaluated as
        ``|θ^{q+1} − θ^q| − t_s θ̇̄`` in one compiled loop with the bounds (the same numbers as
        :meth:`linear_constraints`, without a sparse product: CFS calls this once per iterate).
        """
        x = self.vector(x)
        lo, hi = self._bounds
        viol = box_and_step_violation(x, lo, hi, self._step_bound)
        if self._all_constraints:
            lin = self.linearize(x) if lin is None else lin
            viol = max(viol, float(-lin.values.min()))
        return viol


# --------------------------------------------------------------------------------------------
# Builders


def acceleration_operator(h: int, n: int, ts: float, include_start: bool = False) -> sp.csr_matrix:
    """Finite-difference acceleration ``(θ^{q+1} − 2θ^q + θ^{q−1}) / t_s²`` for ``q = 1…h−1``.

    With ``include_start`` a first block row ``(θ^1 − θ^0)/t_s²`` is prepended (the ``− θ̇_0/t_s``
    part goes into the offset, see :func:`_build_cost`).
    """
    d2 = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(h - 1, h + 1))
    if include_start:
        first = sp.csr_matrix(([-1.0, 1.0], ([0, 0], [0, 1])), shape=(1, h + 1))
        d2 = sp.vstack([first, d2])
    return (sp.kron(d2, sp.eye(n)) / ts**2).tocsr()


def _build_cost(ref: np.ndarray, ts: float, w1: float, w2: float, S: np.ndarray,
                v0: np.ndarray | None) -> QuadraticCost:
    h1, n = ref.shape
    r = ref.reshape(-1)
    s = S.reshape(-1)
    A = acceleration_operator(h1 - 1, n, ts, include_start=v0 is not None)
    b = np.zeros(A.shape[0])
    if v0 is not None:
        b[:n] = v0 / ts  # a^0 = (θ^1 − θ^0 − t_s θ̇_0)/t_s² = A_0 θ − θ̇_0/t_s
    P = 2.0 * (w1 * sp.diags(s) + w2 * (A.T @ A))
    q = -2.0 * (w1 * s * r + w2 * (A.T @ b))
    c = float(w1 * s @ (r * r) + w2 * b @ b)
    return QuadraticCost(sp.csc_matrix(P), q, c)


def _build_velocity_rows(h: int, n: int, ts: float, vmax: np.ndarray) -> LinearConstraints:
    d1 = sp.diags([-1.0, 1.0], [0, 1], shape=(h, h + 1))
    A = sp.kron(d1, sp.eye(n)).tocsc()
    bound = np.tile(ts * vmax, h)
    return LinearConstraints(A, -bound, bound)
