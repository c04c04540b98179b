"""Section IV-B feasibility check and parameter validation."""

import numpy as np
import pytest

from rsis_gym.robot import RobotModel
from rsis_gym.state import HumanBounds
from shields import SafeSetAlgorithm, ShieldConfigError, check_feasibility

CASES = [
    ("planar2link", HumanBounds(max_speed=1.0, max_acceleration=4.0, keep_out_radius=0.6), 0.1),
    ("lrmate200id7l", HumanBounds(max_speed=1.6, max_acceleration=6.0), 0.2),
]


@pytest.mark.parametrize("name,bounds,d_min", CASES)
@pytest.mark.parametrize("dt", [0.05, 0.1])
def test_defaults_pass(name, bounds, d_min, dt):
    report = check_feasibility(RobotModel.load(name), bounds, dt, d_min=d_min, samples=150)
    assert report.feasible and report.n_checked > 50


@pytest.mark.parametrize("name,bounds,d_min", CASES)
def test_small_gain_is_infeasible(name, bounds, d_min):
    with pytest.raises(ShieldConfigError, match="infeasible"):
        check_feasibility(RobotModel.load(name), bounds, 0.05, d_min=d_min, k_phi=0.05, samples=150)


def test_fast_human_is_infeasible():
    fast = HumanBounds(max_speed=5.0, max_acceleration=30.0)
    with pytest.raises(ShieldConfigError, match="infeasible"):
        check_feasibility(RobotModel.load("lrmate200id7l"), fast, 0.05, d_min=0.1, samples=100, min_capability=12.0)


def test_report_without_raising():
    report = check_feasibility(
        RobotModel.load("planar2link"), CASES[0][1], 0.05, k_phi=0.01, samples=50, raise_on_failure=False
    )
    assert not report.feasible and np.isfinite(report.worst_continuous) and report.worst_sampled > 0


@pytest.mark.parametrize("dt", [0.05, 0.1])
def test_the_check_judges_the_set_the_shield_runs(dt):
    """The sampled defaults of the 6-DOF arm pass the sampled condition; the paper's set needs its own, which they fail."""
    robot, bounds = RobotModel.load("lrmate200id7l"), CASES[1][1]
    report = check_feasibility(robot, bounds, dt, d_min=0.2, samples=100, moving=False)
    assert report.discretization == "sampled" and report.feasible
    assert report.worst_sampled <= 0 < report.worst_continuous  # both numbers are reported
    with pytest.raises(ShieldConfigError, match="discretization='paper'"):
        check_feasibility(robot, bounds, dt, d_min=0.2, samples=100, moving=False, discretization="paper")
    paper = check_feasibility(robot, bounds, dt, d_min=0.2, samples=100, moving=False, discretization="paper",
                              k_phi=0.8, D_offset=0.1, eta=0.1)  # the paper's run in reproduce_neutral_hold.py
    assert paper.feasible and paper.worst_continuous < 0


@pytest.mark.parametrize(
    "kwargs,match",
    [(dict(D=0.005), "D must exceed"), (dict(k_phi=0.0), "k_phi"), (dict(eta=-1.0), "eta"), (dict(foo=1), "unknown"),
     (dict(lookahead="yes"), "lookahead")],
)
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ShieldConfigError, match=match):
        SafeSetAlgorithm(RobotModel.load("planar2link"), d_min=0.1, **kwargs)


def test_shield_wrapper_refuses_infeasible_parameters():
    import gymnasium as gym

    import rsis_gym  # noqa: F401
    from shields import SafeSetShield

    with pytest.raises(ShieldConfigError, match="check=False"):
        SafeSetShield(gym.make("rsis/NeutralHold-v0"), k_phi=0.05)
    env = SafeSetShield(gym.make("rsis/NeutralHold-v0"), k_phi=0.05, check=False)  # the user's call
    env.reset(seed=0)
    env.step(env.action_space.sample())


def test_unknown_discretization():
    with pytest.raises(ShieldConfigError, match="discretization"):
        SafeSetAlgorithm(RobotModel.load("planar2link"), d_min=0.1, discretization="euler")


def test_paper_discretization_drops_rows_with_negative_phi():
    from rsis_gym.state import ControllerView, HumanEstimate

    robot = RobotModel.load("planar2link")
    far = HumanEstimate(("h",), np.array([[0.0, 2.5, 0.0]]), np.zeros((1, 3)), np.array([0.05]), np.zeros(1))
    view = ControllerView(np.zeros(2), np.zeros(2), far, HumanBounds(max_speed=1.0, max_acceleration=4.0,
                                                                   keep_out_radius=0.6), 0.05)
    u_ref = np.array([15.0, 15.0])
    u, diag = SafeSetAlgorithm(robot, d_min=0.1, discretization="paper").filter(view, u_ref)
    assert diag.phi < 0 and diag.status == "inactive"
    np.testing.assert_array_equal(u, u_ref)
