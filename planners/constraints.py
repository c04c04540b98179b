"""The non-convex state constraints ``g(θ^q) ≥ 0`` of the trajectory problem (eq. 17's Γ_e, 21c, 22c).

Each is a :class:`StateConstraint`: rows per step and an ``evaluate`` that returns values and
*analytic* gradients at every step of a trajectory, so every solver reads the same derivatives.
:class:`CapsuleSphereCollision` is eq. (22c) against predicted human spheres (the shield's
capsule–sphere geometry, :func:`planners._kernels.capsule_sphere_rows`); :class:`FrameHalfspace`,
:class:`CapsuleAbovePlane` and :class:`FrameCone` keep a frame or the capsules on one side of a
plane or inside a cone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from planners._checks import as_float_array
from planners._kernels import capsule_sphere_rows
from planners._poses import CapsuleAxes, FramePoint
from planners.errors import ProblemError
from planners.prediction import HumanPrediction
from rsis_gym.robot import RobotModel
from rsis_gym.state import Payload


class StateConstraint(Protocol):
    """``g(θ^q) ≥ 0`` at every step ``q = 1…h``, with its analytic gradient (eq. 17's Γ_e).

    Attributes:
        rows: constraints per time step ``m``.
    """

    rows: int

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values ``(h, m)`` and gradients ``(h, m, n)`` at ``theta`` = ``(h, n)`` (steps 1…h)."""
        ...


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
        clr = as_float_array(clearance, "clearance")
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
        self._axes = CapsuleAxes(robot, caps, payload)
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
        self._point = FramePoint(robot, frame)
        self.robot = robot
        n_vec = as_float_array(normal, "normal").reshape(-1)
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
        self._axes = CapsuleAxes(robot, self.capsules, payload)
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
        self._point = FramePoint(robot, frame)
        c = as_float_array(centre, "centre").reshape(-1)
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
