"""Human-motion prediction: RLS-PAA (eq. 9) recovers and tracks coefficients; CV; uncertainty; bad input."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401 - registers the envs
from planners.prediction import (
    FEATURES,
    ConstantVelocityPredictor,
    FeatureContext,
    FeatureModelPredictor,
    PredictionError,
    RecursiveLeastSquares,
    robot_segments,
)
from rsis_gym.state import HumanBounds, HumanEstimate

NAMES = ("human/left_hand", "human/right_hand")
RADIUS = np.array([0.05, 0.05])
DT = 0.05


def _est(p, v, uncertainty=None):
    return HumanEstimate(NAMES[: len(p)], np.array(p, float), np.array(v, float), RADIUS[: len(p)],
                         np.zeros(len(p)) if uncertainty is None else np.asarray(uncertainty, float))


# --- RLS-PAA ---------------------------------------------------------------------------------------
def test_rls_recovers_the_coefficients_of_a_linear_model():
    rng = np.random.default_rng(0)
    a_true = np.array([0.8, -0.3, 1.5, 0.2])
    rls = RecursiveLeastSquares(4, forgetting=1.0)
    for _ in range(200):
        phi = rng.normal(size=(3, 4))
        rls.update(phi, phi @ a_true + 0.01 * rng.normal(size=3))
    np.testing.assert_allclose(rls.theta, a_true, atol=5e-3)
    # Scalar measurements work too (r = 1).
    scalar = RecursiveLeastSquares(4, forgetting=1.0)
    for _ in range(200):
        phi = rng.normal(size=4)
        scalar.update(phi, phi @ a_true)
    np.testing.assert_allclose(scalar.theta, a_true, atol=1e-3)  # F_0 = 100 I: a small prior bias


def test_forgetting_tracks_a_change_of_coefficients_and_no_forgetting_lags():
    rng = np.random.default_rng(1)
    a1, a2 = np.array([1.0, 0.5, -0.2]), np.array([0.4, 1.2, 0.3])
    tracking, frozen = RecursiveLeastSquares(3, forgetting=0.9), RecursiveLeastSquares(3, forgetting=1.0)
    for k in range(600):
        a = a1 if k < 300 else a2
        phi = rng.normal(size=(3, 3))
        y = phi @ a + 0.01 * rng.normal(size=3)
        tracking.update(phi, y)
        frozen.update(phi, y)
        if k == 299:
            np.testing.assert_allclose(tracking.theta, a1, atol=0.02)
    np.testing.assert_allclose(tracking.theta, a2, atol=0.02)  # tracked within 300 samples
    assert np.abs(frozen.theta - a2).max() > 0.2  # plain least squares averages the two regimes


def test_covariance_stays_bounded_without_excitation():
    rls = RecursiveLeastSquares(3, forgetting=0.9, initial_covariance=1.0)
    for _ in range(500):
        rls.update(np.array([[1.0, 0.0, 0.0]]), np.array([2.0]))  # only θ_0 is excited
    assert np.linalg.eigvalsh(rls.covariance).max() <= rls.max_eigenvalue * (1 + 1e-9)
    assert rls.theta[0] == pytest.approx(2.0, abs=1e-9)  # the excited direction still adapts
    assert np.all(np.isfinite(rls.covariance))


def test_rls_bad_input():
    with pytest.raises(PredictionError, match=r"forgetting factor λ must be in \(0, 1\], got 1.5"):
        RecursiveLeastSquares(3, forgetting=1.5)
    with pytest.raises(PredictionError, match="forgetting factor"):
        RecursiveLeastSquares(3, forgetting=0.0)
    with pytest.raises(PredictionError, match="n_params must be a positive integer"):
        RecursiveLeastSquares(0)
    with pytest.raises(PredictionError, match="theta0 must be 3 finite numbers"):
        RecursiveLeastSquares(3, theta0=[1.0, 2.0])
    rls = RecursiveLeastSquares(3)
    with pytest.raises(PredictionError, match=r"regressor \(r, 3\) and y \(r,\), got \(3, 2\) and \(3,\)"):
        rls.update(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(PredictionError, match="NaN or inf"):
        rls.update(np.full((3, 3), np.nan), np.zeros(3))


# --- the feature model of eq. 9 on data it can explain ------------------------------------------------
SEGMENTS = (np.array([[0.0, 0.0, 0.3], [0.3, 0.0, 0.6]]), np.array([[0.3, 0.0, 0.6], [0.6, 0.0, 0.5]]))


def _feature_rollout(predictor, coefficients, steps, noise=0.01, seed=0, change_at=None, changed=None):
    """Hands moving by v_{k+1} = Φ(x_k) a (+ noise); feeds ``predictor`` every step."""
    rng = np.random.default_rng(seed)
    p = np.array([[1.0, 0.5, 0.6], [0.9, -0.5, 0.7]])
    v = np.zeros((2, 3))
    ctx = FeatureContext(p.copy(), SEGMENTS)
    model = FeatureModelPredictor(DT, features=predictor.feature_names) if hasattr(predictor, "feature_names") \
        else FeatureModelPredictor(DT)
    for k in range(steps):
        predictor.update(_est(p, v), SEGMENTS)
        a = changed if change_at is not None and k >= change_at else coefficients
        v1 = np.einsum("nij,j->ni", model.regressor(p, v, ctx), a) + noise * rng.normal(size=(2, 3))
        p, v = p + 0.5 * (v + v1) * DT, v1
    return predictor


def test_feature_model_recovers_the_coefficients_of_eq_9():
    a = np.array([0.9, 0.3, 0.5])  # velocity, approach [m/s], home [1/s]
    pred = _feature_rollout(FeatureModelPredictor(DT, forgetting=1.0), a, 300)
    np.testing.assert_allclose(pred.coefficients, np.broadcast_to(a, (2, 3)), atol=0.05)


def test_feature_model_tracks_a_change_of_coefficients():
    a1, a2 = np.array([0.9, 0.3, 0.5]), np.array([0.7, 0.6, 0.2])
    pred = _feature_rollout(FeatureModelPredictor(DT, forgetting=0.95), a1, 400, change_at=200, changed=a2)
    np.testing.assert_allclose(pred.coefficients, np.broadcast_to(a2, (2, 3)), atol=0.06)


def test_learned_model_predicts_better_than_constant_velocity_and_knows_it():
    a = np.array([0.9, 0.4, 0.5])
    bounds = HumanBounds()
    fm = _feature_rollout(FeatureModelPredictor(DT, bounds=bounds), a, 300, noise=0.005)
    cv = _feature_rollout(ConstantVelocityPredictor(DT, bounds=bounds), a, 300, noise=0.005)
    assert np.all(fm.position_mse < 0.1 * cv.position_mse)
    assert np.all(fm.uncertainty(1) < cv.uncertainty(1))


# --- constant velocity, outputs -------------------------------------------------------------------------
def test_constant_velocity_prediction_is_exact_for_constant_velocity_motion():
    cv = ConstantVelocityPredictor(DT, bounds=HumanBounds())
    v = np.array([[0.3, -0.1, 0.0], [0.0, 0.2, 0.1]])
    p0 = np.array([[1.0, 0.5, 0.6], [0.9, -0.5, 0.7]])
    for k in range(100):
        cv.update(_est(p0 + v * k * DT, v))
    out = cv.predict(10)
    assert out.shape == (11, 2, 3)
    t = np.arange(11)[:, None, None] * DT
    np.testing.assert_allclose(out, p0 + v * 99 * DT + v * t, atol=1e-12)
    np.testing.assert_allclose(cv.predict(4, dt=0.1)[-1], p0 + v * 99 * DT + v * 0.4, atol=1e-12)
    np.testing.assert_allclose(cv.predict_velocity(3), np.broadcast_to(v, (4, 2, 3)))
    assert cv.uncertainty(1).max() < 1e-3  # the error statistics decayed to ~0


def test_uncertainty_starts_at_the_worst_case_and_is_capped_by_the_bounds():
    bounds = HumanBounds(max_speed=1.6, max_acceleration=6.0)
    cv = ConstantVelocityPredictor(DT, bounds=bounds, confidence=3.0)
    cv.update(_est(np.ones((2, 3)), np.zeros((2, 3)), uncertainty=[0.01, 0.02]))
    worst = 0.5 * 6.0 * DT**2
    np.testing.assert_allclose(cv.uncertainty(1), np.array([0.01, 0.02]) + worst)
    np.testing.assert_allclose(cv.uncertainty(0), [0.01, 0.02])  # measurement's own only
    # Long horizons never exceed what the bounds allow.
    h = 40
    assert np.all(cv.uncertainty(h) <= np.array([0.01, 0.02]) + min(0.5 * 6 * (h * DT) ** 2, 2 * 1.6 * h * DT) + 1e-12)
    # The predicted speed is capped by the bounds too.
    fm = FeatureModelPredictor(DT, features=("velocity",), initial=[3.0], bounds=bounds)
    fm.update(_est(np.ones((2, 3)), np.full((2, 3), 0.5)))
    assert np.linalg.norm(fm.predict_velocity(5), axis=-1).max() <= 1.6 + 1e-12


def test_estimate_feeds_the_shield_as_its_uncertainty_set():
    """The predictor's Γ_H radius goes through HumanEstimate.uncertainty into the SSA's distances."""
    import shields

    env = gym.make("rsis/NeutralHold-v0", human="approach")
    base = env.unwrapped
    env.reset(seed=0)
    pred = FeatureModelPredictor(base.control_dt, bounds=base.core.bounds)
    for _ in range(30):
        env.step(np.zeros(6, np.float32))
        pred.update_from_view(base.controller_view(), base.robot)
    view = base.controller_view()
    est = pred.estimate(horizon=1)
    assert est.position.shape == (2, 3) and np.all(est.uncertainty > 0)
    np.testing.assert_allclose(est.position, pred.predict(1)[-1])
    shield = shields.SafeSetAlgorithm(base.robot, d_min=base.d_min)
    u = np.zeros(base.robot.nq)
    _, exact = shield.filter(view, u)
    wide = replace(est, position=view.human.position, uncertainty=est.uncertainty + 0.1)
    _, guarded = shield.filter(replace(view, human=wide), u)
    assert guarded.min_distance < exact.min_distance - 0.09  # the radius is subtracted from the distances


def test_approach_feature_points_at_the_robot():
    env = gym.make("rsis/NeutralHold-v0")
    base = env.unwrapped
    env.reset(seed=0)
    view = base.controller_view()
    a, b = robot_segments(base.robot, view.q, view.dq)
    assert a.shape == b.shape == (base.robot.n_capsules, 3)
    p = view.human.position
    phi = FEATURES["approach"](p, np.zeros_like(p), FeatureContext(p, (a, b)))
    np.testing.assert_allclose(np.linalg.norm(phi, axis=1), 1.0)
    # One small step along φ brings each hand closer to the robot's capsule axes.
    from rsis_gym.geometry import segment_point

    def dist(x):
        return segment_point(a[None], b[None], x[:, None]).distance.min(axis=1)

    assert np.all(dist(p + 0.01 * phi) < dist(p) - 0.009)
    assert np.all(FEATURES["approach"](p, p, FeatureContext(p)) == 0)  # no robot: no pull


# --- bad input -----------------------------------------------------------------------------------------
def test_predictor_bad_input():
    cv = ConstantVelocityPredictor(DT)
    with pytest.raises(PredictionError, match="no measurement yet; call update"):
        cv.predict(3)
    with pytest.raises(PredictionError, match=r"must both be \(n_parts, 3\), got \(2, 2\) and \(2, 3\)"):
        cv.update(HumanEstimate(NAMES, np.zeros((2, 2)), np.zeros((2, 3)), RADIUS))
    with pytest.raises(PredictionError, match="NaN or inf"):
        cv.update(_est([[np.nan, 0, 0], [0, 0, 0]], np.zeros((2, 3))))
    with pytest.raises(PredictionError, match="expected a rsis_gym.state.HumanEstimate, got ndarray"):
        cv.update(np.zeros((2, 3)))
    cv.update(_est(np.zeros((2, 3)), np.zeros((2, 3))))
    with pytest.raises(PredictionError, match="tracks 2 parts, the estimate has 1"):
        cv.update(_est(np.zeros((1, 3)), np.zeros((1, 3))))
    with pytest.raises(PredictionError, match="horizon must be an integer ≥ 0, got -1"):
        cv.predict(-1)
    with pytest.raises(PredictionError, match="dt must be a positive step"):
        cv.predict(2, dt=0.0)
    with pytest.raises(PredictionError, match=r"segments must be two finite \(k, 3\) arrays"):
        cv.update(_est(np.zeros((2, 3)), np.zeros((2, 3))), (np.zeros((2, 3)), np.zeros((3, 3))))
    with pytest.raises(PredictionError, match="dt must be a positive period"):
        ConstantVelocityPredictor(0.0)
    with pytest.raises(PredictionError, match="unknown feature 'mood'"):
        FeatureModelPredictor(DT, features=("velocity", "mood"))
    with pytest.raises(PredictionError, match=r"one coefficient per feature \(3\), got shape \(2,\)"):
        FeatureModelPredictor(DT, initial=[1.0, 0.0])
    with pytest.raises(PredictionError, match="forgetting factor"):
        FeatureModelPredictor(DT, forgetting=2.0)
