"""Keyboard teleoperation without a display: key codes → targets, commands, hands; the teleop script."""

from __future__ import annotations

import threading

import gymnasium as gym
import numpy as np
import pytest

from agents.recording import load_recording
from agents.replay import ReplayHuman
from agents.teleop import KEY_CODES, KeyboardTeleop, TeleopHuman, TeleopKeyError, key_code

UP, DOWN, LEFT, RIGHT = KEY_CODES["UP"], KEY_CODES["DOWN"], KEY_CODES["LEFT"], KEY_CODES["RIGHT"]
START = np.array([[1.0, 0.5, 0.6], [1.0, -0.5, 0.6]])


# --- the key state machine ------------------------------------------------------------------------
def test_direction_keys_move_the_active_hands_target():
    keys = KeyboardTeleop(step=0.05)
    keys.start(START)
    assert keys.handle(UP) == "+x" and keys.handle("LEFT") == "+y" and keys.handle("page_up") == "+z"
    np.testing.assert_allclose(keys.targets[1], START[1] + [0.05, 0.05, 0.05])  # right hand is active
    np.testing.assert_allclose(keys.targets[0], START[0])
    assert keys.handle("HOME") == "switch" and keys.active == 0
    keys.handle(DOWN)
    keys.handle(KEY_CODES["KP_6"])  # numpad mirror of →
    np.testing.assert_allclose(keys.targets[0], START[0] + [-0.05, -0.05, 0.0])


def test_speed_levels_saturate_and_hold_home_work():
    keys = KeyboardTeleop(speed_levels=(0.25, 0.5, 1.0), level=1)
    keys.start(START)
    for _ in range(5):
        keys.handle("INSERT")
    assert keys.speed == 1.0
    for _ in range(5):
        keys.handle("DELETE")
    assert keys.speed == 0.25
    keys.handle(UP)
    keys.handle(UP)
    now = START + 0.01
    assert keys.handle("END", positions=now) == "hold"
    np.testing.assert_allclose(keys.targets[1], now[1])
    assert keys.handle("KP_7") == "home"
    np.testing.assert_allclose(keys.targets, START)


def test_unbound_keys_are_ignored_and_counted():
    keys = KeyboardTeleop()
    keys.start(START)
    assert keys.handle("Q") is None and keys.handle(9999) is None
    assert keys.ignored == 2
    np.testing.assert_allclose(keys.targets, START)


def test_planar_teleop_ignores_z_and_targets_are_projected():
    keys = KeyboardTeleop(planar=True, project=lambda t: np.minimum(t, 1.02))
    keys.start(START * [1, 1, 0])
    keys.handle("PAGE_UP")
    assert keys.targets[1, 2] == 0.0
    keys.handle(UP)
    assert keys.targets[1, 0] == pytest.approx(1.02)  # 1.05 projected back


def test_custom_keymap_and_bad_keymaps():
    keys = KeyboardTeleop(keymap={"W": "+x", 83: "-x"})  # 83 = 'S'
    keys.start(START)
    keys.handle("w")
    keys.handle(key_code("S"))
    keys.handle("W")
    assert keys.targets[1, 0] == pytest.approx(START[1, 0] + 0.05)
    assert keys.handle(UP) is None  # not in the custom map
    with pytest.raises(TeleopKeyError, match="unknown command 'jump'; expected one of"):
        KeyboardTeleop(keymap={"W": "jump"})
    with pytest.raises(TeleopKeyError, match="unknown key 'NOPE'; expected a GLFW key code"):
        KeyboardTeleop(keymap={"NOPE": "+x"})
    with pytest.raises(ValueError, match="step must be a positive distance"):
        KeyboardTeleop(step=0)
    with pytest.raises(ValueError, match=r"speed_levels must be fractions in \(0, 1\]"):
        KeyboardTeleop(speed_levels=(0.5, 2.0))
    with pytest.raises(ValueError, match="level must index speed_levels"):
        KeyboardTeleop(level=7)
    with pytest.raises(ValueError, match="hand must be 'left' or 'right'"):
        KeyboardTeleop(hand="middle")
    with pytest.raises(RuntimeError, match="no targets yet"):
        KeyboardTeleop().handle(UP)


# --- the agent in an env --------------------------------------------------------------------------
def _env(human, env_id="rsis/NeutralHold-v0"):
    env = gym.make(env_id, human=human, max_episode_steps=10_000)
    env.reset(seed=0)
    return env, env.unwrapped.core.world.hands


def test_key_presses_become_bounded_accelerations_toward_the_target():
    human = TeleopHuman(step=0.05, level=3)
    env, hands = _env(human)
    start = hands.position.copy()
    obs = env.unwrapped._human_obs
    np.testing.assert_allclose(human.act(obs), 0.0, atol=1e-6)  # at rest on its target: no command
    for _ in range(4):
        human.press("UP")
    cmd = human.act(obs).reshape(2, 3)
    assert cmd[1, 0] > 0.3 and np.abs(cmd[1, 1:]).max() < 1e-6  # right hand accelerates along +x
    np.testing.assert_allclose(cmd[0], 0.0, atol=1e-6)
    assert np.all(np.linalg.norm(cmd, axis=1) <= 1.0 + 1e-6)
    for _ in range(40):
        env.step(np.zeros(6, np.float32))
    np.testing.assert_allclose(hands.position[1], start[1] + [0.2, 0, 0], atol=5e-3)
    np.testing.assert_allclose(hands.position[0], start[0], atol=1e-9)


def test_targets_stay_in_the_allowed_region_and_near_the_hand():
    human = TeleopHuman(step=0.05, level=3, max_lead=0.3)
    env, hands = _env(human)
    bounds = env.unwrapped.core.bounds
    for _ in range(200):  # hold ↓ (toward the robot base) for 10 s
        human.press("DOWN")
        env.step(np.zeros(6, np.float32))
        t = human.keys.targets
        assert np.linalg.norm(t - hands.position, axis=1).max() <= 0.3 + 1e-6
        assert np.all(np.hypot(t[:, 0], t[:, 1]) >= bounds.keep_out_radius - 1e-9)
        assert np.all(np.hypot(hands.position[:, 0], hands.position[:, 1]) >= bounds.keep_out_radius - 1e-9)
    # The target slides around the keep-out zone, the hand follows to the far workspace face.
    assert hands.position[1, 0] == pytest.approx(bounds.workspace_low[0], abs=0.02)
    for _ in range(300):  # then hold ↑ until the workspace face
        human.press("UP")
        env.step(np.zeros(6, np.float32))
    assert human.keys.targets[1, 0] <= bounds.workspace_high[0] + 1e-9
    assert hands.position[1, 0] == pytest.approx(bounds.workspace_high[0], abs=0.02)


def test_presses_from_another_thread_are_all_applied():
    human = TeleopHuman(step=0.01, max_lead=10.0)
    env, hands = _env(human)
    start = hands.position.copy()
    threads = [threading.Thread(target=lambda: [human.press("UP") for _ in range(25)]) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    human.act(env.unwrapped._human_obs)
    assert human.pressed == 100
    high = env.unwrapped.core.bounds.workspace_high[0]
    assert human.keys.targets[1, 0] == pytest.approx(min(start[1, 0] + 1.0, high))


def test_teleop_agent_option_errors():
    with pytest.raises(ValueError, match="max_lead must be a positive distance"):
        TeleopHuman(max_lead=0)
    with pytest.raises(TeleopKeyError, match="unknown command"):
        TeleopHuman(keymap={"UP": "fly"})
    with pytest.raises(TeleopKeyError, match="unknown key"):
        TeleopHuman().press("NOT_A_KEY")


# --- the script, headless -------------------------------------------------------------------------
def test_teleop_script_headless_session_records_a_replayable_trajectory(tmp_path, script):
    teleop = script("teleop")
    assert teleop.parse_keys("UP*2,_,HOME") == [UP, UP, None, KEY_CODES["HOME"]]
    out = tmp_path / "session.npz"
    summary = teleop.main(["--no-viewer", "--keys", "UP*6,HOME,LEFT*6,_*20,RIGHT*6", "--steps", "80",
                           "--record", str(out), "--json", str(tmp_path / "s.json")])
    assert summary["steps"] == 80 and summary["keys_pressed"] == 19 and summary["shield"] is True
    rec = load_recording(out)
    assert rec.metadata.source == "teleop" and rec.n_steps == 80 and rec.metadata.seed == 0
    assert np.ptp(rec.position[:, 1, 0]) > 0.2 and np.ptp(rec.position[:, 0, 1]) > 0.2  # both hands moved
    env = gym.make("rsis/NeutralHold-v0", human=ReplayHuman(path=out, loop=False))
    env.reset(seed=rec.metadata.seed)
    hands = env.unwrapped.core.world.hands
    positions = [hands.position.copy()]
    for _ in range(rec.n_steps):
        env.step(np.zeros(6, np.float32))
        positions.append(hands.position.copy())
    assert np.abs(np.array(positions) - rec.position).max() < 1e-5
