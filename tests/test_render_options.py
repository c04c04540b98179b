"""Rendering as Gymnasium v5 users expect it: width/height, camera_id/camera_name/default_camera_config, env.dt;
MUJOCO_GL chosen for a machine without a display (in fresh subprocesses with a clean environment)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym
from rsis_gym import RSISOptionError
from rsis_gym.rendering import HEADLESS_BACKENDS, headless_backend

ROOT = Path(__file__).resolve().parents[1]
SIZE = dict(width=48, height=32)


def _frame(env_id="rsis/NeutralHold-v0", **options):
    env = gym.make(env_id, render_mode="rgb_array", **{**SIZE, **options})
    env.reset(seed=0)
    frame = env.render()
    env.close()
    return frame.astype(int)


# --- width, height --------------------------------------------------------------------------------
def test_width_and_height_size_the_frame_also_beyond_the_models_offscreen_buffer():
    assert _frame(width=48, height=32).shape == (32, 48, 3)
    assert _frame(width=800, height=20).shape == (20, 800, 3)  # the scene declares offwidth 640


@pytest.mark.parametrize(("option", "value"), [("width", 0), ("height", -3), ("width", 2.0), ("height", True),
                                               ("width", "48"), ("height", 16385)])
def test_bad_frame_sizes_name_the_option(option, value):
    for make in (lambda **o: gym.make("rsis/PlanarReach-v0", **o), lambda **o: rsis_gym.parallel_env("planar_reach", **o)):
        with pytest.raises(RSISOptionError, match=rf"{option} must be an integer ≥ 1 and ≤ 16384, got"):
            make(render_mode="rgb_array", **{option: value})


# --- cameras --------------------------------------------------------------------------------------
def test_camera_name_and_camera_id_select_the_models_camera():
    default, top = _frame(), _frame(camera_name="top")
    assert np.abs(default - top).mean() > 10.0  # a different view
    np.testing.assert_array_equal(_frame(camera_id=0), top)
    np.testing.assert_array_equal(_frame(camera_id=-1), default)  # -1: the free camera, as in Gymnasium


def test_default_camera_config_sets_fields_of_the_free_camera_only():
    default = _frame()
    farther = _frame(default_camera_config={"distance": 6.0})
    assert np.abs(default - farther).mean() > 10.0
    np.testing.assert_array_equal(_frame(default_camera_config={"distance": 6.0, "azimuth": 150.0}), farther)
    np.testing.assert_array_equal(_frame(camera_id=-1, default_camera_config={"lookat": np.array([0.5, 0.0, 0.35])}),
                                  default)  # the default view's own look-at point: nothing else changes


@pytest.mark.parametrize(("options", "message"), [
    ({"camera_name": "side"}, r"unknown camera_name 'side'; the model's cameras are \['top'\]"),
    ({"camera_name": 0}, "camera_name must be None or a camera's name"),
    ({"camera_id": 1}, r"camera_id must be -1 \(the free camera\) or in \[0, 1\)"),
    ({"camera_id": -2}, "camera_id must be an integer ≥ -1"),
    ({"camera_id": 0, "camera_name": "top"}, "give camera_name or camera_id, not both"),
    ({"default_camera_config": {"zoom": 2.0}}, r"default_camera_config: unknown field\(s\) \['zoom'\]"),
    ({"default_camera_config": [("distance", 2.0)]}, "default_camera_config must be None or a dict"),
    ({"default_camera_config": {"distance": 0.0}}, r"default_camera_config\['distance'\] must be a finite real number > 0"),
    ({"default_camera_config": {"azimuth": "90"}}, r"default_camera_config\['azimuth'\] must be a finite real number, got"),
    ({"default_camera_config": {"lookat": [0.0, 1.0]}}, r"default_camera_config\['lookat'\] must have shape \(3,\)"),
    ({"default_camera_config": {"trackbodyid": 999}}, r"default_camera_config\['trackbodyid'\] must be -1 or a body id"),
    ({"camera_name": "top", "default_camera_config": {"distance": 2.0}}, "default_camera_config sets the free camera"),
])
def test_bad_camera_options_are_errors_at_construction(options, message):
    with pytest.raises(RSISOptionError, match=message):
        gym.make("rsis/NeutralHold-v0", **options)  # no render_mode needed: checked when the env is built


def test_an_env_with_camera_options_pickles():
    env = gym.make("rsis/PlanarReach-v0", camera_name="top", **SIZE)
    assert pickle.loads(pickle.dumps(env.unwrapped)).core.options.camera_name == "top"


# --- dt -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("control_dt", [0.05, 0.1])
def test_dt_is_the_control_period_as_in_mujoco_env(control_dt):
    env = gym.make("rsis/PlanarReach-v0", control_dt=control_dt)
    assert env.unwrapped.dt == env.get_wrapper_attr("dt") == control_dt == env.unwrapped.control_dt
    assert env.metadata["render_fps"] == round(1 / control_dt)
    human = gym.make("rsis/PlanarReachHuman-v0", control_dt=control_dt)
    assert human.unwrapped.dt == control_dt


# --- MUJOCO_GL ------------------------------------------------------------------------------------
def _loads_only(*available):
    return lambda library: any(library.startswith(f"lib{name}") for name in available)


@pytest.mark.parametrize(("environ", "available", "expected"), [
    ({}, ("EGL", "OSMesa"), "egl"),
    ({}, ("OSMesa",), "osmesa"),  # EGL failed to load: OSMesa
    ({}, (), None),  # neither: nothing set (rendering then raises RSISRenderError)
    ({"MUJOCO_GL": "glfw"}, ("EGL",), None),  # the user's choice stands
    ({"DISPLAY": ":0"}, ("EGL",), None),
    ({"WAYLAND_DISPLAY": "wayland-0"}, ("EGL",), None),
    ({"PYOPENGL_PLATFORM": "osmesa"}, ("EGL", "OSMesa"), "osmesa"),  # MuJoCo's backends must match it
    ({"PYOPENGL_PLATFORM": "egl"}, ("OSMesa",), None),
    ({"PYOPENGL_PLATFORM": "glx"}, ("EGL",), None),
])
def test_headless_backend(environ, available, expected):
    assert headless_backend(environ, "linux", _loads_only(*available)) == expected
    assert headless_backend(environ, "darwin", _loads_only(*available)) is None  # GLFW/CGL need no choice
    assert set(HEADLESS_BACKENDS) == {"egl", "osmesa"}


def _clean_env(tmp_path, **extra):
    """A headless environment without MUJOCO_GL (nor any display or OpenGL platform setting)."""
    drop = {"DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM"}
    env = {k: v for k, v in os.environ.items() if k not in drop}
    return {**env, "PYTHONPATH": str(ROOT), "HOME": str(tmp_path), **extra}


RENDER = """
import gymnasium as gym, os
{first}import rsis_gym
print("MUJOCO_GL=" + os.environ.get("MUJOCO_GL", ""))
env = gym.make("rsis/PlanarReach-v0", render_mode="rgb_array", width=32, height=24)
env.reset(seed=0)
print([env.render().shape for _ in range(2)])
"""


def test_without_a_display_a_headless_backend_is_chosen_and_announced_once(tmp_path):
    proc = subprocess.run([sys.executable, "-c", RENDER.format(first="")], env=_clean_env(tmp_path), cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    chosen = proc.stdout.splitlines()[0].removeprefix("MUJOCO_GL=")
    assert chosen in HEADLESS_BACKENDS and "[(24, 32, 3), (24, 32, 3)]" in proc.stdout
    assert proc.stderr.count(f"rendering headless with MUJOCO_GL={chosen}") == 1, proc.stderr


def test_a_users_mujoco_gl_is_kept_and_not_announced(tmp_path):
    proc = subprocess.run([sys.executable, "-c", RENDER.format(first="")], env=_clean_env(tmp_path, MUJOCO_GL="egl"),
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("MUJOCO_GL=egl") and "rendering headless" not in proc.stderr


def test_mujoco_imported_first_without_a_display_is_one_clear_error_naming_mujoco_gl(tmp_path):
    proc = subprocess.run([sys.executable, "-c", RENDER.format(first="import mujoco\n")], env=_clean_env(tmp_path),
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1 and proc.stdout.startswith("MUJOCO_GL=\n")
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("rsis_gym.rendering.RSISRenderError: MuJoCo could not create an OpenGL context"), last
    assert "mujoco was imported before rsis_gym" in last and "set MUJOCO_GL=egl (or osmesa)" in last, last
