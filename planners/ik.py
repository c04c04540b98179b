"""Inverse kinematics for the ending poses of the pick-and-place phases (paper Section VII-B).

Damped least squares on the tool-tip position and the tool axis direction (the suction tool
points along the last link's +x; for picking it points down). Rotation about the tool axis is
free. Pinocchio computes the frame Jacobian of the MJCF site.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rsis_gym.robot import RobotModel


class IKError(RuntimeError):
    """Inverse kinematics did not reach the goal within tolerance."""


def solve_ik(robot: RobotModel, position: np.ndarray, q0: np.ndarray, frame: str = "robot/tcp",
             axis: np.ndarray | tuple[float, float, float] | None = (0.0, 0.0, -1.0), iterations: int = 200,
             tolerance: float = 1e-4, damping: float = 1e-3, raise_on_failure: bool = True) -> np.ndarray:
    """Joint positions that put ``frame`` at ``position`` with its x axis along ``axis``.

    Args:
        robot: the robot model.
        position: goal position of the frame [m].
        q0: initial guess (e.g. the current configuration) [rad].
        frame: MJCF site or body name.
        axis: goal direction of the frame's x axis (tool axis); ``None`` for position only.
        iterations: maximum number of DLS steps.
        tolerance: convergence threshold on the error norm.
        damping: DLS damping λ².
        raise_on_failure: raise :class:`IKError` if not converged, else return the best iterate.

    Returns:
        Joint positions within the joint limits.
    """
    model = robot.pin_model
    data = model.createData()
    if not model.existFrame(frame):
        raise ValueError(f"unknown frame {frame!r} for IK")
    fid = model.getFrameId(frame)
    goal = np.asarray(position, dtype=float)
    target_axis = None if axis is None else np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    lo, hi = robot.limits.lower, robot.limits.upper
    q = np.clip(np.asarray(q0, dtype=float).copy(), lo, hi)
    err_norm = np.inf
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        pose = data.oMf[fid]
        e_pos = goal - pose.translation
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        if target_axis is None:
            e, Jt = e_pos, J[:3]
        else:
            tool_axis = pose.rotation[:, 0]
            e_rot = np.cross(tool_axis, target_axis)  # rotation that aligns the axes (small angle)
            e = np.concatenate([e_pos, 0.3 * e_rot])
            Jt = np.vstack([J[:3], 0.3 * J[3:]])
        err_norm = float(np.linalg.norm(e))
        if err_norm < tolerance:
            return q
        dq = Jt.T @ np.linalg.solve(Jt @ Jt.T + damping * np.eye(len(e)), e)
        q = np.clip(q + dq, lo, hi)
    if raise_on_failure:
        raise IKError(f"IK for {frame} → {goal} did not converge (error {err_norm:.2e} > {tolerance:.0e})")
    return q
