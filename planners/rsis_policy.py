"""The parallel planner of RSIS (paper Section III-C, Fig. 4–5) for ``rsis/PickPlace-v0``.

Two layers run at two rates:

- *long term, efficiency oriented*: every ``replan_period`` (and whenever the task phase
  changes) CFS solves the trajectory problem (eq. 22) from the current state towards the phase's
  ending pose (:func:`planners.reference.pick_place_reference`) against a constant-velocity
  prediction of the human, with an extra long-term ``margin`` (Section III-C);
- *every control step*: a tracking controller (:class:`planners.TrajectoryTracker`) turns the
  current plan into a joint-acceleration reference. Run the policy under
  :class:`shields.SafeSetShield`, which is the short-term, safety-oriented layer (SSA) that
  monitors that reference and modifies it when the human deviates from the prediction.

Coordination of the layers (Section III-C: the long-term margin exists "so that the long term
plan will not be revoked by the short term planner if the long term prediction of the human
motion is correct"). Under a shield, the collision clearance of eq. (22c) is the distance the
shield itself keeps from each hand given its predicted approach speed
(:class:`planners.coordination.ShieldStandoff`, about 0.5 m for a hand at rest with the arm's
defaults) plus ``margin``, instead of ``d_min + margin``: a plan that goes closer is revoked at
every step, and the arm stays parked on the shield's boundary while the plan keeps pulling it in.
The shield also limits how fast the arm may close in on a hand (the ``k_φ ḋ`` term of its index:
near the standoff the approach is a creep), so the clearance is also at least the distance the arm
keeps when it closes in from where it is at that accepted speed (``approach_envelope``); a plan
that runs up to the standoff at full speed is otherwise overridden all the way in. Where a hand is
already closer, the clearance ramps up from the current distance (the plan backs off over a few
steps). Hands are predicted to keep their velocity for ``prediction_time`` and
then stop. When the goal itself is inside a hand's standoff the plan waits as close to it as the
clearance allows and goes in when the hand leaves. In DESCEND and LOWER the tool tip stays in a
cone above the goal (:class:`planners.problem.FrameCone`), so a plan that backs off from a hand
lifts the tool instead of sweeping it sideways through the workpiece or the box wall; a tip that
the shield pushed out of the cone goes back to the hover point first. Plans stay in an elbow-up,
forward-facing joint box (``joint_box``) and IK is seeded from the neutral pose turned towards the
goal, so one escape over the arm's head does not leave the rest of the task planned in a flipped
posture.

Computation delay: with ``model_delay`` a new plan becomes active only once the simulated time
since its request exceeds the measured solve time (the plan is time-stamped at the request, so the
tracker picks it up part-way). With ``background`` the solve runs in a worker thread while the
control loop continues on the previous plan; if the simulation runs ahead of the wall clock the
control loop waits, so the delay in simulated time equals the real computation time.

The policy answers SB3's ``predict(obs, state, episode_start, deterministic)``; it reads the robot
state and the perceived human through ``env.unwrapped.controller_view()`` (what a real controller
has) and the task phase and goal from the task machine (``env.unwrapped.core.task``).
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from planners.cfs import CFS
from planners.coordination import PartBounds, ShieldStandoff
from planners.problem import (
    CapsuleAbovePlane,
    FrameCone,
    HumanPrediction,
    PlannerError,
    PlanResult,
    ProblemError,
    TrajectoryProblem,
)
from planners.reference import TOOL_FRAME, PhaseReference, pick_place_reference
from planners.tracking import Plan, TrajectoryTracker
from rsis_gym.geometry import segment_point
from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView

#: Widening of the cone above a DESCEND / LOWER goal [m per m of height] (:meth:`RSISPolicy._goal`).
_CONE_SLOPE = 0.5

#: Default planning joint box per robot [rad]: base ±110°, shoulder −55…+100°, elbow up to +100°.
PLANNING_BOX: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "lrmate200id7l": ((-1.9, -0.95, -np.inf, -np.inf, -np.inf, -np.inf), (1.9, 1.75, 1.75, np.inf, np.inf, np.inf)),
}


@dataclass(frozen=True)
class RSISOptions:
    """Options of :class:`RSISPolicy`.

    Attributes:
        replan_period: long-term replanning period [s] (also on every phase change). The default
            replans at every control step of ``rsis/PickPlace-v0`` (CFS takes ~1 ms there): the
            moments when a hand leaves the goal are often only a few control steps long, and a
            plan made 0.1 s earlier against a hand predicted to stay misses them.
        replan_deviation: also replan when a human part is this far from where the current plan's
            prediction put it [m] (Fig. 5: the old plan is overwritten when it no longer fits);
            ``inf`` disables the trigger.
        ts: planning sampling time ``t_s`` [s].
        speed: end-point speed for the reference duration [m/s] (Section VII-B).
        fine_speed: the end-point speed in DESCEND and LOWER, the last centimetres onto an object
            (the workpiece, the box floor) [m/s].
        max_horizon: largest planning horizon ``h``.
        margin: long-term margin [m] (Section III-C), added to ``d_min`` and, with
            ``shield_standoff``, to the distance the shield keeps.
        shield_standoff: plan at least the distance the SSA shield in the env's wrapper chain keeps
            from each hand (:class:`planners.coordination.ShieldStandoff`, given the hand's
            predicted approach speed), so the shield does not revoke the plan when the prediction
            is right; no effect without a shield.
        approach_allowance: robot approach speed [m/s] the standoff leaves room for (the plan may
            still be moving towards a hand when it reaches the standoff).
        approach_envelope: with ``shield_standoff``, also close in on each hand no faster than the
            shield accepts (:meth:`planners.coordination.ShieldStandoff.approach_envelope`, from
            the current distance, towards half the ``margin`` outside the standoff): the shield
            slows every approach to a creep near its standoff, so a plan that runs up to the
            standoff at full speed is overridden on the way in.
        escape_speed: when a hand is already closer than the standoff, the clearance of step ``q``
            is at most the current distance + ``q t_s`` × this [m/s] (the arm backs off over a few
            steps instead of facing an infeasible first step).
        prediction_time: the constant-velocity prediction keeps the hand's velocity this long and
            then holds it still [s]; ``None`` for the whole horizon (the paper's model).
        joint_box: planning joint limits ``(lower, upper)`` [rad], intersected with the robot's;
            ``"default"`` → :data:`PLANNING_BOX` for the robot (if listed), ``None`` → the robot's
            limits. The shield still uses the full range; the plans stay in the elbow-up,
            facing-forward part of it, where the phase goals are (an arm that escaped a hand over
            its own head would otherwise plan the rest of the task in that flipped posture).
        infeasible: what to track when CFS finds no feasible trajectory: ``"hold"`` (come to rest
            at the current pose until the next plan; the shield handles the hand) or ``"follow"``
            (CFS's last iterate, which may still cross the predicted hand).
        table_height: height of the table the arm works over [m]; the plans keep every link capsule
            (not the payload) ``table_clearance`` above it (:class:`planners.problem.CapsuleAbovePlane`),
            ramping up at ``escape_speed`` from links already lower (the shield, which models the
            humans only, may push the arm into the table). ``None``: no table.
        table_clearance: see ``table_height`` [m].
        vertical_tolerance: in DESCEND and LOWER, the radius [m] at the goal of the cone above it
            (widening by 0.5 m per metre of height) that the tool tip stays in, or, if it was
            pushed out, re-approaches from above (:meth:`RSISPolicy._goal`).
        d_min: minimum distance [m]; ``None`` → ``env.unwrapped.d_min``.
        w1, w2: cost weights of eq. (22a).
        kp, kd: tracking gains [1/s², 1/s].
        background: solve in a worker thread (parallel layers, Fig. 4).
        model_delay: activate a plan only after its solve time has passed in simulated time;
            ``None`` → same as ``background``.
        parts: human parts the plan avoids (default: all perceived parts).
        predictor: human predictor with ``update_from_view(view, robot)`` and
            ``predict(horizon, dt) -> (horizon+1, n_parts, 3)`` (e.g.
            ``planners.prediction.FeatureModelPredictor``); updated every control step and queried
            at each replan. ``None`` → constant velocity from the current estimate (Section VII-B).
        cfs: :class:`planners.cfs.CFSOptions` fields.
    """

    replan_period: float = 0.05
    replan_deviation: float = 0.05
    ts: float = 0.1
    speed: float = 0.75
    fine_speed: float = 0.5
    max_horizon: int = 30
    margin: float = 0.02
    shield_standoff: bool = True
    approach_allowance: float = 0.0
    approach_envelope: bool = True
    escape_speed: float = 0.5
    prediction_time: float | None = 0.5
    joint_box: tuple | str | None = "default"
    infeasible: str = "hold"
    table_height: float | None = 0.0
    table_clearance: float = 0.01
    vertical_tolerance: float = 0.03
    d_min: float | None = None
    w1: float = 1.0
    w2: float = 1e-3
    kp: float = 25.0
    kd: float = 10.0
    background: bool = False
    model_delay: bool | None = None
    parts: tuple[str, ...] | None = None
    predictor: object | None = None
    cfs: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("replan_period", "ts", "speed", "fine_speed"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ProblemError(f"{name} must be a positive finite number, got {value!r}")
        if int(self.max_horizon) < 2:
            raise ProblemError(f"max_horizon must be ≥ 2, got {self.max_horizon!r}")
        if not self.replan_deviation > 0:
            raise ProblemError(f"replan_deviation must be a positive distance in metres, got {self.replan_deviation!r}")
        for name in ("margin", "approach_allowance"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ProblemError(f"{name} must be a number ≥ 0, got {value!r}")
        if not np.isfinite(self.escape_speed) or self.escape_speed <= 0:
            raise ProblemError(f"escape_speed must be a positive speed in m/s, got {self.escape_speed!r}")
        if self.infeasible not in ("hold", "follow"):
            raise ProblemError(f"infeasible must be 'hold' or 'follow', got {self.infeasible!r}")
        if self.prediction_time is not None and (not np.isfinite(self.prediction_time) or self.prediction_time < 0):
            raise ProblemError(f"prediction_time must be a time ≥ 0 in seconds or None, got {self.prediction_time!r}")
        if self.predictor is not None and not all(
            callable(getattr(self.predictor, m, None)) for m in ("update_from_view", "predict")
        ):
            raise ProblemError(
                f"predictor must have update_from_view(view, robot) and predict(horizon, dt), "
                f"got {type(self.predictor).__name__}"
            )


@dataclass(frozen=True)
class PlanRecord:
    """One long-term plan: when it was requested and activated, and how the solve went.

    ``solve_time`` is the whole long-term step (reference and IK, prediction, problem set-up and
    CFS), the delay a plan waits for; ``cfs_time`` is CFS's own solve time.
    """

    request_time: float
    active_time: float
    phase: int
    horizon: int
    status: str
    feasible: bool
    converged: bool
    iterations: int
    solve_time: float
    cost: float
    cfs_time: float = 0.0


@dataclass
class _Pending:
    request_time: float
    wall_time: float
    phase: int
    future: Future | None = None
    outcome: tuple[PlanResult | None, PhaseReference | None, HumanPrediction | None, str, float,
                   np.ndarray | None] | None = None


class RSISPolicy:
    """CFS long-term planning + trajectory tracking for ``rsis/PickPlace-v0`` (run under SSA).

    Args:
        env: the env (or any wrapper of it, e.g. :class:`shields.SafeSetShield`).
        **options: fields of :class:`RSISOptions`.

    Raises:
        TypeError: ``env`` is not an rsis pick-and-place env.
        ProblemError: bad options.

    Example:
        >>> env = shields.SafeSetShield(gym.make("rsis/PickPlace-v0", human="waypoints"))  # doctest: +SKIP
        >>> policy = RSISPolicy(env)  # doctest: +SKIP
        >>> obs, _ = env.reset(seed=0); action, _ = policy.predict(obs)  # doctest: +SKIP
    """

    def __init__(self, env, **options):
        base = env.unwrapped
        core = getattr(base, "core", None)
        if core is None or getattr(core, "task_name", None) != "pick_place" or not hasattr(base, "controller_view"):
            raise TypeError(f"RSISPolicy needs an rsis/PickPlace env, got {type(base).__name__}")
        unknown = set(options) - set(RSISOptions.__dataclass_fields__)
        if unknown:
            raise ProblemError(
                f"unknown RSISPolicy option(s) {sorted(unknown)}; expected {sorted(RSISOptions.__dataclass_fields__)}"
            )
        self.options = RSISOptions(**options)
        self.env = base
        # The planner owns its own Pinocchio model: the shield uses the env's model concurrently.
        self.robot = RobotModel(core.robot.path)
        self._set_planning_box(self.options.joint_box)
        self.d_min = float(base.d_min if self.options.d_min is None else self.options.d_min)
        #: What the short-term layer enforces (``None``: no shield found, or ``shield_standoff`` off).
        self.standoff = ShieldStandoff.from_env(env) if self.options.shield_standoff else None
        self.cfs = CFS(**self.options.cfs)
        self.tracker = TrajectoryTracker(self.options.kp, self.options.kd)
        self._delay = self.options.background if self.options.model_delay is None else bool(self.options.model_delay)
        self._executor = ThreadPoolExecutor(max_workers=1) if self.options.background else None
        #: Plans made this episode.
        self.records: list[PlanRecord] = []
        self.plan: Plan | None = None
        self.reference: PhaseReference | None = None
        self._reset_state()

    def _set_planning_box(self, box) -> None:
        """The planning joint box ``(lower, upper)``: ``box`` (:attr:`RSISOptions.joint_box`) within the limits."""
        self._full_limits = self.robot.limits
        self._box = (self._full_limits.lower.copy(), self._full_limits.upper.copy())
        if isinstance(box, str):
            if box != "default":
                raise ProblemError(f"joint_box must be 'default', None or (lower, upper), got {box!r}")
            box = PLANNING_BOX.get(self.robot.name)
        if box is None:
            return
        limits = self.robot.limits
        try:
            lo = np.maximum(limits.lower, np.broadcast_to(np.asarray(box[0], dtype=float), limits.lower.shape))
            hi = np.minimum(limits.upper, np.broadcast_to(np.asarray(box[1], dtype=float), limits.upper.shape))
        except (TypeError, ValueError, IndexError):
            raise ProblemError(
                f"joint_box must be (lower, upper) of {self.robot.nq} joints each, got {box!r}"
            ) from None
        if not (lo < hi).all():
            raise ProblemError(f"joint_box leaves no room within the joint limits: lower {lo}, upper {hi}")
        self._box = (lo, hi)

    def _ik_seed(self, goal: np.ndarray) -> np.ndarray:
        """IK initial guess for a goal: the neutral pose turned towards it (the same IK branch at every replan)."""
        seed = self.robot.neutral.copy()
        seed[0] = np.arctan2(goal[1], goal[0])
        return np.clip(seed, *self._box)

    # --- episode bookkeeping ---------------------------------------------------------------------
    def _reset_state(self) -> None:
        self.plan = None
        self.reference = None
        self.prediction: HumanPrediction | None = None
        self._plan_phase: int | None = None
        self._last_request = -np.inf
        self._pending: _Pending | None = None
        self._last_time = -np.inf

    def reset(self) -> None:
        """Forget the plan and the records (call at episode start; ``episode_start`` does it too)."""
        if self._pending is not None and self._pending.future is not None:
            self._pending.future.result()  # let the worker finish; discard its plan
        self._reset_state()
        self.cfs.reset()  # no solver state from the last episode: an episode depends on its seed only
        self.records = []
        if self.options.predictor is not None and callable(getattr(self.options.predictor, "reset", None)):
            self.options.predictor.reset()

    def close(self) -> None:
        """Stop the worker thread."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    # --- the control step --------------------------------------------------------------------
    def predict(self, obs=None, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style action: ``[u/ū (n), suction]`` for the current state of the bound env."""
        from rsis_gym.tasks.pick_place import SUCTION, Phase

        view = self.env.controller_view()
        t = float(view.time)
        if (episode_start is not None and np.any(episode_start)) or t < self._last_time:
            self.reset()
        self._last_time = t
        predictor = self.options.predictor
        if predictor is not None:
            predictor.update_from_view(view, self.env.robot)  # main thread: the env's model
        task = self.env.core.task
        phase = int(task.phase)
        self._poll(t)
        if self._pending is None and (
            self.plan is None or phase != self._plan_phase
            or t - self._last_request >= self.options.replan_period - 1e-9
            or self._deviation(view) > self.options.replan_deviation
        ):
            goal, cone = self._goal(view.q, phase, np.array(task.goal, dtype=float))
            self._request(view, phase, goal, cone)
            self._poll(t)
        scale = np.asarray(self.env.action_scale, dtype=float)[: self.robot.nq]
        if self.plan is None:  # nothing planned yet: hold still
            joints = np.clip(-self.options.kd * view.dq / scale, -1.0, 1.0)
        else:
            joints = self.tracker.action(self.plan, t, view.q, view.dq, scale)
        suction = 1.0 if SUCTION[Phase(phase)] else -1.0
        return np.append(joints, suction).astype(np.float32), state

    # --- long-term planning ------------------------------------------------------------------
    def _goal(self, q: np.ndarray, phase: int, goal: np.ndarray) -> tuple[np.ndarray, bool]:
        """The tool-tip goal to plan for, and whether the tool must stay in the cone above it.

        DESCEND and LOWER end on an object (the workpiece top, the box floor) and start above it.
        While the tool tip is inside the cone above the goal (radius ``vertical_tolerance`` at the
        goal, widening by 0.5 m per metre of height) the plan goes to the goal and keeps the tip
        in that cone (:class:`planners.problem.FrameCone`): avoiding a hand, it backs off upwards
        instead of sweeping sideways over the table, which would push or tip the workpiece (or
        drag the payload through the box wall). A tip outside the cone (the shield pushed it out)
        first returns to the hover point above the goal (the previous phase's goal), and descends
        from there.
        """
        from rsis_gym.tasks.pick_place import HOVER, Phase

        if phase in (Phase.DESCEND, Phase.LOWER):
            tip = self.env.robot.frame_position(q, TOOL_FRAME)  # main thread: the env's model
            allowed = self.options.vertical_tolerance + _CONE_SLOPE * max(float(tip[2] - goal[2]), 0.0)
            if np.linalg.norm(tip[:2] - goal[:2]) > allowed:
                return goal + np.array([0.0, 0.0, HOVER]), False
            return goal, True
        return goal, False

    def _request(self, view: ControllerView, phase: int, goal: np.ndarray, cone: bool = False) -> None:
        predicted = None
        if self.options.predictor is not None:
            predicted = np.array(self.options.predictor.predict(self.options.max_horizon, self.options.ts), dtype=float)
        human = replace(view.human, position=np.array(view.human.position, dtype=float),
                        velocity=np.array(view.human.velocity, dtype=float))  # the worker's own copy
        snapshot = (view.q.copy(), view.dq.copy(), human, view.bounds, view.payload, phase, goal,
                    self._ik_seed(goal), predicted, cone)
        pending = _Pending(float(view.time), time.perf_counter(), phase)
        if self._executor is not None:
            pending.future = self._executor.submit(self._solve, *snapshot)
        else:
            pending.outcome = self._solve(*snapshot)
        self._pending = pending
        self._last_request = float(view.time)

    def _solve(self, q, dq, human, bounds, payload, phase, goal, seed, predicted, cone=False):
        """Reference + prediction + CFS; returns ``(result, reference, prediction, status, seconds, velocity0)``."""
        t0 = time.perf_counter()
        opt = self.options
        try:
            from rsis_gym.tasks.pick_place import Phase

            speed = opt.fine_speed if phase in (Phase.DESCEND, Phase.LOWER) else opt.speed
            # The box, widened to hold the current pose: a plan starts where the arm is (the shield
            # may have pushed it out) and may not leave the box any further.
            lo, hi = self._box
            self.robot.limits = replace(self._full_limits, lower=np.minimum(lo, q), upper=np.maximum(hi, q))
            ref = pick_place_reference(self.robot, q, phase, goal, opt.ts, speed, opt.max_horizon, seed)
            prediction: HumanPrediction | None = None
            if len(human.names) and (opt.parts is None or len(opt.parts)):  # else: no human, no collision rows
                prediction = HumanPrediction.constant_velocity(human, ref.horizon, opt.ts, bounds, opt.parts,
                                                               duration=opt.prediction_time)
            if predicted is not None and prediction is not None:  # the predictor's trajectory, same parts and radii
                keep = [human.names.index(n) for n in prediction.names]
                n_parts = len(human.names)
                if predicted.ndim != 3 or predicted.shape[0] < ref.horizon + 1 or predicted.shape[1] != n_parts:
                    raise ProblemError(
                        f"predictor must return ({ref.horizon + 1}+, {len(human.names)}, 3) positions, "
                        f"got {predicted.shape}"
                    )
                prediction = HumanPrediction(predicted[: ref.horizon + 1, keep], prediction.radius, prediction.names)
            capsules, clearance = None, None
            if prediction is not None and self.standoff is not None:
                capsules, clearance = self._clearance(q, payload, prediction,
                                                      PartBounds.from_estimate(human, prediction.names))
            vmax = self.robot.limits.velocity
            velocity0 = np.clip(dq, -vmax, vmax)
            extra = (FrameCone(self.robot, TOOL_FRAME, goal, opt.vertical_tolerance, _CONE_SLOPE),) if cone else ()
            if opt.table_height is not None:
                extra = (*extra, self._table(q))
            problem = TrajectoryProblem(
                self.robot, ref.trajectory, opt.ts, prediction, d_min=self.d_min, margin=opt.margin,
                clearance=clearance, capsules=capsules, w1=opt.w1, w2=opt.w2, velocity0=velocity0, payload=payload,
                constraints=extra,
            )
            result = self.cfs.solve(problem)
            return result, ref, prediction, result.status, time.perf_counter() - t0, velocity0
        except PlannerError as err:  # e.g. a NaN in the perceived human: keep the previous plan
            return None, None, None, f"error: {err}", time.perf_counter() - t0, None

    def _clearance(self, q: np.ndarray, payload, prediction: HumanPrediction,
                   parts: PartBounds | None = None) -> tuple[tuple[int, ...], np.ndarray]:
        """Capsules and the ``(h, K, P)`` clearance of eq. (22c) that keeps the plan outside the shield's standoff.

        Per step ``q``, capsule ``k`` and part ``i``: the shield's standoff
        :meth:`ShieldStandoff.distance` for the part's predicted approach speed towards the
        capsule (its predicted velocity along the normal from the part to the capsule's closest
        point in the current pose) and the robot approach speed ``approach_allowance``, plus
        ``margin``; never less than ``d_min + margin``. With ``approach_envelope``, at least the
        distance the arm keeps when it closes in from where it is at the fastest speed the shield
        accepts (:meth:`ShieldStandoff.approach_envelope`). Where a part is already closer than that
        the clearance ramps up from the current distance at ``escape_speed``. Capsules only the
        first (vertical) joint moves cannot back away from a hand and keep ``d_min + margin``.
        ``parts``: the parts' own bounds (the articulated body's), as the shield reads them.
        """
        opt = self.options
        assert self.standoff is not None
        kin = self.robot.kinematics(q, np.zeros(self.robot.nq), payload)
        n_caps = self.robot.n_capsules + (payload is not None)
        support = np.asarray(kin.support, dtype=bool)
        caps = np.array([k for k in range(n_caps) if support[k].any()])
        fixed = ~support[caps, 1:].any(axis=1)  # moved by the base joint only
        pos = prediction.position  # (h+1, P, 3)
        h = prediction.horizon
        vel = np.zeros_like(pos)
        vel[1:] = np.diff(pos, axis=0) / opt.ts  # predicted velocity over each step (0 once stopped)
        a = kin.capsules.a[caps][None, :, None]
        b = kin.capsules.b[caps][None, :, None]
        sp_ = segment_point(a, b, pos[1:, None])  # (h, K, P): current pose vs predicted parts
        normal = (sp_.closest - pos[1:, None]) / np.maximum(sp_.distance, 1e-9)[..., None]
        approach = np.einsum("qkpx,qpx->qkp", normal, vel[1:])
        floor = self.d_min + opt.margin
        clearance = np.maximum(self.standoff.distance(approach, opt.approach_allowance, parts) + opt.margin, floor)
        surface = sp_.distance - kin.capsules.radius[caps][None, :, None] - prediction.radius[None, None, :]
        if opt.approach_envelope:
            # Close in no faster than the shield lets the arm come within half the margin of its
            # standoff: the plan then reaches the full margin in finite time (an envelope towards
            # ``standoff + margin`` itself would only creep up to it), and the shield rarely acts.
            half = 0.5 * opt.margin
            clearance = np.maximum(clearance,
                                   self.standoff.approach_envelope(surface - half, approach, opt.ts, parts) + half)
        ramp = np.maximum(surface, floor) + opt.escape_speed * opt.ts * np.arange(1, h + 1)[:, None, None]
        clearance = np.minimum(clearance, ramp)
        clearance[:, fixed] = floor
        return tuple(int(k) for k in caps), clearance

    def _table(self, q: np.ndarray) -> CapsuleAbovePlane:
        """The links (not the payload) above the table by ``table_clearance``, ramping up from where they are now."""
        opt = self.options
        kin = self.robot.kinematics(q, np.zeros(self.robot.nq))
        support = np.asarray(kin.support, dtype=bool)
        caps = [k for k in range(self.robot.n_capsules) if support[k, 1:].any()]  # not the base-only ones
        low = np.stack((kin.capsules.a[caps], kin.capsules.b[caps]), axis=1).reshape(-1, 3)[:, 2]
        now = low - np.repeat(kin.capsules.radius[caps], 2) - float(opt.table_height)  # (2K,)
        steps = np.arange(1, opt.max_horizon + 1)[:, None]
        clearance = np.minimum(opt.table_clearance, now[None] + opt.escape_speed * opt.ts * steps)
        return CapsuleAbovePlane(self.robot, caps, float(opt.table_height), clearance)

    def _deviation(self, view: ControllerView) -> float:
        """Largest distance of a perceived human part from the active plan's prediction [m]."""
        pred, plan = self.prediction, self.plan
        if pred is None or plan is None:
            return 0.0
        s = min(max((float(view.time) - plan.start_time) / plan.ts, 0.0), pred.horizon)
        k = min(int(s), pred.horizon - 1)
        expected = pred.position[k] + (s - k) * (pred.position[k + 1] - pred.position[k])
        idx = [view.human.names.index(n) for n in pred.names] if pred.names else slice(None)
        actual = np.asarray(view.human.position, dtype=float)[idx]
        if actual.shape != expected.shape:
            return np.inf
        return float(np.linalg.norm(actual - expected, axis=-1).max())

    def _poll(self, t: float) -> None:
        """Activate the pending plan if it is computed and (with delay) its solve time has passed."""
        pending = self._pending
        if pending is None:
            return
        if pending.outcome is None:
            fut = pending.future
            assert fut is not None  # no outcome yet: the worker has it
            if not fut.done():
                if t - pending.request_time < time.perf_counter() - pending.wall_time:
                    return  # simulation slower than the wall clock: keep going on the old plan
                fut.result()  # simulation ahead of the wall clock: wait for the planner
            pending.outcome = fut.result()
        result, ref, prediction, status, seconds, velocity0 = pending.outcome
        if self._delay and t + 1e-9 < pending.request_time + seconds:
            return
        self._pending = None
        if result is not None and ref is not None:
            trajectory = result.trajectory
            if not result.feasible and self.options.infeasible == "hold":
                # No iterate met the constraints (e.g. a hand lunging through the predicted path):
                # CFS's last iterate may still run into the hand, so come to rest and leave the
                # evasion to the shield until a plan exists again.
                trajectory = np.repeat(trajectory[:1], trajectory.shape[0], axis=0)
            self.plan = Plan(pending.request_time, self.options.ts, trajectory, velocity0)
            self.reference = ref
            self.prediction = prediction
        self._plan_phase = pending.phase
        self.records.append(PlanRecord(
            request_time=pending.request_time, active_time=t, phase=pending.phase,
            horizon=0 if ref is None else ref.horizon, status=status,
            feasible=bool(result is not None and result.feasible),
            converged=bool(result is not None and result.converged),
            iterations=0 if result is None else result.iterations, solve_time=seconds,
            cost=np.nan if result is None else result.cost, cfs_time=0.0 if result is None else result.solve_time,
        ))

    def summary(self) -> dict:
        """Headline numbers of this episode's plans."""
        recs = self.records
        if not recs:
            return {"plans": 0}
        solve = np.array([r.solve_time for r in recs])
        cfs = np.array([r.cfs_time for r in recs])
        return {
            "plans": len(recs),
            "converged": float(np.mean([r.converged for r in recs])),
            "feasible": float(np.mean([r.feasible for r in recs])),
            "solve_time_median": float(np.median(solve)),
            "solve_time_max": float(solve.max()),
            "cfs_time_median": float(np.median(cfs)),
            "cfs_time_max": float(cfs.max()),
            "iterations_mean": float(np.mean([r.iterations for r in recs])),
            "delay_mean": float(np.mean([r.active_time - r.request_time for r in recs])),
        }
