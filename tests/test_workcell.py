"""The static workcell (``cell/...`` geoms) and what controller_view() hands a controller."""

from __future__ import annotations

import ast
from pathlib import Path

import mujoco
import numpy as np
import pytest

import rsis_gym
from rsis_gym.state import ControllerView, HumanBounds
from rsis_gym.workcell import Workcell
from rsis_gym.world import HAND_NAMES

ROOT = Path(__file__).resolve().parents[1]

# The table of both 6-DOF scenes, as written in their MJCF.
TABLE_CENTRE = np.array([0.4, 0.0, -0.021])
TABLE_HALF = np.array([0.8, 0.9, 0.02])


@pytest.mark.parametrize("task", ["neutral_hold", "pick_place"])
def test_six_dof_scenes_load_the_table(task):
    env = rsis_gym.parallel_env(task)
    cell = env.world.workcell
    assert cell.names == ("cell/table",) and len(cell) == 1
    np.testing.assert_allclose(cell.centre, [TABLE_CENTRE], atol=1e-12)
    np.testing.assert_allclose(cell.rotation, [np.eye(3)], atol=1e-12)
    np.testing.assert_allclose(cell.half_size, [TABLE_HALF], atol=1e-12)
    # Same object in every controller view.
    env.reset(seed=0)
    assert env.controller_view().workcell is cell


def test_planar_scene_has_an_empty_workcell():
    env = rsis_gym.parallel_env("planar_reach")
    cell = env.world.workcell
    assert len(cell) == 0 and cell.names == ()
    assert cell.centre.shape == (0, 3) and cell.rotation.shape == (0, 3, 3) and cell.half_size.shape == (0, 3)
    assert cell == Workcell.empty()


def test_workcell_arrays_are_read_only_copies():
    centre = np.array([[1.0, 2.0, 3.0]])
    cell = Workcell(("cell/box",), centre, np.eye(3)[None], np.array([[0.1, 0.2, 0.3]]))
    centre[0, 0] = 9.0  # the caller's array is not shared
    assert cell.centre[0, 0] == 1.0
    for a in (cell.centre, cell.rotation, cell.half_size):
        with pytest.raises(ValueError, match="read-only"):
            a[0, 0] = 0.0


@pytest.mark.parametrize("kwargs, pattern", [
    ({"centre": np.zeros((2, 3))}, r"centre must have shape \(1, 3\)"),
    ({"rotation": np.eye(3)}, r"rotation must have shape \(1, 3, 3\)"),
    ({"half_size": [[0.1, 0.0, 0.1]]}, "half_size must be > 0"),
    ({"half_size": [[0.1, np.nan, 0.1]]}, r"half_size of shape \(1, 3\) must be finite"),
])
def test_workcell_rejects_bad_arrays(kwargs, pattern):
    args = {"names": ("cell/box",), "centre": np.zeros((1, 3)), "rotation": np.eye(3)[None],
            "half_size": np.full((1, 3), 0.1)}
    with pytest.raises(ValueError, match=pattern):
        Workcell(**{**args, **kwargs})


def _model(body: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{body}</worldbody></mujoco>")


def test_from_model_reads_world_poses_of_nested_static_bodies():
    # A static body rotated 90° about z at (1, 2, 3), inside a static parent; the geom sits 0.1 m
    # along the body's x axis and is itself turned about its own x axis by 90°.
    model = _model("""
      <body name="rack" pos="0.5 0 0">
        <body name="fixture" pos="0.5 2 3" euler="0 0 90">
          <geom name="cell/plate" type="box" size="0.1 0.2 0.3" pos="0.1 0 0" euler="90 0 0"/>
        </body>
      </body>
      <geom name="other" type="sphere" size="0.1"/>""")
    cell = Workcell.from_model(model)
    assert cell.names == ("cell/plate",)
    np.testing.assert_allclose(cell.centre[0], [1.0, 2.1, 3.0], atol=1e-12)
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(cell.rotation[0], rz @ rx, atol=1e-12)
    np.testing.assert_allclose(cell.half_size[0], [0.1, 0.2, 0.3])
    assert len(Workcell.from_model(model, prefix="nothing/")) == 0


@pytest.mark.parametrize("body, why", [
    ('<body name="cart"><joint name="slide" type="slide"/><geom name="cell/cart" type="box" size="1 1 1"/></body>',
     "its body 'cart' has a joint"),
    ('<body name="arm"><joint name="hinge"/><body name="tip"><geom name="cell/tip" type="box" size="1 1 1"/></body>'
     "</body>", "its ancestor body 'arm' has a joint"),
    ('<body name="held" mocap="true"><geom name="cell/held" type="box" size="1 1 1"/></body>',
     "its body 'held' is a mocap body"),
    ('<body name="loose"><freejoint/><geom name="cell/loose" type="box" size="1 1 1"/></body>',
     "its body 'loose' has a joint"),
])
def test_from_model_rejects_moving_cell_geoms(body, why):
    with pytest.raises(ValueError, match=f"workcell geom 'cell/.*' is not static: {why}"):
        Workcell.from_model(_model(body))


@pytest.mark.parametrize("geom, kind", [
    ('<geom name="cell/floor" type="plane" size="1 1 0.1"/>', "plane"),
    ('<geom name="cell/post" type="capsule" size="0.1 0.5"/>', "capsule"),
    ('<geom name="cell/ball" type="sphere" size="0.1"/>', "sphere"),
])
def test_from_model_rejects_non_box_cell_geoms(geom, kind):
    with pytest.raises(ValueError, match=f"workcell geom 'cell/[a-z]+' has type {kind}; only box geoms"):
        Workcell.from_model(_model(geom))


def test_state_and_workcell_do_not_import_mujoco_at_module_level():
    # Controllers read these types without MuJoCo (workcell.py imports it inside from_model only).
    for name in ("state.py", "workcell.py"):
        tree = ast.parse((ROOT / "rsis_gym" / name).read_text())
        imported = set()
        for node in tree.body:
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module.split(".")[0])
        assert "mujoco" not in imported, name


# --- controller_view -------------------------------------------------------------------------------


@pytest.mark.parametrize("task", ["planar_reach", "pick_place"])
def test_controller_view_others_is_the_receiving_hand(task):
    env = rsis_gym.parallel_env(task)
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    view = env.controller_view()
    hands = env.world.hands
    assert view.human.names == (HAND_NAMES[1],)
    assert view.others is not None and view.others.names == (HAND_NAMES[0],)
    # Exact perception: the estimate is the true state of the left (others) and right (human) hand.
    np.testing.assert_array_equal(view.others.position, hands.position[[0]])
    np.testing.assert_array_equal(view.others.velocity, hands.velocity[[0]])
    np.testing.assert_array_equal(view.others.radius, env.world.hand_radius[[0]])
    np.testing.assert_array_equal(view.others.uncertainty, [0.0])
    np.testing.assert_array_equal(view.human.position, hands.position[[1]])


def test_controller_view_others_is_none_when_every_hand_is_an_obstacle():
    env = rsis_gym.parallel_env("neutral_hold")
    env.reset(seed=0)
    view = env.controller_view()
    assert view.others is None
    assert view.human.names == HAND_NAMES


def test_controller_view_keeps_positional_construction():
    bounds = HumanBounds()
    env = rsis_gym.parallel_env("planar_reach")
    env.reset(seed=0)
    est = env.controller_view().human
    view = ControllerView(np.zeros(2), np.zeros(2), est, bounds, 0.05)
    assert view.workcell is None and view.others is None and view.payload is None and view.time == 0.0
