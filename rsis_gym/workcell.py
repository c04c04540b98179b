"""The static workcell: the table, fixtures and pedestal a controller knows are there (docs/design.md).

Static workcell geoms are named under one prefix of their own, ``cell/`` (``cell/table``, …), so a
controller can read its cell from the scene's MJCF once, the way a real controller is configured
with its cell layout. Only what stays put belongs there: a geom whose body (or an ancestor body)
has a joint or is a mocap body is refused, since a moving obstacle is not part of the cell.

Each geom becomes an oriented box (centre, rotation box frame → world, half sizes). Only MuJoCo
``box`` geoms are accepted; a plane (no thickness) or a curved shape raises instead of being
approximated silently.

This module imports MuJoCo only inside :meth:`Workcell.from_model`, so controllers can use
:class:`Workcell` without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rsis_gym.checks import finite_array

if TYPE_CHECKING:
    import mujoco

#: Name prefix of the static workcell geoms.
CELL_PREFIX = "cell/"


@dataclass(frozen=True, eq=False)
class Workcell:
    """Static obstacles of the robot's cell as oriented boxes (world frame).

    Attributes:
        names: geom names, e.g. ``("cell/table",)``.
        centre: ``(n, 3)`` box centres [m].
        rotation: ``(n, 3, 3)`` rotation of each box frame into the world frame (columns: the
            box axes in world coordinates).
        half_size: ``(n, 3)`` half extents along the box axes [m], each > 0.

    The arrays are read-only copies. Two workcells are equal when names and arrays are equal.
    """

    names: tuple[str, ...]
    centre: np.ndarray
    rotation: np.ndarray
    half_size: np.ndarray

    def __post_init__(self):
        names = tuple(self.names)
        if not all(isinstance(n, str) for n in names):
            raise ValueError(f"Workcell.names must be strings, got {names!r}")
        n = len(names)
        for field_name, shape in (("centre", (n, 3)), ("rotation", (n, 3, 3)), ("half_size", (n, 3))):
            a = np.array(finite_array(getattr(self, field_name), shape, f"Workcell.{field_name}"))  # a copy
            a.setflags(write=False)
            object.__setattr__(self, field_name, a)
        object.__setattr__(self, "names", names)
        if np.any(self.half_size <= 0):
            raise ValueError(f"Workcell.half_size must be > 0, got {self.half_size}")

    def __len__(self) -> int:
        return len(self.names)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Workcell):
            return NotImplemented
        return (self.names == other.names and np.array_equal(self.centre, other.centre)
                and np.array_equal(self.rotation, other.rotation)
                and np.array_equal(self.half_size, other.half_size))

    def __hash__(self) -> int:
        return hash((self.names, self.centre.tobytes(), self.rotation.tobytes(), self.half_size.tobytes()))

    @classmethod
    def empty(cls) -> Workcell:
        """A cell without static obstacles."""
        return cls((), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)))

    @classmethod
    def from_model(cls, model: mujoco.MjModel, prefix: str = CELL_PREFIX) -> Workcell:
        """Every geom of ``model`` whose name starts with ``prefix``, at its pose in ``model``'s qpos0.

        Raises:
            ValueError: a prefixed geom is not a box, or it moves (its body or an ancestor body
                has a joint or is a mocap body).
        """
        import mujoco

        if not prefix:
            raise ValueError("Workcell prefix must be a non-empty string such as 'cell/'")
        geoms = [i for i in range(model.ngeom) if model.geom(i).name.startswith(prefix)]
        if not geoms:
            return cls.empty()
        for g in geoms:
            name = model.geom(g).name
            kind = int(model.geom_type[g])
            if kind != mujoco.mjtGeom.mjGEOM_BOX:
                raise ValueError(
                    f"workcell geom {name!r} has type {mujoco.mjtGeom(kind).name.removeprefix('mjGEOM_').lower()}; "
                    f"only box geoms are supported under the {prefix!r} prefix (give a plane a thickness as a box)"
                )
            _check_static(model, g, name)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        return cls(
            names=tuple(model.geom(g).name for g in geoms),
            centre=data.geom_xpos[geoms],
            rotation=data.geom_xmat[geoms].reshape(-1, 3, 3),
            half_size=model.geom_size[geoms],
        )


def _check_static(model: mujoco.MjModel, geom: int, name: str) -> None:
    """Raise unless the geom's body and all its ancestors have no joint and are not mocap bodies."""
    own = body = int(model.geom_bodyid[geom])
    while body > 0:
        label = f"{'its body' if body == own else 'its ancestor body'} {model.body(body).name or body!r}"
        why = "has a joint" if model.body_jntnum[body] > 0 else ""
        if model.body_mocapid[body] >= 0:
            why = "is a mocap body"
        if why:
            raise ValueError(
                f"workcell geom {name!r} is not static: {label} {why}; only fixed geoms belong to the workcell"
            )
        body = int(model.body_parentid[body])
