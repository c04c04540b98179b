"""The constraint-source protocol and the per-step context every source reads."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from rsis_gym.state import ControllerView

if TYPE_CHECKING:  # pragma: no cover
    from shields.core import SafeSetAlgorithm


class SourceRows(NamedTuple):
    """Rows ``G u ≤ h`` of one source at one step.

    Attributes:
        G: ``(m, nv)``.
        h: ``(m,)``.
        phi: the largest safety index the source evaluated [m²] (``−inf`` if none).
        distance: the smallest surface distance it evaluated [m] (``inf`` if none).
    """

    G: np.ndarray
    h: np.ndarray
    phi: float = -np.inf
    distance: float = np.inf


@dataclass
class Step:
    """What a source may read at one control step (built once by the shield, shared by the sources).

    Attributes:
        shield: the shield (its robot, parameters and compiled robot model).
        view: the controller's view.
        q, dq: joint state [rad], [rad/s].
        dt: control period ``t_s`` [s].
        u_ref: reference input [rad/s²].
        lo, hi: the joint-limit interval Γ ∩ Ω of ``u``.
        u_lin: the clipped reference, the rows' linearisation input.
        robot_args: capsules and Jacobians at ``(q, dq)`` (``SafeSetAlgorithm._robot_args``).
        sweep: how far any capsule point can move within one period [m].
        velocity_set: a predictor's velocity balls of the obstacle hands (centres, radii;
            radii ``inf`` without a predictor).
        hands: the obstacle parts' validated positions, velocities, radii (uncertainty added),
            speed and acceleration bounds, the arguments of the hands' kernels.
        others: the same for the other hands (``view.others``), or ``None``.
    """

    shield: SafeSetAlgorithm
    view: ControllerView
    q: np.ndarray
    dq: np.ndarray
    dt: float
    u_ref: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    u_lin: np.ndarray
    robot_args: tuple
    sweep: float
    velocity_set: tuple[np.ndarray, np.ndarray]
    hands: tuple[np.ndarray, ...]
    others: tuple[np.ndarray, ...] | None


class ConstraintSource(Protocol):
    """A source of rows of ``U_S`` (module :mod:`shields.sources`)."""

    name: str

    def bind(self, shield: SafeSetAlgorithm) -> None:
        """Called once by the shield: precompute what depends on the robot and parameters only."""

    def max_rows(self) -> int:
        """Most rows :meth:`rows` returns (after :meth:`bind`)."""

    def rows(self, step: Step) -> SourceRows | None:
        """The rows of this step, or ``None``."""
