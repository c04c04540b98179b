"""Finite observation bounds, derived from what each observation entry holds.

=====================  ========================================================================
entry                  bound
=====================  ========================================================================
θ                      the joint range widened by the soft limit's overshoot m (below)
θ̇                      the larger of the velocity limit and the speed the range allows under ū
robot points           a box around the arm's root joint holding every point the links can reach
(tool tip, capsules)   (chain of joint offsets, :func:`reach_box`)
hand positions         the human bounds' workspace box (the world projects the hands into it)
hand velocities        ±max_speed per axis (the world clips ‖ṗ‖ to max_speed)
task part              per task, from the boxes above (``Task.observation_bounds``)
=====================  ========================================================================

Why the joint bounds hold without a shield (the sim enforces neither Γ's velocity limit nor a
hard joint range): under |θ̈| ≤ ū a joint that travels a distance s from rest reaches at most
√(2ūs), and it cannot travel more than its range Δθ widened by the overshoot m on both sides.
MuJoCo's soft joint limit (solref time constant τ, critically damped) lets a joint arriving at
speed v overshoot by about τv/e; m = τ·√(2ūΔθ) covers that at the speed the range allows.
This is an estimate, not a proof, and a push breaks it: a hand (kinematic, not stopped by the
arm) pressing a link can drive a joint past its widened range. The envs clip their observations
to the bounds; on steps where no hand touches the arm the true state needs no clipping in the
random rollouts of ``tests/test_spaces.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from rsis_gym.robot import RobotModel, RobotModelError

if TYPE_CHECKING:  # rsis_gym.world imports nothing from here; the type is all this module needs
    from rsis_gym.world import World


class Interval(NamedTuple):
    """Element-wise bounds ``low ≤ x ≤ high`` of a vector."""

    low: np.ndarray
    high: np.ndarray

    def union(self, *others: Interval) -> Interval:
        """The smallest interval holding this one and ``others``."""
        return Interval(np.minimum.reduce([self.low, *(o.low for o in others)]),
                        np.maximum.reduce([self.high, *(o.high for o in others)]))

    def minus(self, other: Interval) -> Interval:
        """Bounds of ``x − y`` for ``x`` in this interval and ``y`` in ``other``."""
        return Interval(self.low - other.high, self.high - other.low)

    def shift(self, low: np.ndarray | float, high: np.ndarray | float | None = None) -> Interval:
        """Bounds of ``x + o`` for ``o`` in ``[low, high]`` (``high`` defaults to ``low``)."""
        return Interval(self.low + low, self.high + (low if high is None else high))

    def pad(self, margin: float) -> Interval:
        """Widened by ``margin`` on both sides."""
        return Interval(self.low - margin, self.high + margin)

    def norm_bound(self) -> float:
        """An upper bound of ‖x‖ over the interval."""
        return float(np.linalg.norm(np.maximum(np.abs(self.low), np.abs(self.high))))

    @staticmethod
    def concatenate(parts: list[Interval]) -> Interval:
        """Bounds of the concatenated vector."""
        return Interval(np.concatenate([p.low for p in parts]), np.concatenate([p.high for p in parts]))


def interval(low, high) -> Interval:
    """An :class:`Interval` of float arrays (scalars broadcast against each other)."""
    lo, hi = np.broadcast_arrays(np.asarray(low, dtype=float), np.asarray(high, dtype=float))
    return Interval(lo.copy(), hi.copy())


@dataclass(frozen=True)
class ObservationBounds:
    """The bounds the observation parts are built from (module doc).

    Attributes:
        q: joint positions [rad].
        dq: joint velocities [rad/s].
        reach: any point on the robot's links (tool tip, capsule end points) [m].
        hand_position: one hand's position [m].
        hand_velocity: one hand's velocity [m/s].
    """

    q: Interval
    dq: Interval
    reach: Interval
    hand_position: Interval
    hand_velocity: Interval


def joint_bounds(robot: RobotModel, limit_timeconst: np.ndarray) -> tuple[Interval, Interval]:
    """Bounds of θ and θ̇ (module doc); ``limit_timeconst`` is the soft joint limits' τ [s].

    Joints without a finite range get infinite bounds.

    Raises:
        RobotModelError: a time constant is not a positive number (MuJoCo's direct
            stiffness/damping form of ``solref`` is not supported here).
    """
    lim = robot.limits
    tau = np.asarray(limit_timeconst, dtype=float)
    if tau.shape != (robot.nq,) or not np.all(tau > 0):
        raise RobotModelError(
            f"{robot.name}: joint-limit solref time constants must be {robot.nq} positive numbers [s], got {tau}"
        )
    span = lim.upper - lim.lower
    with np.errstate(invalid="ignore", over="ignore"):
        margin = tau * np.sqrt(2.0 * lim.acceleration * span)
        speed = np.maximum(lim.velocity, np.sqrt(2.0 * lim.acceleration * (span + 2.0 * margin)))
    finite = np.isfinite(span)
    margin = np.where(finite, margin, np.inf)
    speed = np.where(finite, speed, np.inf)
    return interval(lim.lower - margin, lim.upper + margin), interval(-speed, speed)


def reach_box(robot: RobotModel) -> Interval:
    """A world-frame box holding every point of the robot's links: frames and capsule end points.

    A point fixed to joint j is within Σ‖offset‖ (the joint placements along its chain, plus the
    strokes of prismatic joints, plus its own offset) of the chain's root joint, whatever θ.
    Points fixed to the world (a base capsule) are taken as they are.
    """
    model = robot.pin_model
    lim = robot.limits
    chain = np.zeros(model.njoints)  # bound of |origin of joint j − origin of its root joint|
    stroke = np.zeros(model.njoints)
    root = np.arange(model.njoints)
    for j in range(1, model.njoints):
        if model.joints[j].shortname().startswith("JointModelP"):  # prismatic: the stroke moves the child
            i = model.joints[j].idx_q
            stroke[j] = max(abs(lim.lower[i]), abs(lim.upper[i]))
        parent = model.parents[j]
        if parent > 0:
            chain[j] = chain[parent] + stroke[parent] + np.linalg.norm(model.jointPlacements[j].translation)
            root[j] = root[parent]
    points = [(f.parentJoint, f.placement.translation) for f in model.frames]
    points += [(j, p) for j, a, b in zip(robot.capsule_joints, *robot.capsule_local) for p in (a, b)]
    boxes = []
    for j, local in points:
        if j == 0:  # fixed to the world
            boxes.append(interval(local, local))
        else:
            centre = model.jointPlacements[int(root[j])].translation
            r = chain[j] + stroke[j] + float(np.linalg.norm(local))
            boxes.append(interval(centre - r, centre + r))
    return boxes[0].union(*boxes[1:])


def observation_bounds(world: World) -> ObservationBounds:
    """The ingredient bounds of ``world``'s observations (module doc)."""
    m = world.model
    tau = m.jnt_solref[[m.joint(name).id for name in world.robot.joint_names], 0]
    q, dq = joint_bounds(world.robot, tau)
    b = world.bounds
    return ObservationBounds(
        q=q,
        dq=dq,
        reach=reach_box(world.robot),
        hand_position=interval(b.workspace_low, b.workspace_high),
        hand_velocity=interval(np.full(3, -b.max_speed), np.full(3, b.max_speed)),
    )
