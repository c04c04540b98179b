"""The Safe Set Algorithm as a pure function of the controller's view (no Gymnasium).

``SafeSetAlgorithm.filter(view, u_ref)`` evaluates the safety index of every moving robot
capsule part a hand can reach (:mod:`shields.keep_out`) against every perceived obstacle hand
(:mod:`shields.safety_index`), builds the sampled set of safe control (:mod:`shields.safe_set`)
and the joint-limit interval
(:mod:`shields.joint_limits`), and projects ``u_ref`` onto ``Ω ∩ U_S`` (eq. 14,
:mod:`shields.projection`) only if ``u_ref`` is not already safe.

The shield runs every control step, where each Python-level call costs about a microsecond: the
build stage is therefore one compiled call (:func:`_sampled_constraint`) that chains the
modules' own kernels — keep-out clipping, the pair kernel of the safety index, the sampled rows
— without materialising the intermediate :class:`SafetyIndex` (``_index`` builds it for the
paper's discretisation and for inspection).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView
from shields._jit import kernel
from shields.config import ShieldParams, default_params
from shields.exceptions import ShieldInputError
from shields.joint_limits import joint_limit_interval
from shields.keep_out import _clip
from shields.projection import SafeProjection
from shields.safe_set import Constraint, _sampled_rows, set_of_safe_control
from shields.safety_index import SafetyIndex, _pair_kernel, pairs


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
        path: what produced ``u`` when active (:attr:`shields.projection.ProjectionResult.path`:
            ``"box projection"``, ``"osqp"``, ``"slack certificate"``, …); ``""`` when inactive.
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
    path: str = ""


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
        self._max_rows = (len(moving) + 1) * int(self.params.max_parts)
        if self.params.lookahead:  # a second row per pair, at the predicted next state
            self._max_rows *= 2
        self.reset()  # the OSQP workspaces
        self._no_rows, self._no_bound = np.zeros((0, robot.nq)), np.zeros(0)
        parts = int(self.params.max_parts)
        self._no_set = (np.zeros((parts, 3)), np.full(parts, np.inf))  # no velocity set: no cap
        self._scalars_key: tuple | None = None
        self._scalars_value = np.zeros(9)

    def reset(self) -> None:
        """Fresh OSQP workspaces: nothing from earlier calls (OSQP's adapted step size ρ) carries over.

        Within an episode the workspaces are reused; a caller whose runs must not depend on
        what was filtered before (an episode that depends only on its seed) resets between them.
        """
        self._projection = SafeProjection(self.robot.nq, self._max_rows, self.params.Q)

    #: Extra clearance [m] when clipping capsules to the part hands can reach
    #: (:mod:`shields.keep_out`); covers the robot's motion within one control period.
    keep_out_margin = 0.05

    def _guarded(self, view: ControllerView, q: np.ndarray, dq: np.ndarray) -> tuple[Any, ...]:
        """Arguments of :func:`_guarded_pairs` for this view: kinematics, guarded capsules, human parts, scalars."""
        human = view.human
        position = np.asarray(human.position, dtype=float)
        velocity = np.asarray(human.velocity, dtype=float)
        if not (_finite(position) and _finite(velocity)):
            raise ShieldInputError("the human estimate contains NaN or inf positions/velocities")
        radius = human.radius + human.uncertainty if len(human.uncertainty) == len(human.radius) else human.radius
        return self._robot_args(view, q, dq) + (
            self._capsules if view.payload is None else self._capsules_payload,
            position, velocity, np.asarray(radius, dtype=float), self._scalars(view))

    def _robot_args(self, view: ControllerView, q: np.ndarray, dq: np.ndarray) -> tuple[Any, ...]:
        """The robot's part of :meth:`_guarded` (capsules and Jacobians at ``(q, dq)``): its first 6 entries."""
        kin = self.robot.kinematics(q, dq, view.payload)
        caps = kin.capsules
        return caps.a, caps.b, caps.radius, kin.support, kin.jacobians, kin.dq

    def _scalars(self, view: ControllerView) -> np.ndarray:
        """``[R, H, d_min + margin, D, k_φ, η_R, a_max, v_max, t_s]`` for the kernels (cached per bounds and period)."""
        key = self._scalars_key
        if key is None or view.bounds is not key[0] or view.control_dt != key[1]:
            p, b = self.params, view.bounds
            self._scalars_value = np.array([
                b.keep_out_radius, b.keep_out_height, p.d_min + self.keep_out_margin, self._D, p.k_phi, p.eta,
                b.max_acceleration, b.max_speed, view.control_dt,
            ], dtype=float)
            self._scalars_key = (view.bounds, view.control_dt)
        return self._scalars_value

    def _index(self, view: ControllerView, q: np.ndarray, dq: np.ndarray) -> SafetyIndex | None:
        """Safety indices of the pairs hands can reach (:mod:`shields.keep_out`), or ``None``."""
        args = self._guarded(view, q, dq)
        guarded, phi, d, d_dot, rho, normal, v_rel, approach, n_jac, n_drift = _guarded_pairs(*args)
        if len(guarded) == 0:
            return None
        cap, part = pairs(guarded, len(view.human.radius))
        return SafetyIndex(phi, d, d_dot, rho, normal, v_rel, approach, n_jac, n_drift, cap, part)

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
        if not math.isfinite(dt) or dt <= 0:
            raise ShieldInputError(f"view.control_dt must be a positive number, got {view.control_dt!r}")
        limits = self.robot.limits
        lo, hi = joint_limit_interval(q, dq, limits, dt)
        n_parts = len(view.human.radius)
        if n_parts > self.params.max_parts:
            raise ShieldInputError(
                f"the shield was built for at most max_parts={self.params.max_parts} human parts, got {n_parts}"
            )
        constraint, phi_max, d_min_seen = None, -np.inf, np.inf
        p = self.params
        if velocity_set is not None and p.discretization != "sampled":
            raise ShieldInputError("velocity_set needs discretization='sampled'")
        if not n_parts:  # no human part: Ω ∩ Γ only
            pass
        elif p.discretization == "sampled":
            centre, radius = self._no_set if velocity_set is None else _velocity_balls(velocity_set, n_parts)
            guarded = self._guarded(view, q, dq)
            rest = (u_ref, lo, hi, centre, radius)
            G, h, phi_max, d_min_seen = _sampled_constraint(*(guarded + rest + (True,)))
            if p.lookahead:  # the same rows at the closest points of the state u_lin reaches
                u_lin = np.minimum(np.maximum(u_ref, lo), hi)
                q1, dq1 = q + dt * dq + (0.5 * dt * dt) * u_lin, dq + dt * u_lin
                G1, h1, _, _ = _sampled_constraint(*(self._robot_args(view, q1, dq1) + guarded[6:] + rest + (False,)))
                if len(h1):
                    G, h = np.vstack((G, G1)), np.concatenate((h, h1))
            if len(h):  # else no capsule can be reached: Ω ∩ Γ only
                constraint = Constraint(G, h)
        else:  # the paper's continuous-time U_S at the sample, switch (13b) included
            index = self._index(view, q, dq)
            if index is not None:
                phi_max, d_min_seen = float(index.phi.max()), float(index.d.min())
                constraint = set_of_safe_control(index, p.k_phi, p.eta, view.bounds.max_acceleration)
        G, h = (self._no_rows, self._no_bound) if constraint is None else constraint
        t1 = time.perf_counter()
        if _inside(u_ref, G, h, lo, hi, 1e-9):
            u, status, path = u_ref.copy(), "inactive", ""
        else:
            # Maximal braking −θ̇/t_s; the projection clips it into [lo, hi] ⊂ Ω.
            u, status, _, path = self._projection.solve(u_ref, G, h, lo, hi, -dq / dt)
        t2 = time.perf_counter()
        change = u - u_ref
        return u, ShieldDiagnostics(
            active=status != "inactive",
            phi=phi_max,
            min_distance=d_min_seen,
            correction=math.sqrt(change @ change),
            status=status,
            time=t2 - t0,
            constraint=constraint,
            build_time=t1 - t0,
            solve_time=t2 - t1,
            path=path,
        )


def _velocity_balls(velocity_set, n_parts: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated centres ``(n_parts, 3)`` and radii ``(n_parts,)`` of a predictor's velocity balls."""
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
    return centre, radius


@kernel
def _guarded_pairs(a, b, cap_radius, support, JdJ, dq, capsules, hp, hv, hr, scalars):  # pragma: no cover - compiled
    """The pairs the shield guards and their safety indices (:mod:`shields.keep_out`, :mod:`shields.safety_index`).

    Capsules ``capsules`` of the kinematics' table are clipped to the part a hand can come within
    ``d_min + r_part + margin`` of; unreachable ones are dropped (``scalars``: see
    ``SafeSetAlgorithm._scalars``). Returns the guarded capsule indices and the fields of
    :class:`SafetyIndex` up to ``n_drift`` for their pairs with every part (capsule-major).
    """
    keep_out_radius, keep_out_height, margin, D, k_phi = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4]
    a_seg, b_seg, reachable = _clip(a[capsules], b[capsules], cap_radius[capsules], keep_out_radius, keep_out_height,
                                    margin + hr.max())
    keep = np.flatnonzero(reachable)
    guarded = capsules[keep]
    phi, d, d_dot, rho, normal, v_rel, approach, n_jac, n_drift = _pair_kernel(
        a_seg[keep], b_seg[keep], cap_radius[guarded], support[guarded], JdJ, dq, hp, hv, hr, D, k_phi,
    )
    return guarded, phi, d, d_dot, rho, normal, v_rel, approach, n_jac, n_drift


@kernel
def _sampled_constraint(a, b, cap_radius, support, JdJ, dq, capsules, hp, hv, hr, scalars, u_ref, lo, hi, v_centre,
                        v_radius, extrapolate):  # pragma: no cover - compiled
    """Sampled ``U_S`` (:func:`shields.safe_set.sampled_set_of_safe_control`) of the guarded pairs in one call.

    Linearised at the clipped ``u_ref``; a predictor's velocity balls ``(v_centre, v_radius)``
    cap each pair's approach speed at ``nᵀv̂ + r`` (``r = ∞``: no cap). Returns ``(G, h, max φ,
    min d)``; no rows (and ``−∞, ∞``) when no capsule is reachable.

    ``extrapolate=False`` gives the look-ahead rows (``ShieldParams.lookahead``): the robot
    arguments are then those of the state ``(θ₁, θ̇₁)`` the clipped reference ``u_lin`` reaches at
    the next sample, the hands' where they are now. The rows of the current state extrapolate
    the current closest point, a material point of its capsule; the capsule's distance can only be
    smaller, and where that point is a capsule's end and the capsule turns towards the hand,
    smaller to first order (the closest point moves into the capsule within the period). At
    ``θ₁`` the next distance is ``d(θ₁) + nᵀJ (u − u_lin) t_s²/2`` and the robot's rate
    ``ṙ(θ₁, θ̇₁) + nᵀJ (u − u_lin) t_s`` (envelope theorem: the closest point's motion along the
    capsule does not change d to first order), which gives rows with the same slope,
    ``−(|d₁| t_s² + k_φ t_s) nᵀJ``, and only the hands' worst-case approach added.
    """
    guarded, phi, d, d_dot, rho, normal, v_rel, approach, n_jac, n_drift = _guarded_pairs(
        a, b, cap_radius, support, JdJ, dq, capsules, hp, hv, hr, scalars,
    )
    D, k_phi, eta, a_max, v_max, dt = scalars[3], scalars[4], scalars[5], scalars[6], scalars[7], scalars[8]
    cap = _approach_caps(normal, v_centre, v_radius, hp.shape[0])
    u_lin = np.minimum(np.maximum(u_ref, lo), hi)
    G, h = _sampled_rows(n_jac, n_drift, d, d_dot, approach, u_lin, k_phi, eta, a_max, v_max, dt, D, cap,
                         extrapolate)
    if len(d) == 0:
        return G, h, -np.inf, np.inf
    return G, h, phi.max(), d.min()


@kernel
def _approach_caps(normal, v_centre, v_radius, n_parts):  # pragma: no cover - compiled
    """Each pair's largest approach speed ``nᵀv̂ + r`` from its part's velocity ball (``r = ∞``: no cap).

    Pairs are capsule-major over ``n_parts`` perceived parts (``v_centre`` may have rows for more).
    """
    cap = np.empty(normal.shape[0])
    for i in range(normal.shape[0]):
        part = i % n_parts
        cap[i] = (normal[i, 0] * v_centre[part, 0] + normal[i, 1] * v_centre[part, 1]
                  + normal[i, 2] * v_centre[part, 2] + v_radius[part])
    return cap


@kernel
def _finite(x):  # pragma: no cover - compiled
    """Every entry of ``x`` is finite."""
    for value in x.ravel():
        if not np.isfinite(value):
            return False
    return True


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
    if not _finite(arr):
        raise ShieldInputError(f"{name} must be finite, got {arr}")
    return arr
