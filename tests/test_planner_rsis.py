"""RSISPolicy (CFS long-term planning + tracking, Fig. 4–5) on rsis/PickPlace-v0."""

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401  (registers the envs)
from planners import ProblemError, RSISPolicy


def run_episode(env, policy, seed, max_steps=None):
    obs, info = env.reset(seed=seed)
    policy.reset()
    steps, contacts, shield, min_d = 0, 0, 0, np.inf
    while True:
        action, _ = policy.predict(obs)
        assert action.shape == env.action_space.shape and action.dtype == np.float32
        assert env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        contacts += bool(info["collision"])
        shield += bool(info.get("shield_active", False))
        min_d = min(min_d, info["min_distance"])
        if terminated or truncated or (max_steps and steps >= max_steps):
            break
    return dict(success=bool(info["is_success"]), steps=steps, contacts=contacts, shield=shield, min_distance=min_d)


def test_rsis_policy_completes_pick_and_place():
    env = gym.make("rsis/PickPlace-v0", human="waypoints")
    policy = RSISPolicy(env)
    out = run_episode(env, policy, seed=0)
    assert out["success"], out
    assert out["contacts"] == 0
    phases = {r.phase for r in policy.records}
    assert phases >= {1, 2, 4, 5, 6}  # replanned at the phase changes
    assert all(r.feasible for r in policy.records)
    summary = policy.summary()
    assert summary["plans"] == len(policy.records) and summary["solve_time_median"] < 0.1


def test_background_planning_models_the_computation_delay():
    env = gym.make("rsis/PickPlace-v0", human="waypoints")
    policy = RSISPolicy(env, background=True, replan_period=0.25)
    try:
        run_episode(env, policy, seed=1, max_steps=60)
    finally:
        policy.close()
    assert len(policy.records) >= 5
    dt = env.unwrapped.control_dt
    for r in policy.records:
        assert r.active_time >= r.request_time + r.solve_time - 1e-9  # never before it was computed
        assert r.active_time - r.request_time <= r.solve_time + dt + 1e-9  # nor later than one step after


def test_rsis_policy_rejects_other_envs_and_options():
    with pytest.raises(TypeError, match="needs an rsis/PickPlace env"):
        RSISPolicy(gym.make("rsis/NeutralHold-v0"))
    env = gym.make("rsis/PickPlace-v0")
    with pytest.raises(ProblemError, match="unknown RSISPolicy option"):
        RSISPolicy(env, horizon=3)
    with pytest.raises(ProblemError, match="replan_period must be a positive"):
        RSISPolicy(env, replan_period=0.0)
    with pytest.raises(ProblemError, match="unknown CFS option"):
        RSISPolicy(env, cfs={"tolerance": 1.0})


class StubPredictor:
    """Predicts the hands stay where they are; optionally returns NaN (a broken predictor)."""

    def __init__(self, nan=False):
        self.nan, self.updates, self.last = nan, 0, None

    def reset(self):
        self.last = None

    def update_from_view(self, view, robot):
        self.updates += 1
        self.last = np.asarray(view.human.position, dtype=float)

    def predict(self, horizon, dt):
        out = np.repeat(self.last[None], horizon + 1, axis=0)
        if self.nan:
            out[1, 0, 0] = np.nan
        return out


def test_rsis_policy_uses_a_predictor_and_survives_a_broken_one():
    env = gym.make("rsis/PickPlace-v0", human="waypoints")
    stub = StubPredictor()
    policy = RSISPolicy(env, predictor=stub)
    run_episode(env, policy, seed=0, max_steps=20)
    assert stub.updates == 20
    assert np.allclose(policy.prediction.position[1:], policy.prediction.position[0])  # static, as predicted
    broken = RSISPolicy(env, predictor=StubPredictor(nan=True))
    run_episode(env, broken, seed=0, max_steps=10)
    assert broken.plan is None and broken.records  # NaN never reaches a plan ...
    assert all(r.status.startswith("error: ") and "NaN" in r.status for r in broken.records)  # ... and is reported
    with pytest.raises(ProblemError, match="predictor must have update_from_view"):
        RSISPolicy(env, predictor=object())


def test_rsis_policy_runs_under_the_shield():
    import shields

    env = shields.SafeSetShield(gym.make("rsis/PickPlace-v0", human="waypoints"))
    policy = RSISPolicy(env)
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        action, _ = policy.predict(obs)
        obs, _, _, _, info = env.step(action)
        assert {"shield_active", "shield_status"} <= set(info)
    assert policy.records


@pytest.mark.slow
def test_rsis_under_the_shield_is_safe_and_completes_the_task():
    """Issue #4: RSIS (CFS + SSA) with a scripted moving human, 100 seeded episodes: success ≥ 95 %, no contact.

    ``scripts/evaluate_rsis.py --episodes 100`` runs the same episodes and reports task time, shield
    use and solve times.
    """
    from tqdm import tqdm

    import shields

    env = shields.SafeSetShield(gym.make("rsis/PickPlace-v0", human="waypoints"))
    policy = RSISPolicy(env)
    outs = [run_episode(env, policy, seed=seed) for seed in tqdm(range(100), desc="RSIS episodes")]
    contacts = sum(o["contacts"] for o in outs)
    success = np.mean([o["success"] for o in outs])
    dt = env.unwrapped.control_dt
    task_time = np.mean([o["steps"] * dt for o in outs if o["success"]])
    shield = sum(o["shield"] for o in outs) / sum(o["steps"] for o in outs)
    print(f"\nRSIS+SSA waypoints: success {success:.0%}, contact steps {contacts}, task time {task_time:.1f} s, "
          f"shield active {shield:.1%}")
    assert contacts == 0
    assert success >= 0.95


def test_reset_drops_the_planners_solver_state():
    """An episode depends on its seed only: reset() leaves no CFS warm start from the last episode."""
    env = gym.make("rsis/PickPlace-v0", human="waypoints")
    policy = RSISPolicy(env)
    run_episode(env, policy, seed=0, max_steps=5)
    assert policy.cfs._workspace is not None
    policy.reset()
    assert policy.cfs._workspace is None
