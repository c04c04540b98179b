"""The parallel planner of RSIS (paper Section III-C, Fig. 4–5) for ``rsis/PickPlace-v0``.

Two layers run at two rates:

- *long term, efficiency oriented*: every ``replan_period`` (and whenever the task phase
  changes) CFS solves the trajectory problem (eq. 22) from the current state towards the phase's
  ending pose (:func:`planners.reference.pick_place_reference`) against a constant-velocity
  prediction of the human, with an extra long-term ``margin`` on ``d_min``;
- *every control step*: a tracking controller (:class:`planners.TrajectoryTracker`) turns the
  current plan into a joint-acceleration reference. Run the policy under
  :class:`shields.SafeSetShield`, which is the short-term, safety-oriented layer (SSA) that
  monitors that reference and modifies it when the human deviates from the prediction.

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
from planners.problem import HumanPrediction, PlannerError, PlanResult, ProblemError, TrajectoryProblem
from planners.reference import PhaseReference, pick_place_reference
from planners.tracking import Plan, TrajectoryTracker
from rsis_gym.robot import RobotModel
from rsis_gym.state import ControllerView


@dataclass(frozen=True)
class RSISOptions:
    """Options of :class:`RSISPolicy`.

    Attributes:
        replan_period: long-term replanning period [s] (also on every phase change).
        replan_deviation: also replan when a human part is this far from where the current plan's
            prediction put it [m] (Fig. 5: the old plan is overwritten when it no longer fits);
            ``inf`` disables the trigger.
        ts: planning sampling time ``t_s`` [s].
        speed: end-point speed for the reference duration [m/s] (Section VII-B).
        max_horizon: largest planning horizon ``h``.
        margin: long-term margin added to ``d_min`` [m] (Section III-C).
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

    replan_period: float = 0.2
    replan_deviation: float = 0.05
    ts: float = 0.1
    speed: float = 0.25
    max_horizon: int = 30
    margin: float = 0.05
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
        for name in ("replan_period", "ts", "speed"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ProblemError(f"{name} must be a positive finite number, got {value!r}")
        if int(self.max_horizon) < 2:
            raise ProblemError(f"max_horizon must be ≥ 2, got {self.max_horizon!r}")
        if not self.replan_deviation > 0:
            raise ProblemError(f"replan_deviation must be a positive distance in metres, got {self.replan_deviation!r}")
        if not np.isfinite(self.margin) or self.margin < 0:
            raise ProblemError(f"margin must be a distance ≥ 0 in metres, got {self.margin!r}")
        if self.predictor is not None and not all(
            callable(getattr(self.predictor, m, None)) for m in ("update_from_view", "predict")
        ):
            raise ProblemError(
                f"predictor must have update_from_view(view, robot) and predict(horizon, dt), "
                f"got {type(self.predictor).__name__}"
            )


@dataclass(frozen=True)
class PlanRecord:
    """One long-term plan: when it was requested and activated, and how the solve went."""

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


@dataclass
class _Pending:
    request_time: float
    wall_time: float
    phase: int
    future: Future | None = None
    outcome: tuple[PlanResult | None, PhaseReference | None, HumanPrediction | None, str, float] | None = None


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
        self.d_min = float(base.d_min if self.options.d_min is None else self.options.d_min)
        self.cfs = CFS(**self.options.cfs)
        self.tracker = TrajectoryTracker(self.options.kp, self.options.kd)
        self._delay = self.options.background if self.options.model_delay is None else bool(self.options.model_delay)
        self._executor = ThreadPoolExecutor(max_workers=1) if self.options.background else None
        #: Plans made this episode.
        self.records: list[PlanRecord] = []
        self.plan: Plan | None = None
        self.reference: PhaseReference | None = None
        self._reset_state()

    # --- episode bookkeeping ---------------------------------------------------------------------
    def _reset_state(self) -> None:
        self.plan = None
        self.reference = None
        self.prediction: HumanPrediction | None = None
        self._plan_phase: int | None = None
        self._last_request = -np.inf
        self._pending: _Pending | None = None
        self._goal_seed: np.ndarray | None = None
        self._last_time = -np.inf

    def reset(self) -> None:
        """Forget the plan and the records (call at episode start; ``episode_start`` does it too)."""
        if self._pending is not None and self._pending.future is not None:
            self._pending.future.result()  # let the worker finish; discard its plan
        self._reset_state()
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
            self._request(view, phase, np.array(task.goal, dtype=float))
            self._poll(t)
        scale = np.asarray(self.env.action_scale, dtype=float)[: self.robot.nq]
        if self.plan is None:  # nothing planned yet: hold still
            joints = np.clip(-self.options.kd * view.dq / scale, -1.0, 1.0)
        else:
            joints = self.tracker.action(self.plan, t, view.q, view.dq, scale)
        suction = 1.0 if SUCTION[Phase(phase)] else -1.0
        return np.append(joints, suction).astype(np.float32), state

    # --- long-term planning ------------------------------------------------------------------
    def _request(self, view: ControllerView, phase: int, goal: np.ndarray) -> None:
        predicted = None
        if self.options.predictor is not None:
            predicted = np.array(self.options.predictor.predict(self.options.max_horizon, self.options.ts), dtype=float)
        human = replace(view.human, position=np.array(view.human.position, dtype=float),
                        velocity=np.array(view.human.velocity, dtype=float))  # the worker's own copy
        snapshot = (view.q.copy(), view.dq.copy(), human, view.bounds, view.payload, phase, goal,
                    None if self._goal_seed is None else self._goal_seed.copy(), predicted)
        pending = _Pending(float(view.time), time.perf_counter(), phase)
        if self._executor is not None:
            pending.future = self._executor.submit(self._solve, *snapshot)
        else:
            pending.outcome = self._solve(*snapshot)
        self._pending = pending
        self._last_request = float(view.time)

    def _solve(self, q, dq, human, bounds, payload, phase, goal, seed, predicted):
        """Reference + prediction + CFS; returns ``(result, reference, prediction, status, seconds)``."""
        t0 = time.perf_counter()
        opt = self.options
        try:
            ref = pick_place_reference(self.robot, q, phase, goal, opt.ts, opt.speed, opt.max_horizon, seed)
            prediction: HumanPrediction | None = None
            if len(human.names) and (opt.parts is None or len(opt.parts)):  # else: no human, no collision rows
                prediction = HumanPrediction.constant_velocity(human, ref.horizon, opt.ts, bounds, opt.parts)
            if predicted is not None and prediction is not None:  # the predictor's trajectory, same parts and radii
                keep = [human.names.index(n) for n in prediction.names]
                n_parts = len(human.names)
                if predicted.ndim != 3 or predicted.shape[0] < ref.horizon + 1 or predicted.shape[1] != n_parts:
                    raise ProblemError(
                        f"predictor must return ({ref.horizon + 1}+, {len(human.names)}, 3) positions, "
                        f"got {predicted.shape}"
                    )
                prediction = HumanPrediction(predicted[: ref.horizon + 1, keep], prediction.radius, prediction.names)
            vmax = self.robot.limits.velocity
            problem = TrajectoryProblem(
                self.robot, ref.trajectory, opt.ts, prediction, d_min=self.d_min, margin=opt.margin,
                w1=opt.w1, w2=opt.w2, velocity0=np.clip(dq, -vmax, vmax), payload=payload,
            )
            result = self.cfs.solve(problem)
            return result, ref, prediction, result.status, time.perf_counter() - t0
        except PlannerError as err:  # e.g. a NaN in the perceived human: keep the previous plan
            return None, None, None, f"error: {err}", time.perf_counter() - t0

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
        result, ref, prediction, status, seconds = pending.outcome
        if self._delay and t + 1e-9 < pending.request_time + seconds:
            return
        self._pending = None
        if result is not None and ref is not None:
            self.plan = Plan(pending.request_time, self.options.ts, result.trajectory)
            self.reference = ref
            self.prediction = prediction
            self._goal_seed = ref.goal_q
        self._plan_phase = pending.phase
        self.records.append(PlanRecord(
            request_time=pending.request_time, active_time=t, phase=pending.phase,
            horizon=0 if ref is None else ref.horizon, status=status,
            feasible=bool(result is not None and result.feasible),
            converged=bool(result is not None and result.converged),
            iterations=0 if result is None else result.iterations, solve_time=seconds,
            cost=np.nan if result is None else result.cost,
        ))

    def summary(self) -> dict:
        """Headline numbers of this episode's plans."""
        recs = self.records
        if not recs:
            return {"plans": 0}
        solve = np.array([r.solve_time for r in recs])
        return {
            "plans": len(recs),
            "converged": float(np.mean([r.converged for r in recs])),
            "feasible": float(np.mean([r.feasible for r in recs])),
            "solve_time_median": float(np.median(solve)),
            "solve_time_max": float(solve.max()),
            "iterations_mean": float(np.mean([r.iterations for r in recs])),
            "delay_mean": float(np.mean([r.active_time - r.request_time for r in recs])),
        }
