"""Value objects shared by the world, the shields and the planners.

These are what a real robot controller receives: its own joint state and an estimate of the
humans (from :mod:`rsis_gym.perception`), plus the assumptions it may make about human motion.
Nothing here refers to MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real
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
        # Fail closed: every field is checked, bools and non-numbers are refused (True is not 1 m/s).
        for name in ("max_speed", "max_acceleration", "keep_out_radius"):
            value = _number(name, getattr(self, name))
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"HumanBounds.{name} must be a positive finite number, got {value!r}")
            object.__setattr__(self, name, value)
        height = _number("keep_out_height", self.keep_out_height)
        if math.isnan(height) or height <= 0:
            raise ValueError(f"HumanBounds.keep_out_height must be a number > 0 (inf allowed), got {height!r}")
        object.__setattr__(self, "keep_out_height", height)
        for name in ("workspace_low", "workspace_high"):
            object.__setattr__(self, name, _point(name, getattr(self, name)))
        if any(lo >= hi for lo, hi in zip(self.workspace_low, self.workspace_high)):
            raise ValueError(
                f"HumanBounds workspace_low {self.workspace_low} must be below workspace_high {self.workspace_high}"
            )


def _number(name: str, value) -> float:
    """``value`` as a float, or a ValueError naming ``HumanBounds.<name>`` (bools are refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        raise ValueError(f"HumanBounds.{name} must be a real number, got {value!r} ({type(value).__name__})")
    return float(value)


def _point(name: str, value) -> tuple[float, float, float]:
    """``value`` as 3 finite floats, or a ValueError naming ``HumanBounds.<name>``."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        raise ValueError(f"HumanBounds.{name} must be 3 finite numbers (x, y, z) in metres, got {value!r}")
    x, y, z = (_number(name, v) for v in value)
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise ValueError(f"HumanBounds.{name} must be 3 finite numbers (x, y, z) in metres, got {value!r}")
    return (x, y, z)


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
        max_speed, max_acceleration: ``(n_parts,)`` bounds [m/s, m/s²] on each part's true motion
            where they differ from the hands' (the articulated body's elbows and forearms,
            :mod:`rsis_gym.human_body`); empty: the view's :class:`HumanBounds` hold for every part.
        speed_bound: ``(n_parts,)`` [m/s], or empty. Where given, the parts obey the speed profile
            ``‖ṗ(t)‖ ≤ min(speed_bound + max_acceleration · t, max_speed)`` from now on, and
            ``max_acceleration`` is that profile's growth rate, not a bound on ``‖p̈‖`` (the body's
            arm parts, whose speed is bounded by a gain times their hand's). Empty: ``‖p̈‖ ≤
            max_acceleration`` and ``velocity`` is the parts' speed (the paper's hands).
    """

    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    radius: np.ndarray
    uncertainty: np.ndarray = field(default_factory=lambda: np.zeros(0))
    max_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    max_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(0))
    speed_bound: np.ndarray = field(default_factory=lambda: np.zeros(0))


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
        human: the perceived human parts the robot must avoid (the task's obstacles).
        bounds: the human-motion assumptions.
        control_dt: the sampling period t_s in [s] over which the action is held.
        payload: the carried object, or ``None``.
        time: simulation time in [s].
        workcell: the static obstacles of the cell (table, fixtures), or ``None`` if unknown;
            a real controller knows its cell layout.
        others: perceived human parts that are *not* obstacles of the task (e.g. the hand
            receiving the workpiece, and with the body the arm that holds it), or ``None`` when
            every part is in ``human``. Controllers must not push the robot away from them; the
            tool may approach them.
        receiving: ``(len(others.radius),)`` bool, the entries of ``others`` the tool may touch
            (the receiving hand, not the arm holding it), or ``None``: all of them.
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
    receiving: np.ndarray | None = None
