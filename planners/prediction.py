"""Human-motion prediction: constant velocity and the feature-based reactive model (paper eq. 9).

The robot's internal model of the human (Section III-D) is

    ẋ_H = Σ_j a_j φ_j(x),                                                         (9)

with features φ_j such as "the direction to the robot" and coefficients a_j ∈ ℝ adapted online
by recursive least squares with a forgetting factor (RLS-PAA). Here each human part (hand) has
its own coefficient vector a ∈ ℝ^m, and every feature is a vector field φ_j(x) ∈ ℝ³, so the
model of a part is ẋ = Φ(x) a with Φ = [φ_1 … φ_m] ∈ ℝ^{3×m}. In discrete time, with period
t_s, the velocity over the next period is modelled, v_{k+1} = Φ(x_k) a, and the hand moves with
the world's trapezoidal rule p_{k+1} = p_k + t_s (v_k + v_{k+1}) / 2.

Features (:data:`FEATURES`): ``velocity`` (v, inertia: a = 1 alone is constant velocity),
``approach`` (unit vector toward the closest robot capsule point: a is an approach speed [m/s]),
``home`` (p_home − p, a spring back to where the part started [1/s]) and ``bias_x/y/z``
(constant drift [m/s]).

Uncertainty (Section IV-A, the set Γ_H): every update compares the new measurement with the
one-step prediction made from the previous one and keeps exponentially weighted mean-squared
errors of position and velocity ("estimating the mean squared error in the learning model").
:meth:`HumanPredictor.uncertainty` turns them into a radius: ``confidence`` standard deviations,
growing linearly with the horizon, never more than the human-motion bounds allow (if known);
:meth:`HumanPredictor.estimate` returns a :class:`~rsis_gym.state.HumanEstimate` whose
``uncertainty`` is that radius (plus the measurement's own) — what the shield adds to the part's
radius — and :meth:`HumanPredictor.predict` the predicted positions ``(h + 1, n_parts, 3)`` for the
long-term planner; :class:`HumanPrediction` is what the planner takes: the parts as spheres over
its horizon, from a predictor's positions or from the constant-velocity model directly
(:meth:`HumanPrediction.constant_velocity`, with a stop after ``T_v`` and workspace clipping).

Like the shields, predictors see only what a controller sees: the perceived
:class:`~rsis_gym.state.HumanEstimate` and, for the approach feature, the robot's capsules from
its own kinematics (:func:`robot_segments`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from planners._checks import as_float_array, check_horizon, check_positive, part_index
from planners.errors import ProblemError
from rsis_gym.geometry import segment_point
from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate


class PredictionError(ValueError):
    """Bad input to a predictor (shapes, NaN, parameters) or a prediction before any data."""


# ---------------------------------------------------------------------------------------------
# Recursive least squares with forgetting (RLS-PAA)
class RecursiveLeastSquares:
    """Estimate θ of y = Φ θ + noise online, with forgetting factor λ (RLS-PAA).

    For a measurement y_k ∈ ℝ^r with regressor Φ_k ∈ ℝ^{r×m}:

        e_k = y_k − Φ_k θ_{k−1}                                (a-priori error)
        K_k = F_{k−1} Φ_kᵀ (λ I + Φ_k F_{k−1} Φ_kᵀ)⁻¹
        θ_k = θ_{k−1} + K_k e_k
        F_k = (F_{k−1} − K_k Φ_k F_{k−1}) / λ

    λ = 1 weighs all data alike (ordinary least squares in the limit); λ < 1 forgets with time
    constant ≈ 1 / (1 − λ) samples, so the estimate tracks coefficients that change. Without
    excitation F grows like λ^{−k} in the unexcited directions ("covariance wind-up"); its
    eigenvalues are clipped at ``max_eigenvalue`` (the excited directions are untouched).

    Args:
        n_params: m.
        forgetting: λ ∈ (0, 1].
        initial_covariance: F_0 = initial_covariance · I (large = little trust in θ_0).
        theta0: θ_0 (default 0).
        max_eigenvalue: cap on the eigenvalues of F (default 10 · initial_covariance).

    Raises:
        PredictionError: bad sizes or parameters.
    """

    def __init__(self, n_params: int, forgetting: float = 0.98, initial_covariance: float = 100.0,
                 theta0: Sequence[float] | None = None, max_eigenvalue: float | None = None):
        if int(n_params) != n_params or n_params < 1:
            raise PredictionError(f"n_params must be a positive integer, got {n_params!r}")
        if not (np.isfinite(forgetting) and 0.0 < forgetting <= 1.0):
            raise PredictionError(f"forgetting factor λ must be in (0, 1], got {forgetting!r}")
        if not (np.isfinite(initial_covariance) and initial_covariance > 0):
            raise PredictionError(f"initial_covariance must be a positive number, got {initial_covariance!r}")
        self.n_params = int(n_params)
        self.forgetting = float(forgetting)
        self.initial_covariance = float(initial_covariance)
        self.max_eigenvalue = float(max_eigenvalue) if max_eigenvalue is not None else 10.0 * initial_covariance
        if not (np.isfinite(self.max_eigenvalue) and self.max_eigenvalue > 0):
            raise PredictionError(f"max_eigenvalue must be a positive number, got {max_eigenvalue!r}")
        theta = np.zeros(self.n_params) if theta0 is None else np.asarray(theta0, dtype=float)
        if theta.shape != (self.n_params,) or not np.all(np.isfinite(theta)):
            raise PredictionError(f"theta0 must be {self.n_params} finite numbers, got {theta0!r}")
        self._theta0 = theta.copy()
        self.reset()

    def reset(self) -> None:
        """θ ← θ_0, F ← F_0."""
        self.theta = self._theta0.copy()
        self.covariance = self.initial_covariance * np.eye(self.n_params)
        self.n_updates = 0

    def predict(self, regressor: np.ndarray) -> np.ndarray:
        """Φ θ."""
        return np.asarray(regressor, dtype=float) @ self.theta

    def update(self, regressor: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One RLS-PAA step with Φ ``(r, m)`` (or ``(m,)``) and y ``(r,)`` (or scalar); returns e_k."""
        phi = np.atleast_2d(np.asarray(regressor, dtype=float))
        y = np.atleast_1d(np.asarray(y, dtype=float))
        if phi.shape[1] != self.n_params or y.shape != (phi.shape[0],):
            raise PredictionError(
                f"RLS update needs a regressor (r, {self.n_params}) and y (r,), got {phi.shape} and {y.shape}"
            )
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(y))):
            raise PredictionError("RLS update got NaN or inf in the regressor or the measurement")
        lam, F = self.forgetting, self.covariance
        error = y - phi @ self.theta
        FPt = F @ phi.T
        gain = np.linalg.solve(lam * np.eye(len(y)) + phi @ FPt, FPt.T).T  # F Φᵀ (λI + Φ F Φᵀ)⁻¹
        self.theta = self.theta + gain @ error
        F = (F - gain @ phi @ F) / lam
        F = 0.5 * (F + F.T)
        if np.trace(F) > self.max_eigenvalue:  # trace ≥ λ_max: only then can a clip be needed
            w, V = np.linalg.eigh(F)
            if w[-1] > self.max_eigenvalue:
                F = (V * np.minimum(w, self.max_eigenvalue)) @ V.T
        self.covariance = F
        self.n_updates += 1
        return error


# ---------------------------------------------------------------------------------------------
# Features of eq. 9
class FeatureContext:
    """What features may read besides a part's own state.

    Attributes:
        segments: robot capsule axes ``(a, b)``, each ``(k, 3)`` [m], or ``None``.
        home: ``(n_parts, 3)`` where the parts started [m].
    """

    __slots__ = ("home", "segments")

    def __init__(self, home: np.ndarray, segments: tuple[np.ndarray, np.ndarray] | None = None):
        self.home = home
        self.segments = segments


Feature = Callable[[np.ndarray, np.ndarray, FeatureContext], np.ndarray]


def velocity_feature(p: np.ndarray, v: np.ndarray, ctx: FeatureContext) -> np.ndarray:
    """φ = v: the part keeps moving (a = 1 alone is the constant-velocity model)."""
    return v


def approach_feature(p: np.ndarray, v: np.ndarray, ctx: FeatureContext) -> np.ndarray:
    """φ = unit vector from the part to the closest point of the robot's capsule axes (0 without robot)."""
    if ctx.segments is None:
        return np.zeros_like(p)
    a, b = ctx.segments
    sp = segment_point(a[None, :, :], b[None, :, :], p[:, None, :])  # (n, k)
    idx = np.argmin(sp.distance, axis=1)
    closest = sp.closest[np.arange(len(p)), idx]
    d = closest - p
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)


def home_feature(p: np.ndarray, v: np.ndarray, ctx: FeatureContext) -> np.ndarray:
    """φ = p_home − p: a spring back to the start."""
    return ctx.home - p


def _bias(axis: int) -> Feature:
    def bias(p: np.ndarray, v: np.ndarray, ctx: FeatureContext) -> np.ndarray:
        out = np.zeros_like(p)
        out[:, axis] = 1.0
        return out

    bias.__name__ = f"bias_{'xyz'[axis]}"
    bias.__doc__ = f"φ = e_{'xyz'[axis]}: constant drift along {'xyz'[axis]}."
    return bias


#: Registered features by name.
FEATURES: dict[str, Feature] = {
    "velocity": velocity_feature,
    "approach": approach_feature,
    "home": home_feature,
    "bias_x": _bias(0),
    "bias_y": _bias(1),
    "bias_z": _bias(2),
}


def robot_segments(robot, q: np.ndarray, dq: np.ndarray | None = None, payload=None) -> tuple[np.ndarray, np.ndarray]:
    """The robot's capsule axes ``(a, b)`` from its own kinematics (controller-side, no MuJoCo)."""
    q = np.asarray(q, dtype=float)
    dq = np.zeros_like(q) if dq is None else np.asarray(dq, dtype=float)
    caps = robot.kinematics(q, dq, payload).capsules
    return caps.a, caps.b


# ---------------------------------------------------------------------------------------------
# Predictors
class HumanPredictor(ABC):
    """Common machinery: measurement bookkeeping, error statistics, uncertainty, estimates.

    Subclasses implement :meth:`_next_velocity` (the model's v_{k+1} from state k) and may
    learn in :meth:`_learn`.

    Args:
        dt: control period t_s between updates [s].
        bounds: human-motion bounds; cap the predicted speed and the uncertainty radius.
        confidence: how many RMS errors the uncertainty radius covers (κ).
        error_forgetting: weight β of the old value in the running mean-squared errors.
    """

    def __init__(self, dt: float, bounds: HumanBounds | None = None, confidence: float = 3.0,
                 error_forgetting: float = 0.95):
        if not (np.isfinite(dt) and dt > 0):
            raise PredictionError(f"dt must be a positive period in seconds, got {dt!r}")
        if not (np.isfinite(confidence) and confidence > 0):
            raise PredictionError(f"confidence must be a positive number of RMS errors, got {confidence!r}")
        if not 0.0 <= error_forgetting < 1.0:
            raise PredictionError(f"error_forgetting must be in [0, 1), got {error_forgetting!r}")
        self.dt = float(dt)
        self.bounds = bounds
        self.confidence = float(confidence)
        self.error_forgetting = float(error_forgetting)
        self.reset()

    # --- state ---------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the measurements and error statistics (learned coefficients are kept)."""
        self._last: HumanEstimate | None = None  # None: no measurement yet
        self._ctx = FeatureContext(np.zeros((0, 3)))
        #: Running mean-squared one-step errors per part, position [m²] and velocity [m²/s²].
        self.position_mse = np.zeros(0)
        self.velocity_mse = np.zeros(0)
        self.n_updates = 0

    @property
    def n_parts(self) -> int | None:
        """Number of human parts (``None`` before the first update)."""
        return None if self._last is None else len(self._last.position)

    def update(self, estimate: HumanEstimate, segments: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Take the estimate of this control step (and the robot's capsule axes, for ``approach``).

        Raises:
            PredictionError: wrong shapes, NaN/inf, or a different number of parts than before.
        """
        p, v = _check_estimate(estimate, self.n_parts)
        if segments is not None:
            a, b = (np.asarray(x, dtype=float).reshape(-1, 3) for x in segments)
            if a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
                raise PredictionError(f"segments must be two finite (k, 3) arrays, got {a.shape} and {b.shape}")
            segments = (a, b)
        if self._last is None:
            self._ctx = FeatureContext(p.copy(), segments)
            self._init_errors(len(p))
        else:
            p0, v0 = self._last.position, self._last.velocity
            v_hat = self._next_velocity(p0, v0, self._ctx)
            p_hat = p0 + 0.5 * (v0 + v_hat) * self.dt
            beta = self.error_forgetting
            self.position_mse = beta * self.position_mse + (1 - beta) * np.sum((p - p_hat) ** 2, axis=1)
            self.velocity_mse = beta * self.velocity_mse + (1 - beta) * np.sum((v - v_hat) ** 2, axis=1)
            self._learn(p0, v0, self._ctx, v)
            self._ctx.segments = segments
        self._last = replace(estimate, position=p, velocity=v)
        self.n_updates += 1

    def update_from_view(self, view: ControllerView, robot=None) -> None:
        """:meth:`update` with ``view.human``; with ``robot`` (a RobotModel) also its capsule axes."""
        segments = None if robot is None else robot_segments(robot, view.q, view.dq, view.payload)
        self.update(view.human, segments)

    # --- model hooks ----------------------------------------------------------------------------
    @abstractmethod
    def _next_velocity(self, p: np.ndarray, v: np.ndarray, ctx: FeatureContext, dt: float | None = None) -> np.ndarray:
        """The model's velocity at the next sample for parts at ``p`` with velocity ``v``."""

    def _learn(self, p: np.ndarray, v: np.ndarray, ctx: FeatureContext, v_next: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Adapt the model to the transition (p, v) → v_next (default: nothing to learn)."""

    def _worst_case(self, t: float) -> float:
        """Largest position error after ``t`` seconds the bounds allow (inf without bounds)."""
        if self.bounds is None:
            return np.inf
        return 2.0 * self.bounds.max_speed * t  # true and predicted speeds are both ≤ v_max

    def _init_errors(self, n: int) -> None:
        # Start pessimistic: the worst one-step error the bounds allow (or 0 without bounds).
        w = self._worst_case(self.dt)
        w = 0.0 if not np.isfinite(w) else w / self.confidence
        self.position_mse = np.full(n, w**2)
        self.velocity_mse = np.full(n, (w / self.dt) ** 2)

    # --- outputs --------------------------------------------------------------------------------
    def _require_data(self) -> HumanEstimate:
        if self._last is None:
            raise PredictionError(f"{type(self).__name__} has no measurement yet; call update(estimate) first")
        return self._last

    def predict(self, horizon: int, dt: float | None = None) -> np.ndarray:
        """Predicted positions ``(horizon + 1, n_parts, 3)`` [m] at t, t + dt, …; row 0 is the last measurement.

        Args:
            horizon: number of steps h ≥ 0.
            dt: step [s] (default: the control period).
        """
        return self._rollout(horizon, dt)[0]

    def predict_velocity(self, horizon: int, dt: float | None = None) -> np.ndarray:
        """Predicted velocities ``(horizon + 1, n_parts, 3)`` [m/s], same samples as :meth:`predict`."""
        return self._rollout(horizon, dt)[1]

    def _rollout(self, horizon: int, dt: float | None) -> tuple[np.ndarray, np.ndarray]:
        last = self._require_data()
        if int(horizon) != horizon or horizon < 0:
            raise PredictionError(f"horizon must be an integer ≥ 0, got {horizon!r}")
        dt = self.dt if dt is None else float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise PredictionError(f"dt must be a positive step in seconds, got {dt!r}")
        n = len(last.position)
        pos = np.empty((int(horizon) + 1, n, 3))
        vel = np.empty_like(pos)
        pos[0], vel[0] = last.position, last.velocity
        for i in range(int(horizon)):
            v1 = self._cap_speed(self._next_velocity(pos[i], vel[i], self._ctx, dt))
            vel[i + 1] = v1
            pos[i + 1] = pos[i] + 0.5 * (vel[i] + v1) * dt
        return pos, vel

    def _cap_speed(self, v: np.ndarray) -> np.ndarray:
        if self.bounds is None:
            return v
        norm = np.linalg.norm(v, axis=1, keepdims=True)
        return v * np.minimum(1.0, self.bounds.max_speed / np.maximum(norm, 1e-12))

    def uncertainty(self, horizon: int = 1, dt: float | None = None) -> np.ndarray:
        """Radius ``(n_parts,)`` [m] of Γ_H around the prediction ``horizon`` steps ahead.

        κ·RMS(one-step position error)·h, at most the bounds' worst case, plus the measurement's
        own uncertainty.
        """
        last = self._require_data()
        if int(horizon) != horizon or horizon < 0:
            raise PredictionError(f"horizon must be an integer ≥ 0, got {horizon!r}")
        dt = self.dt if dt is None else float(dt)
        h = int(horizon) * dt / self.dt
        radius = np.minimum(self.confidence * np.sqrt(self.position_mse) * h, self._worst_case(int(horizon) * dt))
        measured = last.uncertainty if len(last.uncertainty) == len(radius) else np.zeros_like(radius)
        return measured + radius

    def velocity_set(self) -> tuple[np.ndarray, np.ndarray]:
        """Γ̇_H as a ball per part: centre v̂_{k+1} ``(n_parts, 3)`` and radius κ·RMS(velocity error) [m/s]."""
        last = self._require_data()
        v_hat = self._cap_speed(self._next_velocity(last.position, last.velocity, self._ctx))
        return v_hat, self.confidence * np.sqrt(self.velocity_mse)

    def estimate(self, horizon: int = 1) -> HumanEstimate:
        """The human ``horizon`` steps ahead as a :class:`HumanEstimate` whose ``uncertainty`` is Γ_H's radius.

        ``horizon = 1`` is what a shield evaluating the next control period should take; pass it
        as ``dataclasses.replace(view, human=predictor.estimate())``.
        """
        last = self._require_data()
        pos, vel = self._rollout(horizon, None)
        return replace(last, position=pos[-1], velocity=vel[-1], uncertainty=self.uncertainty(horizon))


class ConstantVelocityPredictor(HumanPredictor):
    """p(t + τ) = p(t) + v(t) τ: the baseline predictor (no learning).

    Its worst-case error under the bounds is ½ a_max τ² (and at most 2 v_max τ).
    """

    def _next_velocity(self, p, v, ctx, dt=None):
        return v

    def _worst_case(self, t: float) -> float:
        if self.bounds is None:
            return np.inf
        return min(0.5 * self.bounds.max_acceleration * t * t, 2.0 * self.bounds.max_speed * t)


class FeatureModelPredictor(HumanPredictor):
    """The feature-based reactive model ẋ_H = Σ_j a_j φ_j(x) (eq. 9), adapted online by RLS-PAA.

    One :class:`RecursiveLeastSquares` per part estimates a ∈ ℝ^m from the transitions
    (x_k → v_{k+1}), starting from ``initial`` (default: 1 for ``velocity``, 0 otherwise, i.e.
    constant velocity).

    Args:
        dt: control period [s].
        features: names of :data:`FEATURES` or ``(name, callable)`` pairs.
        forgetting: RLS forgetting factor λ.
        initial: initial coefficients ``(m,)`` (shared by all parts).
        initial_covariance: RLS F_0 scale.
        bounds, confidence, error_forgetting: see :class:`HumanPredictor`.
    """

    def __init__(self, dt: float, features: Sequence[str | tuple[str, Feature]] = ("velocity", "approach", "home"),
                 forgetting: float = 0.98, initial: Sequence[float] | None = None, initial_covariance: float = 10.0,
                 bounds: HumanBounds | None = None, confidence: float = 3.0, error_forgetting: float = 0.95):
        names, funcs = [], []
        for f in features:
            if isinstance(f, str):
                if f not in FEATURES:
                    raise PredictionError(f"unknown feature {f!r}; expected one of {sorted(FEATURES)} or (name, fn)")
                names.append(f)
                funcs.append(FEATURES[f])
            elif isinstance(f, tuple) and len(f) == 2 and callable(f[1]):
                names.append(str(f[0]))
                funcs.append(f[1])
            else:
                raise PredictionError(f"a feature must be a name or a (name, callable) pair, got {f!r}")
        if not names:
            raise PredictionError("FeatureModelPredictor needs at least one feature")
        self.feature_names = tuple(names)
        self._features = tuple(funcs)
        m = len(names)
        if initial is None:
            initial = [1.0 if n == "velocity" else 0.0 for n in names]
        theta0 = np.asarray(initial, dtype=float)
        if theta0.shape != (m,):
            raise PredictionError(f"initial must have one coefficient per feature ({m}), got shape {theta0.shape}")
        self.forgetting, self.initial, self.initial_covariance = forgetting, theta0, initial_covariance
        RecursiveLeastSquares(m, forgetting, initial_covariance, initial)  # validate the RLS parameters now
        self._rls: list[RecursiveLeastSquares] = []
        super().__init__(dt, bounds, confidence, error_forgetting)

    def reset(self, coefficients: bool = False) -> None:
        """Forget measurements and errors; with ``coefficients`` also the learned a."""
        super().reset()
        if coefficients:
            self._rls = []

    @property
    def coefficients(self) -> np.ndarray:
        """Learned a ``(n_parts, m)`` (the initial ones before any data)."""
        if not self._rls:
            return self.initial[None, :].copy()
        return np.array([r.theta for r in self._rls])

    def regressor(self, p: np.ndarray, v: np.ndarray, ctx: FeatureContext) -> np.ndarray:
        """Φ ``(n_parts, 3, m)``: column j is φ_j of each part."""
        return np.stack([f(p, v, ctx) for f in self._features], axis=-1)

    def _next_velocity(self, p, v, ctx, dt=None):
        phi = self.regressor(p, v, ctx)
        coef = self.coefficients
        if len(coef) != len(p):
            coef = np.broadcast_to(coef[:1], (len(p), coef.shape[1]))
        return np.einsum("nij,nj->ni", phi, coef)

    def _learn(self, p, v, ctx, v_next):
        if len(self._rls) != len(p):
            m = len(self.feature_names)
            self._rls = [RecursiveLeastSquares(m, self.forgetting, self.initial_covariance, self.initial)
                         for _ in range(len(p))]
        phi = self.regressor(p, v, ctx)
        for rls, regressor, y in zip(self._rls, phi, v_next):
            rls.update(regressor, y)


def _check_estimate(estimate: HumanEstimate, n_parts: int | None) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(estimate, HumanEstimate):
        raise PredictionError(f"expected a rsis_gym.state.HumanEstimate, got {type(estimate).__name__}")
    p = np.asarray(estimate.position, dtype=float)
    v = np.asarray(estimate.velocity, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or v.shape != p.shape:
        raise PredictionError(f"estimate position and velocity must both be (n_parts, 3), got {p.shape} and {v.shape}")
    if n_parts is not None and len(p) != n_parts:
        raise PredictionError(f"the predictor tracks {n_parts} parts, the estimate has {len(p)}; call reset() first")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
        raise PredictionError("the human estimate contains NaN or inf")
    return p, v


# ---------------------------------------------------------------------------------------------
# The planner's input: predicted parts as spheres over the horizon
@dataclass(frozen=True, eq=False)
class HumanPrediction:
    """Predicted human parts over the horizon, as spheres (Section III-C "rough estimation").

    Attributes:
        position: ``(h+1, n_parts, 3)`` sphere centres at ``t_0 + q t_s`` in [m].
        radius: ``(n_parts,)`` sphere radii in [m].
        names: part names (optional, for diagnostics).

    Raises:
        ProblemError: wrong shapes, NaN/inf or negative radii.
    """

    position: np.ndarray
    radius: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self):
        pos = as_float_array(self.position, "HumanPrediction.position")
        if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or pos.shape[1] < 1:
            raise ProblemError(f"HumanPrediction.position must have shape (h+1, n_parts, 3), got {pos.shape}")
        bad = ~np.isfinite(pos).all(axis=(1, 2))
        if bad.any():
            raise ProblemError(
                f"HumanPrediction.position must be finite, got NaN/inf at steps {np.flatnonzero(bad).tolist()}"
            )
        rad = as_float_array(self.radius, "HumanPrediction.radius").reshape(-1)
        if rad.shape != (pos.shape[1],):
            raise ProblemError(f"HumanPrediction.radius must have shape ({pos.shape[1]},), got {rad.shape}")
        if not (np.isfinite(rad).all() and (rad >= 0).all()):
            raise ProblemError(f"HumanPrediction.radius must be finite and ≥ 0, got {rad}")
        if self.names and len(self.names) != pos.shape[1]:
            raise ProblemError(f"HumanPrediction.names must name {pos.shape[1]} parts, got {len(self.names)}")
        pos.flags.writeable = False
        rad.flags.writeable = False
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "radius", rad)

    @property
    def horizon(self) -> int:
        """``h``: the prediction covers steps ``0…h``."""
        return self.position.shape[0] - 1

    @classmethod
    def constant_velocity(
        cls,
        human: HumanEstimate,
        horizon: int,
        ts: float,
        bounds: HumanBounds | None = None,
        parts: Sequence[str] | None = None,
        duration: float | None = None,
    ) -> HumanPrediction:
        """Constant-velocity prediction ``p^q = p + min(q t_s, T_v) ṗ`` (Section VII-B, "constant speed").

        Args:
            human: the current estimate (positions, velocities, radii, uncertainty).
            horizon: ``h`` (number of steps after the current one).
            ts: sampling time ``t_s`` [s].
            bounds: if given, predictions are clipped to the human workspace box.
            parts: names of the parts to keep (default all).
            duration: ``T_v`` [s], how long the parts keep their velocity before they stop (a hand
                reaches somewhere and stays); ``None`` = the whole horizon (the paper's model).

        Returns:
            The prediction; radii include the estimate's uncertainty.
        """
        h = check_horizon(horizon)
        ts = check_positive(ts, "ts")
        keep = list(range(len(human.names))) if parts is None else [part_index(human, p) for p in parts]
        pos = np.asarray(human.position, dtype=float)[keep]
        vel = np.asarray(human.velocity, dtype=float)[keep]
        for name, arr in (("position", pos), ("velocity", vel)):
            if not np.isfinite(arr).all():
                raise ProblemError(f"human {name} must be finite, got {arr.tolist()}")
        steps = np.arange(h + 1)[:, None, None] * ts
        if duration is not None:
            if not np.isfinite(duration) or duration < 0:
                raise ProblemError(f"duration must be a time ≥ 0 in seconds or None, got {duration!r}")
            steps = np.minimum(steps, float(duration))
        traj = pos[None] + steps * vel[None]
        if bounds is not None:
            traj = np.clip(traj, bounds.workspace_low, bounds.workspace_high)
        radius = np.asarray(human.radius, dtype=float)[keep]
        unc = np.asarray(human.uncertainty, dtype=float)
        if unc.size:
            radius = radius + unc[keep]
        return cls(traj, radius, tuple(human.names[i] for i in keep))

    @classmethod
    def static(cls, position: np.ndarray, radius: np.ndarray | float, horizon: int) -> HumanPrediction:
        """Parts that stay at ``position`` (``(n_parts, 3)``) for the whole horizon."""
        h = check_horizon(horizon)
        pos = as_float_array(position, "position").reshape(-1, 3)
        rad = np.broadcast_to(np.asarray(radius, dtype=float), (pos.shape[0],)).copy()
        return cls(np.repeat(pos[None], h + 1, axis=0), rad)
