"""Robot kinematics along a joint trajectory for the planners' constraints (one Pinocchio pass per pose).

:class:`JointPoses` places every joint and computes the joint Jacobian at each pose, shared per
robot model and thread by every capsule constraint of a problem; :class:`CapsuleAxes` reads the
capsule axes off those placements; :class:`FramePoint` gives one frame's positions and
translational Jacobians.
"""

from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin

from planners.errors import ProblemError
from rsis_gym.robot import RobotModel
from rsis_gym.state import Payload


class JointPoses:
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
    def of(cls, robot: RobotModel) -> JointPoses:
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


class CapsuleAxes:
    """Capsule axes and joint Jacobians along a joint trajectory: one Pinocchio pass per step.

    The axis end points are fixed in their parent joints' frames (read once from the robot's
    capsules at its neutral pose; the payload's are given in its joint frame), so each step needs
    only the placements of the capsules' joints and the joint Jacobian (:class:`JointPoses`,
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
        """Joint placements ``(h, njoints, 4, 4)`` and Jacobians ``(h, 6, n)`` (:class:`JointPoses`, shared)."""
        return JointPoses.of(self._robot)(theta)

    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End points ``a``, ``b`` ``(h, K, 3)`` [m] and Jacobians ``(h, 6, n)`` at the ``h`` poses ``theta``.

        Jacobian column ``j`` is joint ``j``'s unit twist in the world frame at the world origin
        (rows 0–2 linear, 3–5 angular), as :attr:`rsis_gym.robot.Kinematics.jacobians`; mask it
        with :attr:`support` per capsule.
        """
        placement, jac = self.poses(theta)
        ends = placement[:, self.joint] @ self.local  # (h, K, 4, 2)
        return ends[..., :3, 0], ends[..., :3, 1], jac


class FramePoint:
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
