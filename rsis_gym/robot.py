"""Controller-side robot model: Pinocchio kinematics built from the robot's MJCF.

This is what a real robot controller knows about itself: the kinematic tree, the capsules that
wrap its links (the paper's Fig. 9a), the control bound Ω (|u| ≤ ū, u = θ̈) and the state
constraint Γ (joint position and velocity limits), all read from the *same* MJCF file MuJoCo
simulates. Nothing here touches MuJoCo state.

Kinematic quantities follow Section IV-D of the paper: for a point ``c`` fixed on a link,
``ċ = J_c θ̇`` and ``c̈ = J_c u + H_c`` with ``H_c = J̇_c θ̇``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np
import pinocchio as pin

from rsis_gym.state import Payload

ASSETS = Path(__file__).resolve().parent / "assets"

#: Robots shipped with rsis-gym: name → MJCF file under ``rsis_gym/assets``.
ROBOTS = {"planar2link": "planar2link.xml", "lrmate200id7l": "lrmate200id7l.xml"}


class RobotModelError(ValueError):
    """A robot MJCF that rsis-gym cannot use, or bad input to the robot model."""


@dataclass(frozen=True)
class JointLimits:
    """Γ and Ω of the paper (eq. 5b): ``lower ≤ θ ≤ upper``, ``|θ̇| ≤ velocity``, ``|u| ≤ acceleration``.

    Units: [rad], [rad/s], [rad/s²].
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class Capsules(NamedTuple):
    """World-frame capsules: axis segments ``[a, b]`` of shape ``(n_capsules, 3)`` and radii."""

    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray


# Cyclic index shifts for the cross product: (u × v) = u[1, 2, 0] v[2, 0, 1] − u[2, 0, 1] v[1, 2, 0].
_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])
# −[p]× (minus the cross-product matrix, −[p]× w = w × p) as a linear map of p:
# (p @ _NEG_SKEW).reshape(3, 3) = −[p]×.
_NEG_SKEW = -np.stack([np.cross(e, np.eye(3)).T for e in np.eye(3)]).reshape(3, 9)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``u × v`` for (…, 3) arrays, broadcast (``np.cross`` is ~10× slower on small arrays)."""
    return u.take(_NEXT, axis=-1) * v.take(_PREV, axis=-1) - u.take(_PREV, axis=-1) * v.take(_NEXT, axis=-1)


class _CapsuleTable(NamedTuple):
    """Capsules fixed to joints: what :class:`Kinematics` needs to place them in the world."""

    joints: tuple[int, ...]  # parent joint of each capsule
    local: np.ndarray  # (n_capsules, 4, 2): homogeneous end points [a b] in the joint frame
    radius: np.ndarray  # (n_capsules,)
    support: np.ndarray  # (n_capsules, nv): 1 where a dof moves the capsule


class Kinematics:
    """Kinematics of one robot state ``(θ, θ̇)``: capsules, point Jacobians and drifts.

    Built by :meth:`RobotModel.kinematics`; one Pinocchio call
    (``computeJointJacobiansTimeVariation``) fills the world-frame Jacobian ``J`` and its time
    derivative ``J̇`` of every joint and the joint placements, and everything below is array
    algebra on those (about 10 µs for the 6-DOF arm, see ``scripts/bench_distance.py``).

    Attributes:
        support: (n_capsules, nv) array, 1 where a dof moves the capsule (read-only).
        jacobians: (12, nv) Pinocchio's ``data.J`` stacked on ``data.dJ``: column ``j`` is joint
            ``j``'s unit twist in the world frame at the world origin (rows 0–2 linear, 3–5
            angular) and rows 6–11 its time derivative; mask with ``support`` per capsule.
    """

    def __init__(self, robot: RobotModel, q: np.ndarray, dq: np.ndarray, payload: Payload | None = None):
        self.robot = robot
        self.q = q
        self.dq = dq
        self.payload = payload
        data = robot._data
        pin.computeJointJacobiansTimeVariation(robot.pin_model, data, q, dq)
        # A copy, since robot._data is reused by the next call.
        self.jacobians = np.concatenate((data.J, data.dJ))
        table = robot._capsule_table(payload)
        self.support = table.support
        placements = data.oMi.tolist()
        # (n_capsules, 4, 4) joint placements @ (n_capsules, 4, 2) homogeneous end points.
        ends = np.array([placements[j].homogeneous for j in table.joints]) @ table.local
        self._capsule_a = ends[:, :3, 0]
        self._capsule_b = ends[:, :3, 1]
        self._radius = table.radius

    @cached_property
    def capsules(self) -> Capsules:
        """World-frame capsules of the robot's links (and the payload, last)."""
        return Capsules(self._capsule_a, self._capsule_b, self._radius)

    @cached_property
    def _twists(self) -> np.ndarray:
        """(n_capsules, 4, 3): per capsule ``J θ̇ = (v_O, ω)`` and ``J̇ θ̇ = (a_O, α)``, at the world origin.

        Only the dofs that move the capsule count (the support mask).
        """
        return ((self.support * self.dq) @ self.jacobians.T).reshape(-1, 4, 3)

    def point_jacobian(self, capsule: np.ndarray, point: np.ndarray) -> np.ndarray:
        """``J_c`` (…, 3, nv) of points ``point`` (…, 3, world) fixed on the links of ``capsule`` (…)."""
        # v_p = v_O + ω × p  ⇒  J_p = J_lin − [p]× J_ang, masked to the capsule's chain.
        point = np.asarray(point, dtype=float)
        neg_skew = (point @ _NEG_SKEW).reshape(-1, 3)  # rows of −[p]×, stacked
        jacobian = (neg_skew @ self.jacobians[3:6]).reshape(point.shape[:-1] + (3, -1)) + self.jacobians[:3]
        return jacobian * self.support[capsule][..., None, :]

    def point_drift(self, capsule: np.ndarray, point: np.ndarray) -> np.ndarray:
        """``H_c = J̇_c θ̇`` (…, 3): acceleration of the points when ``u = θ̈ = 0``."""
        twists = self._twists.take(capsule, axis=0)  # (..., 4, 3): v_O, ω, a_O, α
        # ṗ = v_O + ω × p and d/dt (v_O + ω × p) = a_O + α × p + ω × ṗ with (a_O, α) = J̇ θ̇.
        turn = _cross(twists[..., 1::2, :], np.asarray(point, dtype=float)[..., None, :])  # ω × p, α × p
        velocity = twists[..., 0, :] + turn[..., 0, :]
        return twists[..., 2, :] + turn[..., 1, :] + _cross(twists[..., 1, :], velocity)

    def point_velocity(self, capsule: np.ndarray, point: np.ndarray) -> np.ndarray:
        """``ċ = J_c θ̇`` (…, 3)."""
        twists = self._twists.take(capsule, axis=0)
        return twists[..., 0, :] + _cross(twists[..., 1, :], np.asarray(point, dtype=float))


class RobotModel:
    """A robot arm as the controller sees it, built by Pinocchio from an MJCF file.

    Every ``robot/...`` capsule geom of the MJCF becomes a controller capsule. The custom numerics
    ``rsis/velocity_limit``, ``rsis/acceleration_limit`` and ``rsis/neutral`` of the MJCF
    complete Γ, Ω and the neutral pose (Pinocchio's MJCF parser reads joint ranges only).

    Args:
        path: the robot's MJCF file.

    Example:
        >>> robot = RobotModel.load("planar2link")
        >>> kin = robot.kinematics(robot.neutral, np.zeros(robot.nq))
        >>> kin.capsules.b[-1].round(9)  # end point of link 2
        array([2., 0., 0.])
    """

    def __init__(self, path: str | Path):
        path = Path(path)
        if not path.is_file():
            raise RobotModelError(f"robot MJCF {str(path)!r} does not exist")
        self.path = path
        self.name = path.stem
        try:
            model, _constraints, collision, _visual = pin.buildModelsFromMJCF(str(path))
            mj = mujoco.MjModel.from_xml_path(str(path))
        except (RuntimeError, ValueError) as err:
            raise RobotModelError(f"{path.name}: not a valid robot MJCF ({err})") from err
        self.pin_model = model
        self._data = model.createData()
        self.nq = model.nq
        if model.nq != model.nv:
            raise RobotModelError(
                f"{path.name}: only revolute/prismatic arms are supported, expected nq == nv "
                f"(got nq={model.nq}, nv={model.nv})"
            )
        self.joint_names = tuple(model.names[1:])
        self.limits = JointLimits(
            lower=model.lowerPositionLimit.copy(),
            upper=model.upperPositionLimit.copy(),
            velocity=_numeric(mj, path, "rsis/velocity_limit", self.nq),
            acceleration=_numeric(mj, path, "rsis/acceleration_limit", self.nq),
        )
        self.neutral = _numeric(mj, path, "rsis/neutral", self.nq)
        names, joints, la, lb, radii = [], [], [], [], []
        for g in collision.geometryObjects:
            if not g.name.startswith("robot/") or type(g.geometry).__name__ != "Capsule":
                continue
            half = g.geometry.halfLength
            local = g.placement  # relative to the parent joint frame; capsule axis is local z
            names.append(g.name)
            joints.append(g.parentJoint)
            la.append(local.act(np.array([0.0, 0.0, -half])))
            lb.append(local.act(np.array([0.0, 0.0, half])))
            radii.append(g.geometry.radius)
        if not names:
            raise RobotModelError(f"{path.name}: no 'robot/...' capsule geoms found")
        self.capsule_names = tuple(names)
        self.capsule_radius = np.array(radii)
        #: Pinocchio joint index each capsule is fixed to (0 = the world).
        self.capsule_joints = tuple(int(j) for j in joints)
        self._capsule_joint = self.capsule_joints
        self._capsule_local_a = np.array(la)
        self._capsule_local_b = np.array(lb)
        # _support[k, i] = 1 if dof i moves capsule k (i is on the chain of its parent joint).
        joint_support = np.zeros((model.njoints, model.nv))
        for j in range(model.njoints):
            for anc in model.supports[j]:
                if anc > 0:
                    joint_support[j, model.idx_vs[anc]] = 1.0
        self._joint_support = joint_support
        support = joint_support[list(joints)]
        support.flags.writeable = False
        self._support = support
        local = np.stack([self._capsule_local_a, self._capsule_local_b], axis=-1)  # (k, 3, 2)
        local = np.concatenate([local, np.ones((len(names), 1, 2))], axis=1)  # homogeneous
        self._table = _CapsuleTable(self._capsule_joint, local, self.capsule_radius, support)
        self._payload_key: tuple | None = None
        self._payload_table = self._table
        #: Capsules that no joint moves (e.g. the base); a shield cannot steer them away.
        self.static_capsules = tuple(n for n, s in zip(names, support) if not s.any())

    @classmethod
    def load(cls, name: str) -> RobotModel:
        """Load a shipped robot by name (``"planar2link"``, ``"lrmate200id7l"``)."""
        if name not in ROBOTS:
            raise RobotModelError(f"unknown robot {name!r}; expected one of {sorted(ROBOTS)}")
        return cls(ASSETS / ROBOTS[name])

    @property
    def capsule_local(self) -> tuple[np.ndarray, np.ndarray]:
        """Capsule axis end points ``(a, b)`` in their joints' frames [m], each ``(n_capsules, 3)`` (copies)."""
        return self._capsule_local_a.copy(), self._capsule_local_b.copy()

    @property
    def n_capsules(self) -> int:
        """Number of controller capsules."""
        return len(self.capsule_names)

    def kinematics(self, q: np.ndarray, dq: np.ndarray, payload: Payload | None = None) -> Kinematics:
        """Kinematics at joint positions ``q`` [rad] and velocities ``dq`` [rad/s].

        A ``payload`` capsule, if given, is appended after the link capsules.
        """
        return Kinematics(self, self._check_joint_vector(q, "q"), self._check_joint_vector(dq, "dq"), payload)

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World position of a named frame (an MJCF site or body), e.g. ``"robot/tcp"``."""
        if not self.pin_model.existFrame(frame):
            names = [f.name for f in self.pin_model.frames]
            raise RobotModelError(f"unknown frame {frame!r}; expected one of {names}")
        fid = self.pin_model.getFrameId(frame)
        pin.framesForwardKinematics(self.pin_model, self._data, self._check_joint_vector(q, "q"))
        return self._data.oMf[fid].translation.copy()

    def _check_joint_vector(self, x: np.ndarray, name: str) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.nq,):
            raise RobotModelError(f"{self.name}: expected {name} of shape ({self.nq},), got shape {x.shape}")
        return x

    def _capsule_table(self, payload: Payload | None) -> _CapsuleTable:
        """The link capsules, plus the payload capsule last; the payload's table is cached."""
        if payload is None:
            return self._table
        try:
            key = (payload.joint, payload.radius, payload.a.tobytes(), payload.b.tobytes())
        except AttributeError:  # a, b given as sequences: validate every time
            key = None
        if key is not None and key == self._payload_key:
            return self._payload_table
        joint = payload.joint
        if (
            isinstance(joint, bool)
            or not isinstance(joint, (int, np.integer))
            or not 0 <= joint < self.pin_model.njoints
        ):
            raise RobotModelError(
                f"Payload.joint must be a Pinocchio joint index in [0, {self.pin_model.njoints - 1}], got {joint!r}"
            )
        a = np.asarray(payload.a, dtype=float)
        b = np.asarray(payload.b, dtype=float)
        if a.shape != (3,) or b.shape != (3,):
            raise RobotModelError(f"Payload.a and Payload.b must have shape (3,), got {a.shape} and {b.shape}")
        radius = float(payload.radius)
        if not np.isfinite(radius) or radius < 0:
            raise RobotModelError(f"Payload.radius must be a finite number >= 0, got {payload.radius!r}")
        base = self._table
        local = np.concatenate([base.local, np.vstack([np.stack([a, b], axis=-1), np.ones((1, 2))])[None]])
        support = np.vstack([base.support, self._joint_support[int(joint)]])
        support.flags.writeable = False
        table = _CapsuleTable((*base.joints, int(joint)), local, np.append(base.radius, radius), support)
        if key is not None:
            self._payload_key, self._payload_table = key, table
        return table


def _numeric(mj: mujoco.MjModel, path: Path, name: str, size: int) -> np.ndarray:
    idx = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if idx < 0:
        raise RobotModelError(f"{path.name}: robot MJCF lacks <numeric name={name!r}> with {size} values")
    adr, n = mj.numeric_adr[idx], mj.numeric_size[idx]
    if n != size:
        raise RobotModelError(f"{path.name}: <numeric name={name!r}> has {n} values, expected {size}")
    return mj.numeric_data[adr : adr + n].copy()
