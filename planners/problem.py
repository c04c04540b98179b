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

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from planners._kernels import all_finite, box_and_step_violation, capsule_sphere_rows, quadratic_value
from rsis_gym.robot import RobotModel
from rsis_gym.state import HumanBounds, HumanEstimate, Payload

# --------------------------------------------------------------------------------------------
# Exceptions


class PlannerError(Exception):
    """Base class of every error the planners raise."""


class ProblemError(PlannerError, ValueError):
    """Bad input to a planning problem: wrong shape, NaN/inf, horizon too short, bad option."""


class InfeasibleStartError(ProblemError):
    """The fixed boundary conditions (θ^0 = r^0, θ^h = r^h) violate the joint limits Γ."""


class SolverError(PlannerError, RuntimeError):
    """A solver failed in a way that leaves no usable trajectory."""


# --------------------------------------------------------------------------------------------
# Value objects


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
class PlanResult:
    """What every solver of a :class:`TrajectoryProblem` returns.

    Attributes:
        trajectory: ``(h+1, n)`` joint positions [rad]; for a CFS that did not converge, its last
            feasible iterate (if it ever had one).
        cost: ``J`` of ``trajectory``.
        max_violation: largest violation of any constraint by ``trajectory`` ([rad] or [m]).
        feasible: ``max_violation ≤`` the solver's feasibility tolerance.
        converged: the solver's own convergence test passed.
        status: short solver status (``"converged"``, ``"max_iterations"``, ``"infeasible"``, …).
        solver: ``"cfs"``, ``"slsqp"`` or ``"ipopt"``.
        iterations: outer iterations (CFS: QPs solved; SLSQP/IPOPT: their iteration count).
        solve_time: wall time of the solve [s].
        convexify_time: time spent evaluating constraints and their gradients [s].
        qp_time: CFS only, time spent in the QP solver (DAQP or OSQP, see ``qp_solver``) [s].
        cost_history: cost of each accepted iterate (CFS: starting with the initial guess).
        violation_history: max violation of each accepted iterate (CFS).
        qp_solver: CFS only, the QP backend: ``"daqp"`` or ``"osqp"``; ``"daqp+osqp×k"`` when OSQP
            re-solved ``k`` QPs that DAQP did not certify.
    """

    trajectory: np.ndarray
    cost: float
    max_violation: float
    feasible: bool
    converged: bool
    status: str
    solver: str
    iterations: int
    solve_time: float
    convexify_time: float = 0.0
    qp_time: float = 0.0
    cost_history: tuple[float, ...] = ()
    violation_history: tuple[float, ...] = ()
    qp_solver: str = ""


# --------------------------------------------------------------------------------------------
# Human prediction


@dataclass(frozen=True, eq=False)
class HumanPrediction:
    """Predicted human parts over the horizon, as spheres (Section III-C "rough estimation").

    Attributes:
        position: ``(h+1, n_parts, 3)`` sphere centres at ``t_0 + q t_s`` in [m].
        radius: ``(n_parts,)`` sphere radii in [m].
        names: part names (optional, for diagnostics).

    Raises:
        ProblemError: wrong shapes, NaN/inf or negative radii.
    """

    position: np.ndarray
    radius: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self):
        pos = _as_float_array(self.position, "HumanPrediction.position")
        if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or pos.shape[1] < 1:
            raise ProblemError(f"HumanPrediction.position must have shape (h+1, n_parts, 3), got {pos.shape}")
        bad = ~np.isfinite(pos).all(axis=(1, 2))
        if bad.any():
            raise ProblemError(
                f"HumanPrediction.position must be finite, got NaN/inf at steps {np.flatnonzero(bad).tolist()}"
            )
        rad = _as_float_array(self.radius, "HumanPrediction.radius").reshape(-1)
        if rad.shape != (pos.shape[1],):
            raise ProblemError(f"HumanPrediction.radius must have shape ({pos.shape[1]},), got {rad.shape}")
        if not (np.isfinite(rad).all() and (rad >= 0).all()):
            raise ProblemError(f"HumanPrediction.radius must be finite and ≥ 0, got {rad}")
        if self.names and len(self.names) != pos.shape[1]:
            raise ProblemError(f"HumanPrediction.names must name {pos.shape[1]} parts, got {len(self.names)}")
        pos.flags.writeable = False
        rad.flags.writeable = False
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "radius", rad)

    @property
    def horizon(self) -> int:
        """``h``: the prediction covers steps ``0…h``."""
        return self.position.shape[0] - 1

    @classmethod
    def constant_velocity(
        cls,
        human: HumanEstimate,
        horizon: int,
        ts: float,
        bounds: HumanBounds | None = None,
        parts: Sequence[str] | None = None,
        duration: float | None = None,
    ) -> HumanPrediction:
        """Constant-velocity prediction ``p^q = p + min(q t_s, T_v) ṗ`` (Section VII-B, "constant speed").

        Args:
            human: the current estimate (positions, velocities, radii, uncertainty).
            horizon: ``h`` (number of steps after the current one).
            ts: sampling time ``t_s`` [s].
            bounds: if given, predictions are clipped to the human workspace box.
            parts: names of the parts to keep (default all).
            duration: ``T_v`` [s], how long the parts keep their velocity before they stop (a hand
                reaches somewhere and stays); ``None`` = the whole horizon (the paper's model).

        Returns:
            The prediction; radii include the estimate's uncertainty.
        """
        h = _check_horizon(horizon)
        ts = _check_positive(ts, "ts")
        keep = list(range(len(human.names))) if parts is None else [_part_index(human, p) for p in parts]
        pos = np.asarray(human.position, dtype=float)[keep]
        vel = np.asarray(human.velocity, dtype=float)[keep]
        for name, arr in (("position", pos), ("velocity", vel)):
            if not np.isfinite(arr).all():
                raise ProblemError(f"human {name} must be finite, got {arr.tolist()}")
        steps = np.arange(h + 1)[:, None, None] * ts
        if duration is not None:
            if not np.isfinite(duration) or duration < 0:
                raise ProblemError(f"duration must be a time ≥ 0 in seconds or None, got {duration!r}")
            steps = np.minimum(steps, float(duration))
        traj = pos[None] + steps * vel[None]
        if bounds is not None:
            traj = np.clip(traj, bounds.workspace_low, bounds.workspace_high)
        radius = np.asarray(human.radius, dtype=float)[keep]
        unc = np.asarray(human.uncertainty, dtype=float)
        if unc.size:
            radius = radius + unc[keep]
        return cls(traj, radius, tuple(human.names[i] for i in keep))

    @classmethod
    def static(cls, position: np.ndarray, radius: np.ndarray | float, horizon: int) -> HumanPrediction:
        """Parts that stay at ``position`` (``(n_parts, 3)``) for the whole horizon."""
        h = _check_horizon(horizon)
        pos = _as_float_array(position, "position").reshape(-1, 3)
        rad = np.broadcast_to(np.asarray(radius, dtype=float), (pos.shape[0],)).copy()
        return cls(np.repeat(pos[None], h + 1, axis=0), rad)


# --------------------------------------------------------------------------------------------
# Non-convex state constraints


class StateConstraint(Protocol):
    """``g(θ^q) ≥ 0`` at every step ``q = 1…h``, with its analytic gradient (eq. 17's Γ_e).

    Attributes:
        rows: constraints per time step ``m``.
    """

    rows: int

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(h, m)`` and gradients ``(h, m, n)`` at ``theta`` = ``(h, n)`` (steps 1…h)."""
        ...


class _JointPoses:
    """Every joint's world placement and the joint Jacobian at each pose of a trajectory.

    One Pinocchio ``computeJointJacobians`` per pose. The capsule constraints of a problem are
    linearised at the same iterate, so the result for the last trajectory is kept and returned
    again for equal poses: one pass per CFS iteration, however many constraints read it. Shared
    per robot model and thread (:meth:`of`), each instance with its own Pinocchio data; callers
    must not modify the returned arrays.
    """

    _local = threading.local()
    _kept = 8  # models per thread whose instance is kept

    def __init__(self, model: pin.Model):
        self.model, self._data = model, model.createData()
        self._theta: np.ndarray | None = None
        self._result: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))

    @classmethod
    def of(cls, robot: RobotModel) -> _JointPoses:
        """The instance for ``robot``'s Pinocchio model in this thread."""
        cache: dict = cls._local.__dict__.setdefault("by_model", {})
        poses = cache.get(id(robot.pin_model))
        if poses is None or poses.model is not robot.pin_model:
            if len(cache) >= cls._kept:
                cache.pop(next(iter(cache)))
            poses = cache[id(robot.pin_model)] = cls(robot.pin_model)
        return poses

    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Placements ``(h, njoints, 4, 4)`` (homogeneous) and Jacobians ``(h, 6, n)`` at the ``h`` poses ``theta``.

        Jacobian column ``j`` is joint ``j``'s unit twist in the world frame at the world origin
        (rows 0–2 linear, 3–5 angular), as :attr:`rsis_gym.robot.Kinematics.jacobians`.
        """
        last = self._theta
        if last is not None and last.shape == theta.shape and (last == theta).all():
            return self._result
        m, d = self.model, self._data
        h = theta.shape[0]
        jac = np.empty((h, 6, theta.shape[1]))
        placement = np.empty((h, m.njoints, 4, 4))
        for q in range(h):
            jac[q] = pin.computeJointJacobians(m, d, theta[q])  # also places the joints (d.oMi)
            placement[q] = [joint.homogeneous for joint in d.oMi.tolist()]  # one copy per step
        self._theta, self._result = np.array(theta, dtype=float), (placement, jac)
        return self._result


class _CapsuleAxes:
    """Capsule axes and joint Jacobians along a joint trajectory: one Pinocchio pass per step.

    The axis end points are fixed in their parent joints' frames (read once from the robot's
    capsules at its neutral pose; the payload's are given in its joint frame), so each step needs
    only the placements of the capsules' joints and the joint Jacobian (:class:`_JointPoses`,
    shared with the problem's other capsule constraints) — no velocity terms, no per-step Python
    objects.

    Args:
        robot: robot model.
        capsules: capsule indices (link capsules; the payload, if any, is appended last).
        payload: carried workpiece capsule, or ``None``.
    """

    def __init__(self, robot: RobotModel, capsules: np.ndarray, payload: Payload | None):
        kin = robot.kinematics(robot.neutral, np.zeros(robot.nq), payload)
        parents = (*robot.capsule_joints, int(payload.joint)) if payload is not None else robot.capsule_joints
        self._robot = robot
        data = robot.pin_model.createData()
        pin.forwardKinematics(robot.pin_model, data, robot.neutral)
        #: (K,) capsule k's axis is fixed in the frame of joint ``joint[k]``.
        self.joint = np.asarray(parents, dtype=np.int64)[capsules]
        local = np.ones((capsules.size, 4, 2))  # homogeneous end points [a b] in the joint frame
        for i, k in enumerate(capsules):
            joint = data.oMi[int(parents[k])]
            local[i, :3, 0] = joint.actInv(kin.capsules.a[k])
            local[i, :3, 1] = joint.actInv(kin.capsules.b[k])
        #: (K, 4, 2) homogeneous axis end points ``[a b]`` in their joints' frames [m].
        self.local = local
        #: (K, n) 1 where a dof moves the capsule.
        self.support = np.ascontiguousarray(kin.support[capsules], dtype=float)
        #: (K,) capsule radii [m].
        self.radius = np.ascontiguousarray(kin.capsules.radius[capsules], dtype=float)

    def poses(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint placements ``(h, njoints, 4, 4)`` and Jacobians ``(h, 6, n)`` (:class:`_JointPoses`, shared)."""
        return _JointPoses.of(self._robot)(theta)

    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End points ``a``, ``b`` ``(h, K, 3)`` [m] and Jacobians ``(h, 6, n)`` at the ``h`` poses ``theta``.

        Jacobian column ``j`` is joint ``j``'s unit twist in the world frame at the world origin
        (rows 0–2 linear, 3–5 angular), as :attr:`rsis_gym.robot.Kinematics.jacobians`; mask it
        with :attr:`support` per capsule.
        """
        placement, jac = self.poses(theta)
        ends = placement[:, self.joint] @ self.local  # (h, K, 4, 2)
        return ends[..., :3, 0], ends[..., :3, 1], jac


class CapsuleSphereCollision:
    """Robot capsules vs predicted human spheres (eq. 22c): ``‖c_k(θ^q) − p^q_i‖ − r_k − r_i − clearance ≥ 0``.

    ``c_k`` is the point of capsule ``k``'s axis closest to the sphere centre ``p^q_i`` (the paper
    computes the distance "with respect to the centerlines of the capsules", Section VII-B). Its
    gradient is ``∂d/∂θ = nᵀ J_c`` with ``n = (c − p)/‖c − p‖`` and ``J_c`` the Pinocchio point
    Jacobian at the witness point (Danskin: the closest point may be held fixed). Rows are ordered
    ``(capsule, part)``.

    Args:
        robot: robot model.
        prediction: the predicted human spheres, horizon ``h``.
        clearance: ``d_min + margin`` in [m]: a scalar, per step and part ``(h, n_parts)``, or per
            step, capsule and part ``(h, len(capsules), n_parts)`` (steps ``1…h``).
        capsules: capsule indices to check (default: every capsule some joint moves, plus the
            payload if given).
        payload: carried workpiece capsule (appended after the link capsules), or ``None``.
    """

    def __init__(self, robot: RobotModel, prediction: HumanPrediction, clearance: float | np.ndarray,
                 capsules: Sequence[int] | None = None, payload: Payload | None = None):
        self.robot = robot
        self.prediction = prediction
        self.payload = payload
        n_caps = robot.n_capsules + (payload is not None)
        if capsules is None:
            kin = robot.kinematics(robot.neutral, np.zeros(robot.nq), payload)
            capsules = [k for k in range(n_caps) if kin.support[k].any()]
        caps = np.asarray(capsules, dtype=int).reshape(-1)
        if caps.size == 0 or caps.min() < 0 or caps.max() >= n_caps:
            raise ProblemError(f"capsules must be indices in [0, {n_caps - 1}], got {caps.tolist()}")
        self.capsules = caps
        n_parts = prediction.position.shape[1]
        self.rows = caps.size * n_parts
        shape = (prediction.horizon, caps.size, n_parts)
        clr = _as_float_array(clearance, "clearance")
        if clr.ndim == 2:  # (h, n_parts): the same for every capsule
            clr = clr[:, None, :]
        try:
            clr = np.broadcast_to(clr, shape)
        except ValueError:
            raise ProblemError(
                f"clearance must be a scalar or have shape (h, n_parts) = ({shape[0]}, {n_parts}) or "
                f"(h, n_capsules, n_parts) = {shape}, got shape {np.shape(clearance)}"
            ) from None
        if not (np.isfinite(clr).all() and (clr >= 0).all()):
            raise ProblemError("clearance must be finite and ≥ 0 [m]")
        #: ``(h, n_capsules, n_parts)`` clearance of steps ``1…h`` [m].
        self.clearance = np.array(clr, dtype=float, order="C")  # writeable copies: one compiled signature
        self._axes = _CapsuleAxes(robot, caps, payload)
        self._centre = np.array(prediction.position[1:], order="C")  # steps 1…h
        self._sphere_radius = np.array(prediction.radius)

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(h, K·P)`` [m] and gradients ``(h, K·P, n)`` at steps 1…h.

        One Pinocchio pass places the joints (shared with the problem's other capsule
        constraints); the segment–point distances, normals and ``nᵀ J_c`` rows are one compiled
        loop (:func:`planners._kernels.capsule_sphere_rows`).
        """
        h = theta.shape[0]
        placement, jac = self._axes.poses(theta)
        axes = self._axes
        return capsule_sphere_rows(placement, axes.joint, axes.local, jac, axes.support, axes.radius,
                                   self._centre[:h], self._sphere_radius, self.clearance[:h])


class _FramePoint:
    """A robot frame's positions and translational Jacobians along a joint trajectory (Pinocchio)."""

    def __init__(self, robot: RobotModel, frame: str):
        model = robot.pin_model
        if not model.existFrame(frame):
            raise ProblemError(f"unknown frame {frame!r}; expected one of {[f.name for f in model.frames]}")
        self._model, self._data, self._frame = model, model.createData(), model.getFrameId(frame)

    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(h, 3)`` [m] and Jacobians ``(h, 3, n)`` of the frame at the ``h`` poses ``theta``."""
        m, d, f = self._model, self._data, self._frame
        positions = np.empty((theta.shape[0], 3))
        jacobians = np.empty((theta.shape[0], 3, theta.shape[1]))
        for q in range(theta.shape[0]):
            jacobians[q] = pin.computeFrameJacobian(m, d, theta[q], f, pin.LOCAL_WORLD_ALIGNED)[:3]  # places frames
            positions[q] = d.oMf[f].translation
        return positions, jacobians


class FrameHalfspace:
    """A frame kept on one side of a plane: ``normal · p_frame(θ) ≤ offset``, i.e. ``g = offset − nᵀp ≥ 0``.

    The paper's Fig. 7 danger zone ``x ≥ 1.7`` of the planar arm's end point is
    ``FrameHalfspace(robot, "robot/ee", (1, 0, 0), 1.7)``; in configuration space it reads
    ``cos θ1 + cos(θ1 + θ2) ≤ 1.7``.

    Args:
        robot: robot model.
        frame: MJCF site or body name.
        normal: plane normal (3,), pointing into the forbidden side.
        offset: plane offset [m].
    """

    rows = 1

    def __init__(self, robot: RobotModel, frame: str, normal: Sequence[float], offset: float):
        self._point = _FramePoint(robot, frame)
        self.robot = robot
        n_vec = _as_float_array(normal, "normal").reshape(-1)
        if n_vec.shape != (3,) or not np.isfinite(n_vec).all() or np.linalg.norm(n_vec) == 0:
            raise ProblemError(f"normal must be a finite non-zero (3,) vector, got {n_vec}")
        self.normal = n_vec
        self.offset = float(offset)

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(h, 1)`` and gradients ``(h, 1, n)``."""
        p, jac = self._point(theta)
        values = self.offset - p @ self.normal
        grads = -np.einsum("j,qjn->qn", self.normal, jac)
        return values[:, None], grads[:, None]


class CapsuleAbovePlane:
    """Capsules kept above a horizontal plane: ``z(end) − r_k − z_0 − clearance ≥ 0`` at both axis ends.

    A capsule's lowest point over a horizontal plane is one of its axis ends, so two rows per
    capsule (ends ``a``, ``b``) express "the whole capsule is above the plane"; the gradient of an
    end's height is the z row of its point Jacobian. Used for the table the arm works on: the
    shield models the humans only and may push the arm into the table while evading a hand, where
    the links drag and stick; a plan that keeps the links above it lifts them out first.

    Args:
        robot: robot model.
        capsules: capsule indices (link capsules; the payload, if any, is appended last).
        height: plane height ``z_0`` [m].
        clearance: per step and row ``(h, 2·len(capsules))`` or a scalar [m] (steps ``1…h``).
        payload: carried workpiece capsule, or ``None``.
    """

    def __init__(self, robot: RobotModel, capsules: Sequence[int], height: float, clearance,
                 payload: Payload | None = None):
        self.robot, self.payload = robot, payload
        self.capsules = np.asarray(capsules, dtype=int).reshape(-1)
        n_caps = robot.n_capsules + (payload is not None)
        if self.capsules.size == 0 or self.capsules.min() < 0 or self.capsules.max() >= n_caps:
            raise ProblemError(f"capsules must be indices in [0, {n_caps - 1}], got {self.capsules.tolist()}")
        self.rows = 2 * self.capsules.size
        self.height = float(height)
        self.clearance = np.asarray(clearance, dtype=float)
        if not np.isfinite(self.clearance).all():
            raise ProblemError("clearance must be finite")
        self._axes = _CapsuleAxes(robot, self.capsules, payload)
        self._support = np.repeat(self._axes.support, 2, axis=0)  # rows: (a, b) per capsule

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(h, 2K)`` [m] and gradients ``(h, 2K, n)`` at steps 1…h."""
        h = theta.shape[0]
        a, b, jac = self._axes(theta)  # (h, K, 3) twice, (h, 6, n)
        ends = np.stack((a, b), axis=2).reshape(h, -1, 3)  # rows (a, b) per capsule
        radius = np.repeat(self._axes.radius, 2)
        clearance = np.broadcast_to(self.clearance, (h, self.rows)) if self.clearance.ndim < 2 else self.clearance[:h]
        values = ends[..., 2] - radius[None] - self.height - clearance
        # z row of J_p = J_lin − [p]× J_ang:  J_lin,z + p_y J_ang,x − p_x J_ang,y
        grads = (jac[:, None, 2] + ends[..., 1, None] * jac[:, None, 3] - ends[..., 0, None] * jac[:, None, 4])
        grads = grads * self._support[None]
        return values, grads


class FrameCone:
    """A frame kept inside an upward cone, ``g = r_0 + s (z − z_0) − ‖p_xy − c_xy‖ ≥ 0`` (a state constraint, eq. 17).

    The cone has its apex circle of radius ``r_0`` at height ``z_0`` around the vertical axis
    through ``c`` and widens by ``s`` metres per metre of height. A tool that must come down onto
    an object (the workpiece, a box floor) and is kept in such a cone can only leave the object
    upwards, never sideways through it. The horizontal distance is smoothed,
    ``√(‖p_xy − c_xy‖² + ε²)``, so the gradient is defined on the axis.

    Args:
        robot: robot model.
        frame: MJCF site or body name.
        centre: a point on the cone's axis (3,) [m]; its height is ``z_0``.
        radius: ``r_0`` [m] (> 0).
        slope: ``s`` ≥ 0.
    """

    rows = 1
    _EPS = 1e-3

    def __init__(self, robot: RobotModel, frame: str, centre: Sequence[float], radius: float, slope: float = 0.5):
        self._point = _FramePoint(robot, frame)
        c = _as_float_array(centre, "centre").reshape(-1)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise ProblemError(f"centre must be a finite (3,) point, got {c}")
        if not (np.isfinite(radius) and radius > 0 and np.isfinite(slope) and slope >= 0):
            raise ProblemError(f"radius must be > 0 and slope ≥ 0, got radius={radius!r}, slope={slope!r}")
        self.centre, self.radius, self.slope = c, float(radius), float(slope)

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(h, 1)`` [m] and gradients ``(h, 1, n)``."""
        p, jac = self._point(theta)
        off = p[:, :2] - self.centre[:2]
        rho = np.sqrt((off * off).sum(axis=1) + self._EPS**2)
        values = self.radius + self.slope * (p[:, 2] - self.centre[2]) - rho
        grads = self.slope * jac[:, 2] - np.einsum("qj,qjn->qn", off / rho[:, None], jac[:, :2])
        return values[:, None], grads[:, None]


# --------------------------------------------------------------------------------------------
# The problem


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
        n = self.robot.nq
        ref = _as_float_array(self.reference, "reference")
        if ref.ndim != 2 or ref.shape[1] != n:
            raise ProblemError(f"reference must have shape (h+1, {n}) for {self.robot.name}, got {ref.shape}")
        h = ref.shape[0] - 1
        if h < 2:
            raise ProblemError(f"horizon h must be ≥ 2 (reference of ≥ 3 poses), got h = {h}")
        if not np.isfinite(ref).all():
            raise ProblemError("reference must be finite, got NaN/inf")
        ref.flags.writeable = False
        object.__setattr__(self, "reference", ref)
        ts = _check_positive(self.ts, "ts")
        object.__setattr__(self, "ts", ts)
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
            v0 = _as_float_array(self.velocity0, "velocity0").reshape(-1)
            if v0.shape != (n,) or not np.isfinite(v0).all():
                raise ProblemError(f"velocity0 must be a finite ({n},) vector, got shape {v0.shape}")
        vmax = self.robot.limits.velocity if self.velocity_limit is None else self.velocity_limit
        vmax = _as_float_array(vmax, "velocity_limit").reshape(-1)
        if vmax.shape != (n,) or not (np.isfinite(vmax).all() and (vmax > 0).all()):
            raise ProblemError(f"velocity_limit must be a positive finite ({n},) vector, got {vmax}")
        if self.prediction is not None:
            if not isinstance(self.prediction, HumanPrediction):
                raise ProblemError(f"prediction must be a HumanPrediction, got {type(self.prediction).__name__}")
            if self.prediction.horizon != h:
                raise ProblemError(
                    f"prediction must cover the reference's horizon h = {h} (shape ({h + 1}, n_parts, 3)), "
                    f"got h = {self.prediction.horizon}"
                )
        lo, hi = self.robot.limits.lower, self.robot.limits.upper
        _check_in_limits(ref[0], lo, hi, "r^0 (the start pose)")
        if self.fix_end:
            _check_in_limits(ref[h], lo, hi, "r^h (the end pose)")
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
        extra = tuple(self.constraints)
        for c in extra:
            if not hasattr(c, "evaluate") or not hasattr(c, "rows"):
                raise ProblemError(f"constraints must be StateConstraint objects, got {type(c).__name__}")
        if self.prediction is not None:
            clearance = self.d_min + self.margin if self.clearance is None else self.clearance
            collision = CapsuleSphereCollision(self.robot, self.prediction, clearance, self.capsules, self.payload)
            extra = (collision, *extra)
        object.__setattr__(self, "_all_constraints", extra)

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


# --------------------------------------------------------------------------------------------
# Checks


def _as_float_array(x, name: str) -> np.ndarray:
    try:
        return np.array(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name} must be a numeric array, got {type(x).__name__}") from err


def _check_horizon(h) -> int:
    if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 2:
        raise ProblemError(f"horizon must be an integer ≥ 2, got {h!r}")
    return int(h)


def _check_positive(x, name: str) -> float:
    try:
        value = float(x)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name} must be a positive number, got {x!r}") from err
    if not np.isfinite(value) or value <= 0:
        raise ProblemError(f"{name} must be a positive finite number, got {x!r}")
    return value


def _check_in_limits(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, what: str, tol: float = 1e-9) -> None:
    bad = (q < lo - tol) | (q > hi + tol)
    if bad.any():
        j = np.flatnonzero(bad).tolist()
        raise InfeasibleStartError(
            f"{what} must lie within the joint limits; joints {j} are {q[bad].round(4).tolist()}, "
            f"limits [{lo[bad].round(4).tolist()}, {hi[bad].round(4).tolist()}]"
        )


def _part_index(human: HumanEstimate, name: str) -> int:
    try:
        return human.names.index(name)
    except ValueError:
        raise ProblemError(f"unknown human part {name!r}; expected one of {list(human.names)}") from None
