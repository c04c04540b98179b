"""Reference trajectories for the pick-and-place phases (paper Section VII-B, Fig. 12).

"In each phase, the ending pose will be estimated first. […] Then the time T for the robot to
go to the ending pose will be estimated assuming that the robot end point is moving at a
constant speed. Then h is set as T/t_s, r^0 in the reference trajectory as the current pose, and
r^h as the ending pose. The reference trajectory r is then obtained by linear interpolation
between r^0 and r^h."

The ending pose comes from :func:`planners.ik.solve_ik` (tool tip on the phase goal, tool axis
pointing down). ``T`` is the larger of the end-point estimate ``‖Δp‖ / speed`` and what the joint
velocity limits allow (a wrist turn moves the tip little but still takes time). A long motion is
truncated at ``max_horizon`` steps: the reference then ends part-way along the interpolation and
``reaches_goal`` is ``False`` (a rolling horizon, replanned before the end).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.ik import solve_ik
from planners.problem import ProblemError
from rsis_gym.robot import RobotModel

#: Tool frame whose position the pick-and-place goals refer to.
TOOL_FRAME = "robot/tcp"
#: Tool axis direction for picking and placing (the suction cup points down).
TOOL_AXIS = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True, eq=False)
class PhaseReference:
    """The reference of one task phase.

    Attributes:
        phase: task phase (1–8, Fig. 12).
        trajectory: ``r``, ``(h+1, n)`` joint positions [rad], ``r^0`` = current pose.
        ts: sampling time ``t_s`` [s].
        goal_position: tool-tip goal of the phase [m].
        goal_q: ending pose ``r_h`` from IK [rad] (the last sample if ``reaches_goal``).
        duration: estimated time ``T`` to the ending pose [s].
        reaches_goal: the horizon covers ``T`` (so ``θ^h = r^h`` may be imposed).
        suction: suction command of the phase.
    """

    phase: int
    trajectory: np.ndarray
    ts: float
    goal_position: np.ndarray
    goal_q: np.ndarray
    duration: float
    reaches_goal: bool
    suction: bool

    @property
    def horizon(self) -> int:
        """``h``."""
        return self.trajectory.shape[0] - 1


def motion_duration(robot: RobotModel, q0: np.ndarray, q1: np.ndarray, distance: float, speed: float,
                    velocity_fraction: float = 0.5) -> float:
    """``T = max(distance / speed, max_j |Δθ_j| / (fraction · θ̇̄_j))`` [s]."""
    if not np.isfinite(speed) or speed <= 0:
        raise ProblemError(f"speed must be a positive end-point speed in m/s, got {speed!r}")
    joint_time = float(np.max(np.abs(q1 - q0) / (velocity_fraction * robot.limits.velocity)))
    return max(float(distance) / speed, joint_time)


def linear_reference(q0: np.ndarray, q1: np.ndarray, duration: float, ts: float,
                     min_horizon: int = 2, max_horizon: int | None = None) -> tuple[np.ndarray, bool]:
    """Linear interpolation from ``q0`` to ``q1`` over ``duration``, sampled every ``ts``.

    ``h = clip(ceil(T / t_s), min_horizon, max_horizon)``; sample ``q`` is
    ``q0 + min(1, q t_s / T)(q1 − q0)``, so after ``T`` the reference rests at ``q1``.

    Returns:
        ``(r, reaches_goal)``: ``r`` of shape ``(h+1, n)`` and whether ``r^h = q1``.
    """
    if not np.isfinite(ts) or ts <= 0:
        raise ProblemError(f"ts must be a positive number of seconds, got {ts!r}")
    if min_horizon < 2:
        raise ProblemError(f"min_horizon must be ≥ 2, got {min_horizon}")
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    if q0.shape != q1.shape or q0.ndim != 1:
        raise ProblemError(f"q0 and q1 must be joint vectors of equal shape, got {q0.shape} and {q1.shape}")
    steps = math.ceil(duration / ts - 1e-9) if duration > 0 else 0
    h = max(min_horizon, steps)
    if max_horizon is not None:
        h = min(h, max(int(max_horizon), min_horizon))
    s = np.ones(h + 1) if duration <= 0 else np.minimum(1.0, np.arange(h + 1) * ts / duration)
    r = q0[None] + s[:, None] * (q1 - q0)[None]
    return r, bool(s[-1] >= 1.0)


def ending_pose(robot: RobotModel, goal_position: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
    """IK pose with the tool tip at ``goal_position`` and the tool axis down (best effort)."""
    goal = np.asarray(goal_position, dtype=float)
    if goal.shape != (3,) or not np.isfinite(goal).all():
        raise ProblemError(f"goal_position must be a finite (3,) point in metres, got {goal}")
    return solve_ik(robot, goal, q_seed, frame=TOOL_FRAME, axis=TOOL_AXIS, raise_on_failure=False)


def pick_place_reference(robot: RobotModel, q: np.ndarray, phase: int, goal_position: np.ndarray,
                         ts: float = 0.1, speed: float = 0.25, max_horizon: int = 30,
                         q_seed: np.ndarray | None = None) -> PhaseReference:
    """The reference of the current pick-and-place phase (Section VII-B).

    Args:
        robot: robot model.
        q: current joint positions (``r^0``) [rad]; clipped into the joint limits.
        phase: current task phase (1–8).
        goal_position: tool-tip goal of the phase [m] (``PickPlace.phase_goal``).
        ts: sampling time ``t_s`` [s].
        speed: constant end-point speed for the duration estimate [m/s].
        max_horizon: largest ``h``.
        q_seed: IK initial guess (e.g. the previous ending pose); default ``q``.

    Returns:
        :class:`PhaseReference`.
    """
    from rsis_gym.tasks.pick_place import SUCTION, Phase

    try:
        phase = Phase(int(phase))
    except ValueError:
        raise ProblemError(f"phase must be a pick-and-place phase in 1…8, got {phase!r}") from None
    q = np.asarray(q, dtype=float)
    if q.shape != (robot.nq,) or not np.isfinite(q).all():
        raise ProblemError(f"q must be a finite ({robot.nq},) joint vector, got shape {q.shape}")
    q0 = np.clip(q, robot.limits.lower, robot.limits.upper)
    q_goal = ending_pose(robot, goal_position, q0 if q_seed is None else q_seed)
    distance = float(np.linalg.norm(np.asarray(goal_position) - robot.frame_position(q0, TOOL_FRAME)))
    duration = motion_duration(robot, q0, q_goal, distance, speed)
    r, reaches = linear_reference(q0, q_goal, duration, ts, max_horizon=max_horizon)
    return PhaseReference(
        phase=int(phase), trajectory=r, ts=float(ts), goal_position=np.asarray(goal_position, dtype=float).copy(),
        goal_q=q_goal, duration=duration, reaches_goal=reaches, suction=bool(SUCTION[phase]),
    )
