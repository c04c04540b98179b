"""The Safe Set Algorithm as a pure function of the controller's view (no Gymnasium).

``SafeSetAlgorithm.filter(view, u_ref)`` evaluates the safety index of every moving robot
capsule part a hand can reach (:mod:`shields.keep_out`) against every perceived obstacle hand
(:mod:`shields.safety_index`), builds the sampled set of safe control (:mod:`shields.safe_set`)
and the joint-limit interval
(:mod:`shields.joint_limits`), and projects ``u_ref`` onto ``Ω ∩ U_S`` (eq. 14,
:mod:`shields.projection`) only if ``u_ref`` is not already safe.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView
from shields._jit import kernel
from shields.config import ShieldParams, default_params
from shields.exceptions import ShieldInputError
from shields.joint_limits import joint_limit_interval
from shields.keep_out import clip_to_reachable
from shields.projection import SafeProjection
from shields.safe_set import Constraint, sampled_set_of_safe_control, set_of_safe_control
from shields.safety_index import SafetyIndex, safety_index


@dataclass(frozen=True)
class ShieldDiagnostics:
    """What the shield did at one control step.

    Attributes:
        active: ``u_ref`` was unsafe and had to be modified.
        phi: maximum safety index over all pairs [m²] (``-inf`` without human parts).
        min_distance: minimum surface distance of the guarded pairs (uncertainty included) [m].
        correction: ``‖u − u_ref‖`` [rad/s²].
        status: ``"inactive"``, ``"solved"`` or ``"fallback"``.
        time: wall time of ``filter`` [s].
        constraint: the ``Constraint(L, S)`` of the step (``None`` without human parts).
        build_time: part of ``time`` spent building ``Ω ∩ U_S`` (input checks, kinematics, safety
            indices, rows, joint-limit interval) [s].
        solve_time: part of ``time`` spent checking ``u_ref`` and projecting (eq. 14) [s].
    """

    active: bool
    phi: float
    min_distance: float
    correction: float
    status: str
    time: float
    constraint: Constraint | None = None
    build_time: float = 0.0
    solve_time: float = 0.0


class SafeSetAlgorithm:
    """SSA shield for one robot (paper Section IV).

    Args:
        robot: the controller-side robot model.
        d_min: required distance [m]. Other keyword arguments are :class:`ShieldParams`
            fields (``D``, ``D_offset``, ``k_phi``, ``eta``, ``Q``, ``max_parts``); missing ones
            take the robot's defaults.

    Example:
        >>> shield = SafeSetAlgorithm(RobotModel.load("planar2link"), d_min=0.1)
        >>> u, diag = shield.filter(view, u_ref)  # doctest: +SKIP
    """

    def __init__(self, robot: RobotModel, d_min: float = 0.1, **params):
        self.robot = robot
        self.params: ShieldParams = default_params(robot.name, d_min=d_min, **params)
        self._D = float(self.params.D)  # type: ignore[arg-type]  # resolved: never None
        moving = [i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules]
        self._capsules = np.array(moving, dtype=int)
        self._capsules_payload = np.array(moving + [robot.n_capsules], dtype=int)
        max_rows = (len(moving) + 1) * int(self.params.max_parts)
        self._projection = SafeProjection(robot.nq, max_rows, self.params.Q)
        self._no_rows, self._no_bound = np.zeros((0, robot.nq)), np.zeros(0)

    #: Extra clearance [m] when clipping capsules to the part hands can reach
    #: (:mod:`shields.keep_out`); covers the robot's motion within one control period.
    keep_out_margin = 0.05

    def _index(self, view: ControllerView, q: np.ndarray, dq: np.ndarray) -> SafetyIndex | None:
        """Safety indices of the pairs hands can reach (:mod:`shields.keep_out`), or ``None``."""
        human = view.human
        if not (np.isfinite(human.position).all() and np.isfinite(human.velocity).all()):
            raise ShieldInputError("the human estimate contains NaN or inf positions/velocities")
        kin = self.robot.kinematics(q, dq, view.payload)
        caps = self._capsules if view.payload is None else self._capsules_payload
        p, b = self.params, view.bounds
        sigma = human.uncertainty if len(human.uncertainty) == len(human.radius) else 0.0
        a_seg, b_seg, reachable = clip_to_reachable(
            kin.capsules.a[caps], kin.capsules.b[caps], kin.capsules.radius[caps], b.keep_out_radius,
            b.keep_out_height, p.d_min + float(np.max(human.radius + sigma)) + self.keep_out_margin,
        )
        if not reachable.any():
            return None
        if not reachable.all():
            caps, a_seg, b_seg = caps[reachable], a_seg[reachable], b_seg[reachable]
        return safety_index(kin, caps, human, self._D, p.k_phi, (a_seg, b_seg))

    def filter(
        self, view: ControllerView, u_ref: np.ndarray, velocity_set: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, ShieldDiagnostics]:
        """Safe joint acceleration closest to ``u_ref`` (eq. 14) and diagnostics.

        Args:
            view: the controller's view (robot state, perceived humans, bounds, period).
            u_ref: reference joint acceleration [rad/s²], ``(nq,)``.
            velocity_set: optional uncertainty set ``Γ̇_H`` of the parts' velocities at the next
                sample from a predictor, as balls: centres ``(n_parts, 3)`` [m/s] and radii
                ``(n_parts,)`` [m/s] (e.g. ``planners.prediction.HumanPredictor.velocity_set()``).
                It caps the worst-case approach speed within the bounds
                (:mod:`shields.safe_set`); sampled discretisation only.

        Raises:
            ShieldInputError: ``u_ref``, the state or ``velocity_set`` has the wrong shape or is
                not finite, or ``velocity_set`` is given with ``discretization="paper"``.
        """
        t0 = time.perf_counter()
        nq = self.robot.nq
        u_ref = _check_vector("u_ref", u_ref, nq)
        q = _check_vector("view.q", view.q, nq)
        dq = _check_vector("view.dq", view.dq, nq)
        dt = float(view.control_dt)
        if not np.isfinite(dt) or dt <= 0:
            raise ShieldInputError(f"view.control_dt must be a positive number, got {view.control_dt!r}")
        limits = self.robot.limits
        lo, hi = joint_limit_interval(q, dq, limits, dt)
        n_parts = len(view.human.radius)
        if n_parts > self.params.max_parts:
            raise ShieldInputError(
                f"the shield was built for at most max_parts={self.params.max_parts} human parts, got {n_parts}"
            )
        constraint, phi_max, d_min_seen = None, -np.inf, np.inf
        index = self._index(view, q, dq) if n_parts else None
        if index is None:  # no human part, or none can reach the robot: Ω ∩ Γ only
            G, h = self._no_rows, self._no_bound
        else:
            p = self.params
            phi_max, d_min_seen = float(index.phi.max()), float(index.d.min())
            if p.discretization == "sampled":
                cap = None if velocity_set is None else _approach_cap(index, velocity_set, n_parts)
                constraint = sampled_set_of_safe_control(
                    index, p.k_phi, p.eta, view.bounds.max_acceleration, dt, self._D, np.clip(u_ref, lo, hi),
                    view.bounds.max_speed, cap,
                )
            elif velocity_set is not None:
                raise ShieldInputError("velocity_set needs discretization='sampled'")
            else:  # the paper's continuous-time U_S at the sample, switch (13b) included
                constraint = set_of_safe_control(index, p.k_phi, p.eta, view.bounds.max_acceleration)
            G, h = constraint
        t1 = time.perf_counter()
        if _inside(u_ref, G, h, lo, hi, 1e-9):
            u, status = u_ref.copy(), "inactive"
        else:
            brake = np.clip(-dq / dt, -limits.acceleration, limits.acceleration)
            u, status, _ = self._projection.solve(u_ref, G, h, lo, hi, brake)
        t2 = time.perf_counter()
        return u, ShieldDiagnostics(
            active=status != "inactive",
            phi=phi_max,
            min_distance=d_min_seen,
            correction=float(np.sqrt(np.dot(u - u_ref, u - u_ref))),
            status=status,
            time=t2 - t0,
            constraint=constraint,
            build_time=t1 - t0,
            solve_time=t2 - t1,
        )


def _approach_cap(index: SafetyIndex, velocity_set, n_parts: int) -> np.ndarray:
    """``w_cap = nᵀv̂ + r`` per pair: the fastest approach the velocity balls allow at the next sample."""
    try:
        centre = np.asarray(velocity_set[0], dtype=float)
        radius = np.asarray(velocity_set[1], dtype=float)
    except (TypeError, ValueError, IndexError) as err:
        raise ShieldInputError("velocity_set must be (centres (n_parts, 3), radii (n_parts,))") from err
    if centre.shape != (n_parts, 3) or radius.shape != (n_parts,):
        raise ShieldInputError(
            f"velocity_set must be centres ({n_parts}, 3) and radii ({n_parts},), got {centre.shape} and {radius.shape}"
        )
    if not np.isfinite(centre).all() or np.isnan(radius).any() or (radius < 0).any():
        raise ShieldInputError("velocity_set centres must be finite and radii ≥ 0 (inf allowed)")
    return (index.normal * centre[index.part]).sum(axis=1) + radius[index.part]


@kernel
def _inside(u, G, h, lo, hi, tol):  # pragma: no cover - compiled
    """``u ∈ {G u ≤ h} ∩ [lo, hi]`` within ``tol``."""
    for j in range(u.shape[0]):
        if u[j] < lo[j] - tol or u[j] > hi[j] + tol:
            return False
    for i in range(G.shape[0]):
        acc = 0.0
        for j in range(G.shape[1]):
            acc += G[i, j] * u[j]
        if acc > h[i] + tol:
            return False
    return True


def _check_vector(name: str, x, n: int) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise ShieldInputError(f"{name} must be a numeric array of shape ({n},), got {type(x).__name__}") from err
    if arr.shape != (n,):
        raise ShieldInputError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ShieldInputError(f"{name} must be finite, got {arr}")
    return arr
