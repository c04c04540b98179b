"""The Safe Set Algorithm as a pure function of the controller's view (no Gymnasium).

``SafeSetAlgorithm.filter(view, u_ref)`` builds the joint-limit interval
(:mod:`shields.joint_limits`) and the rows of ``U_S`` of every constraint source
(:mod:`shields.sources`: the hands through :mod:`shields.safety_index` and
:mod:`shields.safe_set`, the static workcell), projects ``u_ref`` onto ``Ω ∩ U_S`` (eq. 14,
:mod:`shields.projection`) only if ``u_ref`` is not already safe, and lets the certified stop
(:mod:`shields.stop`) veto the result.

The shield runs every control step, where each Python-level call costs about a microsecond: the
hands' rows are one compiled call (:func:`_sampled_constraint`) that chains the modules' own
kernels — keep-out clipping, the pair kernel of the safety index, the sampled rows — without
materialising the intermediate :class:`SafetyIndex` (``_index`` builds it for the paper's
discretisation and for inspection).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rsis_gym.robot import JointLimits, RobotModel
from rsis_gym.state import ControllerView
from shields._fk import capsule_axes, chain_from_pinocchio, joint_frames, lever_arms, origin_jacobian, robot_kinematics
from shields._jit import kernel
from shields._scalars import N_SCALARS, Scalar
from shields.config import ShieldParams, default_params
from shields.exceptions import ShieldConfigError, ShieldInputError
from shields.joint_limits import joint_limit_interval
from shields.keep_out import _clip
from shields.projection import SafeProjection
from shields.safe_set import Constraint, _sampled_rows, set_of_safe_control
from shields.safety_index import SafetyIndex, pair_kernel, pairs
from shields.sources import default_sources
from shields.sources.base import Step
from shields.sources.humans import TOOL_SPEED
from shields.sources.workcell import CELL_CLEARANCE
from shields.stop import braking_input, capsule_sweeps, verify_trajectory


@dataclass(frozen=True)
class ShieldDiagnostics:
    """What the shield did at one control step.

    Attributes:
        active: ``u_ref`` was unsafe and had to be modified.
        phi: maximum safety index over all pairs [m²] (``-inf`` without human parts).
        min_distance: minimum surface distance of the guarded pairs (uncertainty included) [m].
        correction: ``‖u − u_ref‖`` [rad/s²].
        status: ``"inactive"``, ``"solved"``, ``"fallback"`` (no safe input: the slack QP's
            minimiser, verified by the stop) or ``"stop"`` (the certified stop refused SSA's
            input and braked, or executed the largest verified part of it; ``path`` says which).
        time: wall time of ``filter`` [s].
        constraint: the ``Constraint(L, S)`` of the step (``None`` without human parts).
        build_time: part of ``time`` spent building ``Ω ∩ U_S`` (input checks, kinematics, safety
            indices, rows, joint-limit interval) [s].
        solve_time: part of ``time`` spent checking ``u_ref`` and projecting (eq. 14) [s]; the
            rest is ``stop_time``.
        path: what produced ``u`` when active (:attr:`shields.projection.ProjectionResult.path`:
            ``"box projection"``, ``"osqp"``, ``"slack certificate"``, …, ``"certified stop"``, or
            why the shield braked); ``""`` when inactive.
        stop_clearance: the certified stop's smallest clearance margin along the verified (or
            refused) trajectory [m]; ``inf`` with ``stop=False`` or when nothing moves.
        stop_pair: the pair of that clearance: the moving capsule's index (payload last) and
            the hand's index among ``view.human`` then ``view.others``, or ``−1 − box`` for a
            workcell box; ``(−1, 0)`` when nothing was checked.
        u: the joint acceleration the shield returned [rad/s²].
        stop_time: part of ``time`` spent verifying the braking trajectory [s].
        ssa_status: what SSA alone concluded (``"inactive"``, ``"solved"``, ``"fallback"``)
            before the certified stop had its say.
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
    stop_clearance: float = np.inf
    u: np.ndarray | None = None
    stop_time: float = 0.0
    ssa_status: str = ""
    stop_pair: tuple = (-1, 0)


class SafeSetAlgorithm:
    """SSA shield for one robot (paper Section IV), with a certified stop as its last line.

    Every step: the joint-limit interval Γ ∩ Ω (:mod:`shields.joint_limits`), the rows of every
    constraint source (:mod:`shields.sources`: humans, static workcell, …), the projection of
    ``u_ref`` onto them (eq. 14, :mod:`shields.projection`) when ``u_ref`` is not already safe,
    and then the certified stop (:mod:`shields.stop`): the input is executed only if "it for one
    period, then braking to standstill" is verified against every hand's reachable set and the
    cell; otherwise the shield brakes (status ``"stop"``), along the trajectory the previous step
    verified. A human estimate that is not finite or has negative radii also brakes.

    Args:
        robot: the controller-side robot model.
        d_min: required distance [m]. Other keyword arguments are :class:`ShieldParams`
            fields (``D``, ``D_offset``, ``k_phi``, ``eta``, ``Q``, ``max_parts``, ``stop``, …);
            missing ones take the robot's defaults.
        sources: the constraint sources (default :func:`shields.sources.default_sources`).

    Example:
        >>> shield = SafeSetAlgorithm(RobotModel.load("planar2link"), d_min=0.1)
        >>> u, diag = shield.filter(view, u_ref)  # doctest: +SKIP
    """

    #: Least clearance [m] added when clipping capsules to the part hands can reach
    #: (:mod:`shields.keep_out`); the step's own sweep (how far a capsule can move within the
    #: period) is added to it.
    keep_out_margin = 0.01
    #: Most static workcell boxes the QP rows are allocated for.
    max_cell_boxes = 4

    def __init__(self, robot: RobotModel, d_min: float = 0.1, sources: list | None = None, **params):
        self.robot = robot
        self.params: ShieldParams = default_params(robot.name, d_min=d_min, **params)
        self._D = float(self.params.D)  # type: ignore[arg-type]  # resolved: never None
        moving = [i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules]
        self._capsules = np.array(moving, dtype=np.int64)
        self._capsules_payload = np.array(moving + [robot.n_capsules], dtype=np.int64)
        self.sources = default_sources() if sources is None else list(sources)
        for source in self.sources:
            if not callable(getattr(source, "rows", None)) or not callable(getattr(source, "max_rows", None)):
                raise ShieldConfigError(f"constraint source {source!r} lacks rows(step) and max_rows()")
            source.bind(self)
        self._max_rows = sum(int(s.max_rows()) for s in self.sources)
        self._chain = chain_from_pinocchio(robot.pin_model)
        self._stop_model = _StopModel(robot, self._chain)
        self.reset()  # the OSQP workspaces
        self._no_rows, self._no_bound = np.zeros((0, robot.nq)), np.zeros(0)
        parts = int(self.params.max_parts)
        self._no_set = (np.zeros((parts, 3)), np.full(parts, np.inf))  # no velocity set: no cap
        self._scalars_key: tuple | None = None
        self._scalars_value = np.zeros(N_SCALARS)
        self._limits_key: float | None = None
        self._limits_value = robot.limits
        self._uniform_key: tuple | None = None
        self._uniform_value = (np.zeros(0), np.zeros(0))
        self._no_profile_value = np.zeros(0)

    def reset(self) -> None:
        """Fresh OSQP workspaces: nothing from earlier calls (OSQP's adapted step size ρ) carries over.

        Within an episode the workspaces are reused; a caller whose runs must not depend on
        what was filtered before (an episode that depends only on its seed) resets between them.
        """
        self._projection = SafeProjection(self.robot.nq, self._max_rows, self.params.Q)

    def __getstate__(self) -> dict:
        """Everything but the OSQP workspaces (compiled solvers cannot be pickled)."""
        state = dict(self.__dict__)
        del state["_projection"]
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore a pickle or deep copy with fresh workspaces, as after :meth:`reset`.

        The rest of the state carries over, e.g. the braking trajectory the last step verified.
        """
        self.__dict__.update(state)
        self.reset()

    # --- per-step arguments of the compiled kernels ---------------------------------------------
    def _robot_args(self, view: ControllerView, q: np.ndarray, dq: np.ndarray) -> tuple[Any, ...]:
        """Capsules, radii, support, Jacobians (with J̇) and ``θ̇`` at ``(q, dq)``.

        The compiled chain of :mod:`shields._fk` (read from the Pinocchio model, equal to
        Pinocchio's ``computeJointJacobiansTimeVariation`` to 1e-12, ``tests/test_shield_stop.py``)
        in one call, instead of Pinocchio through Python (about 30 µs a step).
        """
        table = self.robot._capsule_table(view.payload)
        joints, local = self._stop_model.table(view.payload)
        c = self._chain
        a, b, jacobians = robot_kinematics(q, dq, c.parent, c.rot, c.trans, c.axis, c.dof, joints, local,
                                           self.robot.nq)
        return a, b, table.radius, table.support, jacobians, dq

    def _robot_args_ahead(self, step: Step) -> tuple[Any, ...]:
        """:meth:`_robot_args` at the state ``u_lin`` reaches at the next sample, by the compiled kinematics (J̇ = 0)."""
        dt, u = step.dt, step.u_lin
        q1 = step.q + dt * step.dq + (0.5 * dt * dt) * u
        dq1 = step.dq + dt * u
        a, b, radius, support, _, _ = step.robot_args
        table = self._stop_model.table(step.view.payload)
        c = self._chain
        R, o, z = joint_frames(q1, c.parent, c.rot, c.trans, c.axis, c.dof)
        a1, b1 = capsule_axes(R, o, table[0], table[1])
        return a1, b1, radius, support, origin_jacobian(o, z, c.dof, self.robot.nq), dq1

    def _hand_args(self, human, bounds) -> tuple[np.ndarray, ...]:
        """Validated positions, velocities, radii (uncertainty added) and bounds of perceived parts.

        Returns ``(position, velocity, radius, max_speed, max_acceleration, speed_bound)``: the
        bounds ``(n,)`` are each part's own (``HumanEstimate.max_speed`` / ``max_acceleration``,
        an articulated body's), or the view's ``bounds`` for every part where the estimate has
        none (the paper's hands); ``speed_bound`` ``(n,)`` is the estimate's (a speed profile) or
        ``−inf`` (an acceleration bound: the velocity is the part's speed).

        Raises:
            _BadEstimate: anything non-finite, a negative radius, uncertainty or bound, or wrong shapes.
        """
        try:
            position = np.asarray(human.position, dtype=float)
            velocity = np.asarray(human.velocity, dtype=float)
            radius = np.asarray(human.radius, dtype=float)
            uncertainty = np.asarray(human.uncertainty, dtype=float)
            speed = np.asarray(human.max_speed, dtype=float)
            acceleration = np.asarray(human.max_acceleration, dtype=float)
            now = np.asarray(getattr(human, "speed_bound", ()), dtype=float)
        except (TypeError, ValueError) as err:
            raise _BadEstimate(f"the human estimate is not numeric ({err})") from None
        n = radius.shape[0] if radius.ndim == 1 else -1
        if position.shape != (n, 3) or velocity.shape != (n, 3) or uncertainty.shape not in ((n,), (0,)):
            raise _BadEstimate(f"human estimate shapes {position.shape}, {velocity.shape}, {radius.shape}, "
                               f"{uncertainty.shape}; expected ({n}, 3), ({n}, 3), ({n},), ({n},)")
        inflated = _inflated_radius(position, velocity, radius, uncertainty)
        if inflated is None:
            raise _BadEstimate("the human estimate has non-finite entries or negative radii/uncertainty")
        if speed.shape == (0,) and acceleration.shape == (0,):
            speed, acceleration = self._uniform_bounds(n, bounds)
        if now.shape == (0,):
            now = self._no_profile(n)
        if speed.shape != (n,) or acceleration.shape != (n,) or now.shape != (n,) or not _bounds_ok(
                speed, acceleration, now):
            raise _BadEstimate(f"the human estimate's part bounds must be finite, ≥ 0 and of shape ({n},), got "
                               f"max_speed {speed.shape}, max_acceleration {acceleration.shape}, speed_bound "
                               f"{now.shape}")
        return position, velocity, inflated, speed, acceleration, now

    def _no_profile(self, n: int) -> np.ndarray:
        """``(n,)`` of ``−inf``: no part has a speed profile (cached)."""
        if len(self._no_profile_value) != n:
            self._no_profile_value = np.full(n, -np.inf)
        return self._no_profile_value

    def _uniform_bounds(self, n: int, bounds) -> tuple[np.ndarray, np.ndarray]:
        """``(n,)`` arrays of the view's hand bounds (cached: the same every step)."""
        key = (n, bounds.max_speed, bounds.max_acceleration)
        if self._uniform_key != key:
            self._uniform_value = (np.full(n, float(bounds.max_speed)), np.full(n, float(bounds.max_acceleration)))
            self._uniform_key = key
        return self._uniform_value

    def _guarded(self, view: ControllerView, q: np.ndarray, dq: np.ndarray) -> tuple[Any, ...]:
        """Arguments of :func:`_guarded_pairs` for this view (obstacle hands)."""
        return self._robot_args(view, q, dq) + (
            self._capsules if view.payload is None else self._capsules_payload,
            *self._hand_args(view.human, view.bounds)[:3], self._scalars(view, 0.0))

    def _scalars(self, view: ControllerView, sweep: float) -> np.ndarray:
        """The kernels' scalars, entries named by :class:`shields._scalars.Scalar`; margin = least + sweep."""
        key = self._scalars_key
        if key is None or view.bounds is not key[0] or view.control_dt != key[1]:
            p, b = self.params, view.bounds
            values = np.empty(N_SCALARS)
            values[Scalar.KEEP_OUT_RADIUS], values[Scalar.KEEP_OUT_HEIGHT] = b.keep_out_radius, b.keep_out_height
            values[Scalar.MARGIN] = p.d_min + self.keep_out_margin
            values[Scalar.D], values[Scalar.K_PHI], values[Scalar.ETA] = self._D, p.k_phi, p.eta
            values[Scalar.DT] = view.control_dt
            self._scalars_value = values
            self._scalars_key = (view.bounds, view.control_dt)
        if sweep == 0.0:
            return self._scalars_value
        scalars = self._scalars_value.copy()
        scalars[Scalar.MARGIN] += sweep
        return scalars

    def _index(self, view: ControllerView, q: np.ndarray, dq: np.ndarray) -> SafetyIndex | None:
        """Safety indices of the obstacle pairs hands can reach (:mod:`shields.keep_out`), or ``None``."""
        args = self._guarded(view, q, dq)
        guarded, terms = _guarded_pairs(*args)
        if len(guarded) == 0:
            return None
        cap, part = pairs(guarded, len(view.human.radius))
        return SafetyIndex._make((*terms, cap, part))

    # --- the filter -----------------------------------------------------------------------------
    def filter(
        self, view: ControllerView, u_ref: np.ndarray, velocity_set: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, ShieldDiagnostics]:
        """Safe joint acceleration closest to ``u_ref`` (eq. 14), checked by the certified stop, and diagnostics.

        Args:
            view: the controller's view (robot state, perceived humans, bounds, period, cell).
            u_ref: reference joint acceleration [rad/s²], ``(nq,)``.
            velocity_set: optional uncertainty set ``Γ̇_H`` of the obstacle parts' velocities at
                the next sample from a predictor, as balls: centres ``(n_parts, 3)`` [m/s] and
                radii ``(n_parts,)`` [m/s] (e.g. ``planners.prediction.HumanPredictor.velocity_set()``).
                It caps the worst-case approach speed within the bounds (:mod:`shields.safe_set`);
                sampled discretisation only.

        Raises:
            ShieldInputError: ``u_ref``, the joint state, the period or ``velocity_set`` is
                malformed (a caller's error); a malformed *human estimate* brakes instead.
        """
        t0 = time.perf_counter()
        u_ref, q, dq, dt = self._checked_inputs(view, u_ref, velocity_set)
        lo, hi = joint_limit_interval(q, dq, self._braking_limits(dt), dt)
        try:
            obstacles = self._hand_args(view.human, view.bounds)
            others = None if view.others is None or not len(view.others.radius) else self._hand_args(
                view.others, view.bounds)
        except _BadEstimate as err:
            return self._braked(q, dq, u_ref, dt, t0, f"bad human estimate: {err}")
        n_parts = len(view.human.radius)
        if n_parts > self.params.max_parts:
            raise ShieldInputError(
                f"the shield was built for at most max_parts={self.params.max_parts} human parts, got {n_parts}"
            )
        constraint, phi_max, d_min_seen = self._set_of_safe_control(view, q, dq, dt, u_ref, lo, hi, velocity_set,
                                                                    obstacles, others)
        # U_S without the rows no input of the box can violate (the diagnostics keep all of U_S).
        G, h = (self._no_rows, self._no_bound) if constraint is None else _binding_rows(*constraint, lo, hi)
        t1 = time.perf_counter()
        if _inside(u_ref, G, h, lo, hi, 1e-9):
            u, status, path = u_ref.copy(), "inactive", ""
        else:
            # Maximal braking −θ̇/t_s; the projection clips it into [lo, hi] ⊂ Ω.
            u, status, _, path = self._projection.solve(u_ref, G, h, lo, hi, -dq / dt)
        t2 = time.perf_counter()
        clearance, ssa_status, pair = np.inf, status, (-1, 0)
        if self.params.stop:
            hands = _stop_hands(obstacles, others, view.receiving)
            verified, clearance, pair = self._stop_model.verify(q, dq, u, dt, view, hands, self.params)
            if not verified:
                u, clearance, pair, path = self._fall_back_to_stop(q, dq, u, dt, view, hands, clearance, pair)
                status = "stop"
        t3 = time.perf_counter()
        change = u - u_ref
        return u, ShieldDiagnostics(
            active=status != "inactive", phi=phi_max, min_distance=d_min_seen,
            correction=math.sqrt(change @ change), status=status, time=t3 - t0, constraint=constraint,
            build_time=t1 - t0, solve_time=t2 - t1, path=path, stop_clearance=float(clearance), u=u,
            stop_time=t3 - t2, ssa_status=ssa_status, stop_pair=pair,
        )

    def _checked_inputs(
        self, view: ControllerView, u_ref, velocity_set
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """``(u_ref, q, dq, t_s)`` validated (a caller's error raises :class:`ShieldInputError`)."""
        nq = self.robot.nq
        u_ref = _check_vector("u_ref", u_ref, nq)
        q = _check_vector("view.q", view.q, nq)
        dq = _check_vector("view.dq", view.dq, nq)
        dt = view.control_dt
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)) or not (
                math.isfinite(dt) and dt > 0):
            raise ShieldInputError(f"view.control_dt must be a positive number, got {view.control_dt!r}")
        if velocity_set is not None and self.params.discretization != "sampled":
            raise ShieldInputError("velocity_set needs discretization='sampled'")
        return u_ref, q, dq, float(dt)

    def _set_of_safe_control(self, view, q, dq, dt, u_ref, lo, hi, velocity_set, obstacles,
                             others) -> tuple[Constraint | None, float, float]:
        """``(Constraint(G, h) or None, max φ, min d)`` of the step: every source's rows (sampled) or eq. (13)."""
        p = self.params
        n_parts = len(view.human.radius)
        if p.discretization == "sampled":
            u_lin = np.minimum(np.maximum(u_ref, lo), hi)
            centre, radius = self._no_set if velocity_set is None else _velocity_balls(velocity_set, n_parts)
            step = Step(self, view, q, dq, dt, u_ref, lo, hi, u_lin, self._robot_args(view, q, dq),
                        self._stop_model.sweep(dq, dt, view.payload), (centre, radius), obstacles, others)
            blocks = [r for r in (s.rows(step) for s in self.sources) if r is not None and len(r.h)]
            if not blocks:
                return None, -np.inf, np.inf
            G = blocks[0].G if len(blocks) == 1 else np.concatenate([r.G for r in blocks])
            h = blocks[0].h if len(blocks) == 1 else np.concatenate([r.h for r in blocks])
            return Constraint(G, h), max(r.phi for r in blocks), min(r.distance for r in blocks)
        index = self._index(view, q, dq) if n_parts else None  # the paper's continuous-time U_S, switch (13b)
        if index is None:
            return None, -np.inf, np.inf
        a_max = obstacles[4][index.part]  # each pair's part's own bound
        return (set_of_safe_control(index, p.k_phi, p.eta, a_max), float(index.phi.max()), float(index.d.min()))

    #: Fractions of the way from the braking input to SSA's refused input the stop tries, largest first.
    stop_fractions = (0.5, 0.25)

    def _fall_back_to_stop(self, q, dq, u, dt, view, hands, clearance, pair) -> tuple[np.ndarray, float, tuple, str]:
        """The input to execute when the certified stop refuses SSA's ``u``: part of it if verified, else braking.

        The braking input continues the trajectory the last executed step verified, so it needs
        no check. A point ``b + α (u − b)`` between it and ``u`` is executed only if its own
        trajectory is verified, so the guarantee is the same; it keeps an arm that the stop
        refused at standstill (a large first-window sweep next to the table, say) from staying
        there while a gentler start is safe.
        """
        brake = braking_input(dq, self.robot.limits.acceleration, dt)
        for alpha in self.stop_fractions:
            candidate = brake + alpha * (u - brake)
            ok, c, pr = self._stop_model.verify(q, dq, candidate, dt, view, hands, self.params)
            if ok:
                return candidate, c, pr, f"certified stop: {alpha:g} of SSA's input"
        return brake, clearance, pair, "certified stop"

    def _braking_limits(self, dt: float) -> JointLimits:
        """Γ with the position limits pulled in by ``ū t_s²/8`` (cached per period).

        The joint-limit interval keeps states from which braking at ``ū`` stops inside the
        limits; the braking law of the certified stop holds its input over each period and so
        ends with one gentler period, which travels up to ``ū t_s²/8`` further.
        """
        if self._limits_key != dt:
            lim = self.robot.limits
            pull = lim.acceleration * dt * dt / 8.0
            self._limits_value = JointLimits(lim.lower + pull, lim.upper - pull, lim.velocity, lim.acceleration)
            self._limits_key = dt
        return self._limits_value

    def max_travel(self, dq: np.ndarray, u: np.ndarray, dt: float, payload=None) -> float:
        """Bound on how far any point of the robot moves [m] in a period of ``dt`` from velocity ``dq`` under ``u``.

        ``max_c Σ_i ℓ_{c,i} (|θ̇_i| t_s + |u_i| t_s²/2)`` with the lever arms of
        :func:`shields._fk.lever_arms`. Red teams use it to tell a robot at standstill (a
        braked arm keeps the world's small tracking error) from one that moves.
        """
        lever = self._stop_model.arrays(payload)[3]
        step = np.abs(np.asarray(dq, dtype=float)) * dt + 0.5 * np.abs(np.asarray(u, dtype=float)) * dt * dt
        return float((lever @ step).max())

    def _braked(self, q, dq, u_ref, dt, t0, why: str) -> tuple[np.ndarray, ShieldDiagnostics]:
        """Brake (fail closed) and say why."""
        u = braking_input(dq, self.robot.limits.acceleration, dt)
        change = u - u_ref
        elapsed = time.perf_counter() - t0
        return u, ShieldDiagnostics(active=True, phi=np.inf, min_distance=-np.inf,
                                    correction=math.sqrt(change @ change),
                                    status="stop", time=elapsed, build_time=elapsed, path=why,
                                    stop_clearance=-np.inf, u=u)


def _stop_hands(obstacles, others, receiving=None) -> tuple[np.ndarray, ...]:
    """Every perceived part for the certified stop: positions, velocities, radii, bounds, speed bounds, goal flags.

    The goal flags (the tool may meet the part slowly) are ``receiving`` for ``others``
    (``ControllerView.receiving``; ``None``: every entry of ``others``) and false for the obstacles.
    """
    n = len(obstacles[2])
    if others is None:
        return (*obstacles, np.zeros(n, dtype=np.bool_))
    m = len(others[2])
    flags = np.ones(m, dtype=np.bool_) if receiving is None else np.asarray(receiving, dtype=np.bool_)
    if flags.shape != (m,):
        raise ShieldInputError(f"view.receiving must be None or ({m},) bools, one per entry of view.others; "
                               f"got shape {flags.shape}")
    goal = np.concatenate((np.zeros(n, dtype=np.bool_), flags))
    return (np.vstack((obstacles[0], others[0])), np.vstack((obstacles[1], others[1])),
            *(np.concatenate((x, y)) for x, y in zip(obstacles[2:], others[2:], strict=True)), goal)


class _BadEstimate(Exception):
    """A human estimate the shield cannot trust (it brakes)."""


class _StopModel:
    """The robot's arrays for the certified stop (:func:`shields.stop.verify_trajectory`), per payload."""

    def __init__(self, robot: RobotModel, chain):
        self.robot = robot
        self.chain = chain
        self._key: tuple | None = None
        self._with_payload: tuple | None = None
        self._plain = self._build(None)

    def _build(self, payload) -> tuple:
        robot = self.robot
        table = robot._capsule_table(payload)
        moving = [i for i in range(len(table.joints)) if table.support[i].any()]
        local = np.ascontiguousarray(np.transpose(table.local[:, :3, :], (0, 2, 1))[moving])  # (k, 2, 3)
        joints = np.array([table.joints[i] for i in moving], dtype=np.int64)
        support = table.support[moving]
        last = robot.nq
        tool = np.array([table.joints[i] == last or i >= robot.n_capsules for i in moving], dtype=np.bool_)
        lever = lever_arms(self.chain, joints, local, support)
        all_joints = np.array(table.joints, dtype=np.int64)
        all_local = np.ascontiguousarray(np.transpose(table.local[:, :3, :], (0, 2, 1)))
        links = np.array([i < robot.n_capsules for i in moving], dtype=np.bool_)  # not the payload
        return (joints, local, np.ascontiguousarray(table.radius[moving]), lever, tool, all_joints, all_local,
                links)

    def arrays(self, payload) -> tuple:
        """``(cap_joint, cap_local, radius, lever, tool, …)`` of the moving capsules (payload last)."""
        if payload is None:
            return self._plain
        key = (payload.joint, float(payload.radius), np.asarray(payload.a).tobytes(), np.asarray(payload.b).tobytes())
        if key != self._key:
            self._key, self._with_payload = key, self._build(payload)
        return self._with_payload  # type: ignore[return-value]

    def table(self, payload) -> tuple[np.ndarray, np.ndarray]:
        """Joint and local end points ``(k, 2, 3)`` of every capsule (as the kinematics lists them)."""
        arrays = self.arrays(payload)
        return arrays[5], arrays[6]

    def sweep(self, dq: np.ndarray, dt: float, payload) -> float:
        """How far any capsule point can move within one period [m] (lever arms, ``|θ̇| + ū t_s``)."""
        return _sweep(self.arrays(payload)[3], dq, self.robot.limits.acceleration, dt)

    def verify(self, q, dq, u, dt, view: ControllerView, hands, params: ShieldParams) -> tuple[bool, float, tuple]:
        """:func:`shields.stop.verify_trajectory` for ``u`` from ``(q, dq)`` against ``hands`` and the cell.

        Returns ``(verified, clearance, (capsule, other))``: the tightest pair (see
        :func:`~shields.stop.verify_trajectory`; the capsule index is into the moving capsules).
        """
        joints, local, radius, lever, tool, _, _, cell_guarded = self.arrays(view.payload)
        c = self.chain
        b = view.bounds  # the keep-out cylinder; the parts' speed and acceleration bounds come with `hands`
        cell = view.workcell
        if cell is None or len(cell) == 0:
            centre, rot, half = _NO_BOX
        else:
            centre, rot, half = cell.centre, cell.rotation, cell.half_size
        pos, vel, rad, speed, acc, now, goal = hands
        ok, clearance, _, capsule, other = verify_trajectory(
            q, dq, u, dt, self.robot.limits.acceleration, int(params.stop_substeps), c.parent, c.rot, c.trans, c.axis,
            c.dof, joints, local, radius, lever, tool, pos, vel, rad, goal, acc, speed, now,
            float(b.keep_out_radius), float(b.keep_out_height), float(params.stop_margin),
            centre, rot, half, CELL_CLEARANCE, TOOL_SPEED, cell_guarded, float(params.stop_creep))
        return bool(ok), float(clearance), (int(capsule), int(other))


_NO_BOX = (np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)))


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
def _guarded_pairs(a, b, cap_radius, support, jacobians, dq, capsules, part_position, part_velocity, part_radius,
                   scalars):  # pragma: no cover - compiled
    """The pairs the shield guards and their safety indices (:mod:`shields.keep_out`, :mod:`shields.safety_index`).

    Capsules ``capsules`` of the kinematics' table are clipped to the part a hand can come within
    ``d_min + r_part + margin`` of; unreachable ones are dropped (``scalars``: entries named by
    :class:`shields._scalars.Scalar`). Returns the guarded capsule indices and the
    :class:`shields.safety_index.PairTerms` of their pairs with every part (capsule-major).
    """
    a_seg, b_seg, reachable = _clip(a[capsules], b[capsules], cap_radius[capsules], scalars[Scalar.KEEP_OUT_RADIUS],
                                    scalars[Scalar.KEEP_OUT_HEIGHT], scalars[Scalar.MARGIN] + part_radius.max())
    keep = np.flatnonzero(reachable)
    guarded = capsules[keep]
    terms = pair_kernel(a_seg[keep], b_seg[keep], cap_radius[guarded], support[guarded], jacobians, dq,
                        part_position, part_velocity, part_radius, scalars[Scalar.D], scalars[Scalar.K_PHI])
    return guarded, terms


@kernel
def _sampled_constraint(a, b, cap_radius, support, jacobians, dq, capsules, part_position, part_velocity,
                        part_radius, part_speed, part_acceleration, part_speed_now, scalars, u_ref, lo, hi, v_centre,
                        v_radius, extrapolate):  # pragma: no cover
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
    _, t = _guarded_pairs(a, b, cap_radius, support, jacobians, dq, capsules, part_position, part_velocity,
                          part_radius, scalars)
    n_parts = part_position.shape[0]
    cap = _approach_caps(t.normal, v_centre, v_radius, n_parts)
    P = t.d.shape[0]
    a_max, v_max, speed_bound = np.empty(P), np.empty(P), np.empty(P)
    for i in range(P):  # pairs are capsule-major over the parts
        p = i % n_parts
        a_max[i], v_max[i], speed_bound[i] = part_acceleration[p], part_speed[p], part_speed_now[p]
    u_lin = np.minimum(np.maximum(u_ref, lo), hi)
    G, h = _sampled_rows(t.n_jacobian, t.n_drift, t.d, t.d_dot, t.approach, speed_bound, u_lin, scalars[Scalar.K_PHI],
                         scalars[Scalar.ETA], a_max, v_max, scalars[Scalar.DT], scalars[Scalar.D], cap, extrapolate)
    if len(t.d) == 0:
        return G, h, -np.inf, np.inf
    return G, h, t.phi.max(), t.d.min()


@kernel
def _binding_rows(G, h, lo, hi):  # pragma: no cover - compiled
    """The rows of ``G u ≤ h`` that some ``u`` of the box ``[lo, hi]`` violates; the others hold on all of it.

    A row with ``max_{u ∈ [lo, hi]} gᵀu = Σ_j max(g_j lo_j, g_j hi_j) ≤ h`` cannot bind: ``Ω ∩ U_S``
    (the box is always part of it) is the same without it, so the projection, its fallback and
    their certificates are too. With the articulated body most pairs are far from the arm and
    their rows are of this kind; dropping them keeps the QP small.
    """
    keep = np.empty(h.shape[0], dtype=np.bool_)
    n = 0
    for i in range(h.shape[0]):
        top = 0.0
        for j in range(G.shape[1]):
            g = G[i, j]
            top += g * hi[j] if g > 0.0 else g * lo[j]
        keep[i] = top > h[i]
        n += keep[i]
    if n == h.shape[0]:
        return G, h
    G2, h2 = np.empty((n, G.shape[1])), np.empty(n)
    k = 0
    for i in range(h.shape[0]):
        if keep[i]:
            G2[k] = G[i]
            h2[k] = h[i]
            k += 1
    return G2, h2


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
def _sweep(lever, dq, u_bar, dt):  # pragma: no cover - compiled
    """``max_c Σ_i ℓ_{c,i} (|θ̇_i| + ū_i t_s) t_s``: the farthest any capsule point moves within a period."""
    w = np.empty(dq.shape[0])
    for i in range(dq.shape[0]):
        w[i] = abs(dq[i]) + u_bar[i] * dt  # the top joint speed within the period
    return capsule_sweeps(w, lever, dt, np.empty(lever.shape[0]))


@kernel
def _inflated_radius(position, velocity, radius, uncertainty):  # pragma: no cover - compiled
    """``radius + uncertainty`` if every entry is finite and the radii are ≥ 0, else ``None``."""
    if not (_finite(position) and _finite(velocity) and _finite(radius) and _finite(uncertainty)):
        return None
    out = radius.copy()
    for i in range(radius.shape[0]):
        if radius[i] < 0.0:
            return None
        if uncertainty.shape[0]:
            if uncertainty[i] < 0.0:
                return None
            out[i] += uncertainty[i]
    return out


@kernel
def _bounds_ok(speed, acceleration, now):  # pragma: no cover - compiled
    """Every part bound is finite and ≥ 0 (a speed bound may be ``−inf``: no speed profile)."""
    for i in range(speed.shape[0]):
        if not (0.0 <= speed[i] < np.inf and 0.0 <= acceleration[i] < np.inf):
            return False
        if not (0.0 <= now[i] < np.inf or now[i] == -np.inf):
            return False
    return True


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
