"""Joint-limit interval (Γ as an interval on u): viability is invariant, non-viable states brake."""

import numpy as np
import pytest

from rsis_gym.robot import JointLimits
from shields.joint_limits import joint_limit_interval

LIMITS = JointLimits(
    lower=np.array([-1.0, -2.0, -0.5]),
    upper=np.array([1.0, 0.5, 2.0]),
    velocity=np.array([2.0, 3.0, 1.0]),
    acceleration=np.array([10.0, 5.0, 20.0]),
)
DT = 0.05


def _viable(q, dq, lim):
    """Braking at ū stops inside [lower, upper]."""
    a = lim.acceleration
    return np.all(q + np.maximum(dq, 0) ** 2 / (2 * a) <= lim.upper + 1e-9) and np.all(
        q - np.minimum(dq, 0) ** 2 / (2 * a) >= lim.lower - 1e-9
    ) and np.all(np.abs(dq) <= lim.velocity + 1e-9)


def _random_viable_state(rng):
    while True:
        q = rng.uniform(LIMITS.lower, LIMITS.upper)
        dq = rng.uniform(-LIMITS.velocity, LIMITS.velocity)
        if _viable(q, dq, LIMITS):
            return q, dq


def test_any_input_in_the_interval_keeps_gamma_through_the_period_and_stays_viable():
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, DT, 41)[:, None]
    for _ in range(2000):
        q, dq = _random_viable_state(rng)
        lo, hi = joint_limit_interval(q, dq, LIMITS, DT)
        assert np.all(lo <= hi)
        assert np.all(lo >= -LIMITS.acceleration - 1e-12) and np.all(hi <= LIMITS.acceleration + 1e-12)
        for u in (lo, hi, rng.uniform(lo, hi)):
            path = q + dq * t + 0.5 * u * t**2
            assert np.all(path <= LIMITS.upper + 1e-9) and np.all(path >= LIMITS.lower - 1e-9)
            assert _viable(q + dq * DT + 0.5 * u * DT**2, dq + u * DT, LIMITS)


def test_interval_is_the_largest_one_viability_allows():
    # Just outside the interval the end state is not viable or Γ is left (for the bound that binds).
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, DT, 401)[:, None]
    for _ in range(300):
        q, dq = _random_viable_state(rng)
        lo, hi = joint_limit_interval(q, dq, LIMITS, DT)
        for j in range(3):
            for u_edge, step, bound in ((hi[j], 1e-3, LIMITS.acceleration[j]), (lo[j], -1e-3, -LIMITS.acceleration[j])):
                if abs(u_edge - bound) < 1e-9:
                    continue  # Ω binds, not Γ
                u = np.clip(rng.uniform(lo, hi), lo, hi)
                u[j] = u_edge + step
                path = q + dq * t + 0.5 * u * t**2
                inside = np.all(path <= LIMITS.upper + 1e-12) and np.all(path >= LIMITS.lower - 1e-12)
                assert not (inside and _viable(q + dq * DT + 0.5 * u * DT**2, dq + u * DT, LIMITS))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_joint_faster_than_its_limit_brakes_hardest(sign):
    # After a jolt (e.g. a strike on the table) a joint may exceed its speed limit by more than one
    # period of braking can remove: the interval collapses to the hardest braking, never to
    # an acceleration away from the limit.
    q = np.zeros(3)
    dq = sign * np.array([2.0 + 3 * DT * 10.0, 0.0, 0.0])  # 3 periods of braking too fast
    lo, hi = joint_limit_interval(q, dq, LIMITS, DT)
    assert lo[0] == hi[0] == -sign * LIMITS.acceleration[0]


def test_joint_beyond_its_position_limit_moving_out_brakes_hardest():
    q = np.array([1.05, 0.0, 0.0])  # above upper[0] = 1
    lo, hi = joint_limit_interval(q, np.array([0.5, 0.0, 0.0]), LIMITS, DT)
    assert lo[0] == hi[0] == -LIMITS.acceleration[0]
