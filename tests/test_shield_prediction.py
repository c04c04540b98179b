"""The shield with a predictor's uncertainty set Γ̇_H (eq. 13): sound worst case, less conservative, safe."""

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401 - registers the envs
from planners.expert import PickPlaceExpert
from planners.prediction import ConstantVelocityPredictor
from rsis_gym.evaluation import run_episode, summarize
from shields import SafeSetAlgorithm, SafeSetShield, ShieldConfigError, ShieldInputError
from shields.safe_set import human_worst_approach


def _profile_integral(w, a, v_max, dt, cap):
    """Brute force: the worst approach-speed profile on a fine grid, integrated."""
    tau = np.linspace(0.0, dt, 20001)
    w = min(w, v_max)
    cap = max(cap, w - a * dt)
    prof = np.minimum.reduce([w + a * tau, np.full_like(tau, v_max), cap + a * (dt - tau)])
    return np.trapezoid(prof, tau), prof[-1]


def test_worst_approach_without_prediction_is_the_bounds_closed_form():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        w, a, dt = rng.uniform(-2, 2), rng.uniform(0.5, 8), rng.uniform(0.01, 0.2)
        v = rng.choice([np.inf, rng.uniform(0.2, 2)])
        travel, w1 = human_worst_approach(w, a, v, dt)
        w0 = min(w, v)
        tau = min(max((v - w0) / a, 0.0), dt)  # accelerate until v_max, then cruise
        cruise = v * (dt - tau) if tau < dt else 0.0
        assert travel == pytest.approx(w0 * tau + 0.5 * a * tau**2 + cruise, abs=1e-12)
        assert w1 == pytest.approx(w0 + a * tau, abs=1e-12)


def test_worst_approach_with_a_velocity_cap_is_exact_and_never_worse():
    rng = np.random.default_rng(1)
    for _ in range(500):
        w, a, dt = rng.uniform(-2, 2), rng.uniform(0.5, 8), rng.uniform(0.01, 0.2)
        v, cap = rng.choice([np.inf, rng.uniform(0.2, 2)]), rng.uniform(-2, 2)
        travel, w1 = human_worst_approach(w, a, v, dt, cap)
        ref_travel, ref_w1 = _profile_integral(w, a, v, dt, cap)
        assert travel == pytest.approx(ref_travel, abs=1e-8)
        assert w1 == pytest.approx(ref_w1, abs=1e-12)
        free_travel, free_w1 = human_worst_approach(w, a, v, dt)
        assert travel <= free_travel + 1e-12 and w1 <= free_w1 + 1e-12


@pytest.fixture(scope="module")
def neutral_view():
    env = gym.make("rsis/NeutralHold-v0", human="approach")
    env.reset(seed=0)
    for _ in range(15):  # the hands come closer
        env.step(np.zeros(env.action_space.shape))
    yield env.unwrapped.controller_view()
    env.close()


def test_an_unbounded_velocity_set_changes_nothing(neutral_view):
    shield = SafeSetAlgorithm(neutral_view_robot(), d_min=0.2)
    u_ref = np.full(6, 5.0)
    n = len(neutral_view.human.radius)
    _, free = shield.filter(neutral_view, u_ref)
    _, wide = shield.filter(neutral_view, u_ref, (neutral_view.human.velocity, np.full(n, np.inf)))
    np.testing.assert_array_equal(free.constraint.G, wide.constraint.G)
    np.testing.assert_array_equal(free.constraint.h, wide.constraint.h)


def test_a_confident_receding_prediction_relaxes_the_rows(neutral_view):
    shield = SafeSetAlgorithm(neutral_view_robot(), d_min=0.2)
    u_ref = np.zeros(6)
    n = len(neutral_view.human.radius)
    _, free = shield.filter(neutral_view, u_ref)
    # Every part predicted to move straight away from the base at 0.5 m/s, ±0.1 m/s.
    away = neutral_view.human.position * np.array([1.0, 1.0, 0.0])
    away = 0.5 * away / np.linalg.norm(away, axis=1, keepdims=True)
    _, pred = shield.filter(neutral_view, u_ref, (away, np.full(n, 0.1)))
    # With u_ref = 0 = u_lin, h = −η t_s − φ₁(u_lin): the predicted next-sample index is lower.
    assert np.all(pred.constraint.h >= free.constraint.h - 1e-12)
    assert np.any(pred.constraint.h > free.constraint.h + 1e-3)


def neutral_view_robot():
    from rsis_gym.robot import RobotModel

    return RobotModel.load("lrmate200id7l")


@pytest.mark.parametrize(
    "velocity_set",
    [(np.zeros((3, 3)), np.zeros(3)), (np.zeros((2, 3)), np.zeros(1)), (np.full((2, 3), np.nan), np.zeros(2)),
     (np.zeros((2, 3)), -np.ones(2)), "ab"],
)
def test_bad_velocity_sets_are_rejected(neutral_view, velocity_set):
    shield = SafeSetAlgorithm(neutral_view_robot(), d_min=0.2)
    with pytest.raises(ShieldInputError, match="velocity_set"):
        shield.filter(neutral_view, np.zeros(6), velocity_set)


def test_paper_discretisation_refuses_a_velocity_set(neutral_view):
    shield = SafeSetAlgorithm(neutral_view_robot(), d_min=0.2, discretization="paper")
    n = len(neutral_view.human.radius)
    with pytest.raises(ShieldInputError, match="sampled"):
        shield.filter(neutral_view, np.full(6, 5.0), (np.zeros((n, 3)), np.ones(n)))


def test_wrapper_checks_the_predictor():
    env = gym.make("rsis/NeutralHold-v0")
    with pytest.raises(TypeError, match="velocity_set"):
        SafeSetShield(env, predictor=object())
    with pytest.raises(ShieldConfigError, match="control period"):
        SafeSetShield(env, predictor=ConstantVelocityPredictor(dt=0.123))


def test_shield_with_a_constant_velocity_predictor_is_safe_and_less_conservative():
    # The expert on pick-and-place beside the waypoints human, shielded with and without the CV
    # predictor's uncertainty set: no contact and no d_min violation either way; with the
    # predictor the shield intervenes less and the task completes more often (measured on seeds
    # 0-5: 5/6 vs 2/6 successes, shield active 73 % vs 88 % of steps).
    seeds = range(3)
    stats = {}
    for mode in ("bounds", "cv"):
        results = []
        for seed in seeds:
            base = gym.make("rsis/PickPlace-v0", human="waypoints")
            b = base.unwrapped
            pred = ConstantVelocityPredictor(b.control_dt, b.core.bounds) if mode == "cv" else None
            env = SafeSetShield(base, predictor=pred)
            results.append(run_episode(env, PickPlaceExpert(env), seed))
            env.close()
        stats[mode] = summarize(results)
    for row in stats.values():
        assert row["contact_steps"] == 0 and row["violation_steps"] == 0
    assert stats["cv"]["shield_activity"] < stats["bounds"]["shield_activity"]
    assert stats["cv"]["success_rate"] >= stats["bounds"]["success_rate"]
