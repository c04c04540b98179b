"""Every registered human agent: PettingZoo API through the core, bounds over long rollouts, bad names."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test
from test_agents_common import HumanDriven, build_human

import agents
import rsis_gym
from agents.teleop import TeleopHuman

TASKS = ["planar_reach", "neutral_hold"]
NAMES = sorted(agents.HUMANS)
ENV_IDS = {v: k for k, v in rsis_gym.ENV_IDS.items()}


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("learned")


def test_every_design_name_is_registered():
    # docs/design.md's stable names for make_human.
    assert {"waypoints", "random", "approach", "handover", "replay", "learned"} <= set(agents.HUMANS)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("task", TASKS)
def test_parallel_api_with_human_actions(name, task, model_dir):
    env = HumanDriven(rsis_gym.parallel_env(task), build_human(name, task, model_dir))
    parallel_api_test(env, num_cycles=60)
    assert len(env.actions) >= 60  # the human agent really acted
    space = env.action_space("human")
    assert all(space.contains(a.astype(np.float32)) for a in env.actions)


def _check_hands(position, velocity, prev_velocity, bounds, dt, planar):
    """Speed, keep-out, workspace box and acceleration bound, every step."""
    speed = np.linalg.norm(velocity, axis=1)
    assert np.all(speed <= bounds.max_speed + 1e-9), speed
    r = np.hypot(position[:, 0], position[:, 1])
    below = position[:, 2] <= bounds.keep_out_height
    assert np.all(r[below] >= bounds.keep_out_radius - 1e-9), r
    if planar:
        assert np.allclose(position[:, 2], 0.0)
    low, high = np.asarray(bounds.workspace_low), np.asarray(bounds.workspace_high)
    outside = ((position < low - 1e-9) | (position > high + 1e-9)).any(axis=1)
    acc = np.linalg.norm(velocity - prev_velocity, axis=1) / dt
    over = acc > bounds.max_acceleration * (1 + 1e-6) + 1e-9
    assert not outside.any(), position
    assert not over.any(), acc


def _teleop_with_keys():
    human = TeleopHuman(level=3)
    rng = np.random.default_rng(0)
    keys = ["UP", "DOWN", "LEFT", "RIGHT", "PAGE_UP", "PAGE_DOWN", "HOME", "INSERT"]
    return human, lambda: human.press(keys[rng.integers(len(keys))])


@pytest.mark.parametrize("name", NAMES + ["teleop"])
@pytest.mark.parametrize("task", TASKS)
def test_human_never_breaks_the_bounds(name, task, model_dir):
    """450 steps (3 episodes' worth, resets included) with a random robot: bounds hold at every step."""
    tick = None
    if name == "teleop":
        human, tick = _teleop_with_keys()
    else:
        human = build_human(name, task, model_dir)
    env = gym.make(ENV_IDS[task], human=human)
    core = env.unwrapped.core
    bounds, dt, planar = core.bounds, core.control_dt, core.task.config.planar
    env.action_space.seed(1)
    actions = []
    act = human.act
    human.act = lambda obs: actions.append(np.asarray(act(obs))) or actions[-1]
    env.reset(seed=1)
    hands = core.world.hands
    for _ in range(450):
        if tick is not None:
            tick()
        prev = hands.velocity.copy()
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        _check_hands(hands.position, hands.velocity, prev, bounds, dt, planar)
        if term or trunc:
            env.reset()
    actions = np.array(actions)
    assert actions.shape == (450, 6) and np.all(np.isfinite(actions))
    assert np.all(np.abs(actions) <= 1.0 + 1e-6)
    if name != "learned":  # a policy's box action may exceed the acceleration ball (the world clips it)
        assert np.all(np.linalg.norm(actions.reshape(-1, 2, 3), axis=2) <= 1.0 + 1e-5)
    # The hands actually moved (a frozen human would pass the bounds trivially).
    assert np.abs(actions).max() > 0.05


@pytest.mark.parametrize("task", ["neutral_hold", "planar_reach"])
def test_world_keeps_every_bound_strictly(task):
    env = gym.make(ENV_IDS[task], human="random")
    core = env.unwrapped.core
    env.reset(seed=1)
    hands = core.world.hands
    for _ in range(450):
        prev = hands.velocity.copy()
        _, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        _check_hands(hands.position, hands.velocity, prev, core.bounds, core.control_dt,
                     core.task.config.planar)
        if term or trunc:
            env.reset()


def test_unknown_human_name_is_a_clear_error():
    with pytest.raises(agents.UnknownHumanError, match="unknown human 'ghost'; expected one of"):
        agents.make_human("ghost")
    with pytest.raises(agents.UnknownHumanError, match="replay"):
        gym.make("rsis/NeutralHold-v0", human="ghost")


@pytest.mark.parametrize("name", ["replay", "learned"])
def test_humans_that_need_a_file_say_so(name):
    with pytest.raises(ValueError, match="needs exactly one of path="):
        agents.make_human(name)
    with pytest.raises(ValueError, match="needs exactly one of path="):
        gym.make("rsis/NeutralHold-v0", human=name)


def test_minimum_jerk_profile_is_flash_and_hogans():
    from agents.scripted import minimum_jerk

    start, goal, T = np.array([0.0, 0.0, 0.0]), np.array([0.4, -0.2, 0.1]), 0.8
    dist = np.linalg.norm(goal - start)
    p0, v0, a0 = minimum_jerk(start, goal, T, 0.0)
    p1, v1, a1 = minimum_jerk(start, goal, T, T)
    np.testing.assert_allclose(p0, start)
    np.testing.assert_allclose(p1, goal)
    assert not v0.any() and not a0.any() and not v1.any() and not a1.any()
    pm, vm, am = minimum_jerk(start, goal, T, T / 2)
    np.testing.assert_allclose(pm, (start + goal) / 2)
    assert np.linalg.norm(vm) == pytest.approx(1.875 * dist / T) and np.allclose(am, 0.0, atol=1e-12)
    for t in np.linspace(0.05, T - 0.05, 7):  # velocity and acceleration are the derivatives
        h = 1e-6
        pp, vp, _ = minimum_jerk(start, goal, T, t + h)
        pn, vn, _ = minimum_jerk(start, goal, T, t - h)
        _, v, a = minimum_jerk(start, goal, T, t)
        np.testing.assert_allclose((pp - pn) / (2 * h), v, atol=1e-6)
        np.testing.assert_allclose((vp - vn) / (2 * h), a, atol=1e-5)


def test_reach_human_reaches_dwells_and_returns():
    """Rest, a minimum-jerk reach to the arm's closest point, dwell there, return home."""
    env = gym.make("rsis/NeutralHold-v0", human=agents.make_human("reach", delay=0.5, duration=1.0, dwell=1.0),
                   control_dt=0.05)
    env.reset(seed=0)
    world = env.unwrapped.core.world
    home = world.hands.position[1].copy()
    aim = None
    travelled, speed = [], []
    for k in range(90):  # 4.5 s: rest 0.5, reach 1, dwell 1, return 1, rest
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        travelled.append(np.linalg.norm(world.hands.position[1] - home))
        speed.append(np.linalg.norm(world.hands.velocity[1]))
        if k == 39:
            aim = world.hands.position[1].copy()
    travelled, speed = np.array(travelled), np.array(speed)
    assert travelled[:9].max() < 1e-9  # at rest until the reach starts
    reach = float(np.linalg.norm(aim - home))
    assert reach > 0.3 and travelled[30:49].max() - travelled[30:49].min() < 0.01  # dwelling at the aim
    assert speed[10:30].max() == pytest.approx(1.875 * reach / 1.0, rel=0.15)  # the bell-shaped reach's peak
    assert travelled[-10:].max() < 0.01  # back home


@pytest.mark.parametrize("kwargs, match", [
    (dict(duration=0.0), "duration"), (dict(delay=-1.0), "delay"), (dict(dwell=float("nan")), "dwell"),
    (dict(hand="both"), "hand"), (dict(stop_short="0.1"), "stop_short")])
def test_reach_human_refuses_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        agents.make_human("reach", **kwargs)
