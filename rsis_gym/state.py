"""Value objects shared by the world, the shields and the planners.

These are what a real robot controller receives: its own joint state and an estimate of the
humans (from :mod:`rsis_gym.perception`), plus the assumptions it may make about human motion.
Nothing here refers to MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # rsis_gym.workcell is MuJoCo-free too, but the view only needs the type
    from rsis_gym.workcell import Workcell


@dataclass(frozen=True)
class HumanBounds:
    """Assumptions on human motion that make safety possible (paper Sections II, IV-D).

    Attributes:
        max_speed: bound on each hand's speed ‖ṗ‖ in [m/s] (default 1.6 m/s, ISO/TS 15066's
            hand speed).
        max_acceleration: bound on each hand's acceleration ‖p̈‖ in [m/s²].
        keep_out_radius: hands never come closer than this to the robot base axis in [m]
            (horizontal distance from the base's vertical axis).
        keep_out_height: the keep-out cylinder extends from the floor to this height in [m];
            ``inf`` makes it an infinite cylinder.
        workspace_low, workspace_high: axis-aligned box the hands stay in, in [m].
    """

    max_speed: float = 1.6
    max_acceleration: float = 6.0
    keep_out_radius: float = 0.3
    keep_out_height: float = float("inf")
    workspace_low: tuple[float, float, float] = (-1.5, -1.5, 0.0)
    workspace_high: tuple[float, float, float] = (1.5, 1.5, 1.6)

    def __post_init__(self):
        for name in ("max_speed", "max_acceleration", "keep_out_radius"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"HumanBounds.{name} must be a positive finite number, got {value!r}")
        if np.any(np.asarray(self.workspace_low) >= np.asarray(self.workspace_high)):
            raise ValueError(
                f"HumanBounds workspace_low {self.workspace_low} must be below workspace_high {self.workspace_high}"
            )


@dataclass(frozen=True)
class HumanEstimate:
    """The robot's estimate of the human parts it must avoid (spheres).

    Attributes:
        names: part names, e.g. ``("human/left_hand", "human/right_hand")``.
        position: ``(n_parts, 3)`` centres in [m], world frame.
        velocity: ``(n_parts, 3)`` in [m/s].
        radius: ``(n_parts,)`` in [m].
        uncertainty: extra radius [m] around each position that the estimate may be off by
            (perception noise, delay); 0 for exact perception. Shields add it to the radius.
    """

    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    radius: np.ndarray
    uncertainty: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class Payload:
    """A carried object wrapped in a capsule fixed to a robot joint (paper Section VII-B).

    Attributes:
        joint: Pinocchio joint index the capsule is fixed to (the last joint for a gripper).
        a, b: capsule axis end points in that joint's frame [m].
        radius: capsule radius [m].
    """

    joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float


@dataclass(frozen=True)
class ControllerView:
    """Everything a controller (shield, planner) may read at one control step.

    Attributes:
        q, dq: robot joint positions [rad] and velocities [rad/s].
        human: the perceived human parts.
        bounds: the human-motion assumptions.
        control_dt: the sampling period t_s in [s] over which the action is held.
        payload: the carried object, or ``None``.
        time: simulation time in [s].
        workcell: the static obstacles of the cell (table, fixtures), or ``None`` if unknown;
            a real controller knows its cell layout.
        others: perceived human parts that are *not* obstacles of the task (e.g. the hand
            receiving the workpiece), or ``None`` when every part is in ``human``. Controllers
            must not push the robot away from them; the tool may approach them.
    """

    q: np.ndarray
    dq: np.ndarray
    human: HumanEstimate
    bounds: HumanBounds
    control_dt: float
    payload: Payload | None = None
    time: float = 0.0
    workcell: Workcell | None = None
    others: HumanEstimate | None = None
