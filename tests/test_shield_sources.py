"""Constraint sources (shields.sources): the seam, the static workcell, the other hands; and settings that fail closed."""

import gymnasium as gym
import numpy as np
import pytest

import rsis_gym  # noqa: F401
from rsis_gym.robot import RobotModel
from rsis_gym.state import HumanBounds
from shields import SafeSetAlgorithm, SafeSetShield, ShieldConfigError
from shields.sources import HumanSource, SourceRows, WorkcellSource
from shields.sources.workcell import CELL_CLEARANCE


class _Wall:
    """A source from outside the package: a virtual wall ``x ≤ 0.3`` for the tool tip (one file, one class)."""

    name = "wall"

    def bind(self, shield):
        self.shield = shield

    def max_rows(self):
        return 1

    def rows(self, step):
        robot = self.shield.robot
        kin = robot.kinematics(step.q, step.dq)
        tip = kin.capsules.b[-1]
        J = kin.point_jacobian(np.array(robot.n_capsules - 1), tip)
        v = J @ step.dq
        # x_{k+1} ≤ 0.3 with the tip's acceleration held: x + v t + ½ J u t² ≤ 0.3, braking room left.
        dt = step.dt
        G = 0.5 * dt * dt * J[0][None]
        h = np.array([0.3 - tip[0] - v[0] * dt - max(v[0], 0.0) ** 2 / 20.0])
        return SourceRows(G, h, -np.inf, 0.3 - tip[0])


def test_a_new_source_is_one_class():
    robot = RobotModel.load("planar2link")
    shield = SafeSetAlgorithm(robot, d_min=0.1, sources=[HumanSource(), _Wall()])
    env = SafeSetShield(gym.make("rsis/PlanarReach-v0", human="waypoints"), timing=False)
    env.algorithm = shield
    env.reset(seed=0)
    for _ in range(60):  # push the tip towards +x as hard as possible
        *_, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        assert env.unwrapped.core.world.tcp[0] <= 0.3 + 1e-3 or info["shield_status"] in ("fallback", "stop")
    with pytest.raises(ShieldConfigError, match="rows"):
        SafeSetAlgorithm(robot, d_min=0.1, sources=[object()])


def test_the_shield_never_drives_the_arm_into_the_table():
    """Random actions that keep pushing the arm down: no link touches the table, none comes within the clearance."""
    env = SafeSetShield(gym.make("rsis/NeutralHold-v0", human="waypoints"), timing=False)
    world = env.unwrapped.core.world
    table = world.workcell
    from shields._box import segments_boxes

    robot = env.algorithm.robot
    moving = np.array([i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules])
    worst = np.inf
    for seed in range(3):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(150):
            a = rng.uniform(-1, 1, 6).astype(np.float32)
            a[1] = 1.0  # J2 forward: the upper arm leans towards the table
            a[2] = -1.0  # J3: the forearm goes down
            env.step(a)
            kin = robot.kinematics(world.q, world.dq)
            dist, _, _ = segments_boxes(kin.capsules.a[moving], kin.capsules.b[moving], table.centre, table.rotation,
                                        table.half_size)
            worst = min(worst, float((dist[:, 0] - kin.capsules.radius[moving]).min()))
            assert not world.robot_env_contact
    assert worst > 0.5 * CELL_CLEARANCE


def test_without_the_workcell_source_the_same_push_reaches_the_table():
    """Control for the test above: SSA without the cell rows and without the stop lets the arm hit the table."""
    env = SafeSetShield(gym.make("rsis/NeutralHold-v0", human="waypoints"), timing=False, stop=False)
    env.algorithm = SafeSetAlgorithm(env.algorithm.robot, d_min=0.2, sources=[HumanSource()], stop=False)
    world = env.unwrapped.core.world
    touched = False
    for seed in range(3):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(150):
            a = rng.uniform(-1, 1, 6).astype(np.float32)
            a[1], a[2] = 1.0, -1.0
            env.step(a)
            touched |= world.robot_env_contact
    assert touched


def test_workcell_rows_come_after_the_humans_and_name_their_distance():
    env = gym.make("rsis/PickPlace-v0", human="waypoints")
    env.reset(seed=0)
    view = env.unwrapped.controller_view()
    assert view.workcell is not None and len(view.workcell) == 1
    robot = env.unwrapped.robot
    shield = SafeSetAlgorithm(robot, d_min=0.05, max_parts=1)
    assert [type(s) for s in shield.sources] == [HumanSource, WorkcellSource]
    cell_only = SafeSetAlgorithm(robot, d_min=0.05, max_parts=1, sources=[WorkcellSource()])
    _, diag = cell_only.filter(view, np.zeros(6))
    from shields._box import segments_boxes

    kin = robot.kinematics(view.q, view.dq)
    guarded = [robot.capsule_names.index(n) for n in ("robot/link2", "robot/link3", "robot/link4", "robot/link5",
                                                       "robot/tool")]  # link 1 only turns about the vertical
    dist, _, _ = segments_boxes(kin.capsules.a[guarded], kin.capsules.b[guarded], view.workcell.centre,
                                view.workcell.rotation, view.workcell.half_size)
    clearance = dist[:, 0] - kin.capsules.radius[guarded]
    # Pairs whose closest point no joint can move along the normal have no row (link 2's lower end on
    # the J2 axis at the zero pose); the others' distances are the exact segment–box distances.
    assert np.any(np.isclose(diag.min_distance, clearance, atol=1e-12, rtol=0))
    assert diag.min_distance >= clearance.min() - 1e-12
    assert 0 < diag.constraint.G.shape[0] <= len(guarded)


def test_a_ram_cannot_push_the_arm_into_the_other_hand():
    """Every part but the tool keeps d_min from the hand it hands over to (rows of the other hands)."""
    env = SafeSetShield(gym.make("rsis/PlanarReach-v0", human="waypoints"), timing=False)
    env.reset(seed=0)
    shield = env.algorithm
    view = env.unwrapped.controller_view()
    assert view.others is not None
    off = SafeSetAlgorithm(shield.robot, d_min=0.1, sources=[HumanSource(others=False)], max_parts=1)
    n_rows = shield.filter(view, np.zeros(2))[1].constraint.G.shape[0]
    n_rows_off = off.filter(view, np.zeros(2))[1].constraint.G.shape[0]
    assert n_rows > n_rows_off  # link 1 and the tool get rows for the left hand


@pytest.mark.parametrize("bad, pattern", [
    (dict(D=float("inf")), "D must be a positive finite"),
    (dict(d_min="0.1"), "d_min must be a positive finite"),
    (dict(k_phi=True), "k_phi must be a positive finite"),
    (dict(eta=float("nan")), "eta must be a positive finite"),
    (dict(stop="yes"), "stop must be True or False"),
    (dict(stop_margin=-0.01), "stop_margin"),
    (dict(stop_substeps=0), "stop_substeps"),
])
def test_settings_that_void_the_guarantee_are_errors(bad, pattern):
    with pytest.raises(ShieldConfigError, match=pattern):
        SafeSetAlgorithm(RobotModel.load("lrmate200id7l"), **{"d_min": 0.05, **bad})


@pytest.mark.parametrize("bounds, pattern", [
    (dict(keep_out_radius=1e-6), "keep_out_radius"),
    (dict(keep_out_height=0.2), "keep_out_height"),
])
def test_keep_out_that_lets_a_hand_reach_the_static_base_is_refused(bounds, pattern):
    env = gym.make("rsis/NeutralHold-v0", human_bounds=bounds)
    with pytest.raises(ShieldConfigError, match=pattern):
        SafeSetShield(env)


def test_the_humans_view_is_refused():
    with pytest.raises(TypeError, match="human"):
        SafeSetShield(gym.make("rsis/NeutralHoldHuman-v0"))


def test_check_bounds_accepts_the_shipped_tasks():
    for env_id in ("rsis/PlanarReach-v0", "rsis/NeutralHold-v0", "rsis/PickPlace-v0"):
        SafeSetShield(gym.make(env_id))
    assert HumanBounds().keep_out_radius > 0


def test_a_carried_workpiece_resting_on_the_table_may_not_be_pressed_into_it():
    """A payload still on the table may only be lifted off: pressing it down or sliding it is refused."""
    import gymnasium as gym

    from planners.expert import PickPlaceExpert
    from shields import SafeSetShield

    env = SafeSetShield(gym.make("rsis/PickPlace-v0", human="waypoints"), timing=False)
    obs, _ = env.reset(seed=0)
    expert = PickPlaceExpert(env)
    base = env.unwrapped
    for _ in range(200):
        obs, *_ = env.step(expert.predict(obs)[0])
        if base.core.world.grasped:
            break
    assert base.core.world.grasped
    view = base.controller_view()
    robot = base.robot
    kin = robot.kinematics(view.q, view.dq, view.payload)
    k = robot.n_capsules  # the payload's capsule (last)
    point = kin.capsules.a[k]
    J = robot.kinematics(view.q, view.dq, view.payload).point_jacobian(np.array([k]), point[None])[0]
    down = np.linalg.lstsq(J, np.array([0.0, 0.0, -2.0]), rcond=None)[0]
    alg = env.algorithm
    _, diag = alg.filter(view, down)
    assert diag.active  # pressing the resting workpiece down is modified
    _, diag_up = alg.filter(view, -down)
    G, h = diag_up.constraint
    assert np.all(G @ (-down) <= h + 1e-9)  # lifting it satisfies every row
    side = np.linalg.lstsq(J, np.array([3.0, 0.0, 0.0]), rcond=None)[0]  # sliding it over the table
    assert np.any(G @ side > h + 1e-9)
