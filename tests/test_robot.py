"""RobotModel: Pinocchio kinematics from the MJCF agree with MuJoCo and with finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from rsis_gym.robot import ROBOTS, RobotModel, RobotModelError
from rsis_gym.state import Payload

N_CONFIGS = 10
FD_STEP = 1e-6


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def robot(request) -> RobotModel:
    return RobotModel.load(request.param)


@pytest.fixture(scope="module")
def mj_model(robot) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(robot.path))


def random_state(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = rng.uniform(robot.limits.lower, robot.limits.upper)
    dq = rng.uniform(-robot.limits.velocity, robot.limits.velocity)
    return q, dq


def joint_pose(robot: RobotModel, q: np.ndarray, joint: int) -> pin.SE3:
    """Placement of a Pinocchio joint, computed independently of RobotModel.kinematics."""
    data = robot.pin_model.createData()
    pin.forwardKinematics(robot.pin_model, data, q)
    return pin.SE3(data.oMi[joint])


def body_points(robot: RobotModel, kin, rng: np.random.Generator, joints: tuple[int, ...]):
    """One random point on the surface of every capsule, and its coordinates in the capsule's joint frame."""
    a, b, radius = kin.capsules
    t = rng.uniform(0.0, 1.0, size=len(radius))
    offset = rng.normal(size=(len(radius), 3))
    offset *= (radius / np.linalg.norm(offset, axis=1))[:, None]
    world = a + t[:, None] * (b - a) + offset
    local = np.array([joint_pose(robot, kin.q, j).actInv(p) for j, p in zip(joints, world)])
    return world, local


def world_points(robot: RobotModel, q: np.ndarray, joints: tuple[int, ...], local: np.ndarray) -> np.ndarray:
    return np.array([joint_pose(robot, q, j).act(p) for j, p in zip(joints, local)])


def set_qpos(robot: RobotModel, mj: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> None:
    for name, value in zip(robot.joint_names, q):
        data.qpos[mj.joint(name).qposadr[0]] = value


# --- capsules against MuJoCo ---------------------------------------------------------------


def test_capsules_are_the_robot_capsule_geoms_of_the_mjcf(robot, mj_model):
    expected = [
        mj_model.geom(g).name
        for g in range(mj_model.ngeom)
        if mj_model.geom(g).name.startswith("robot/") and mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
    ]
    assert sorted(robot.capsule_names) == sorted(expected)
    assert robot.n_capsules == len(expected)


def test_capsule_end_points_match_mujoco_geom_frames(robot, mj_model):
    rng = np.random.default_rng(0)
    data = mujoco.MjData(mj_model)
    for _ in range(N_CONFIGS):
        q, dq = random_state(robot, rng)
        set_qpos(robot, mj_model, data, q)
        mujoco.mj_kinematics(mj_model, data)
        a, b, radius = robot.kinematics(q, dq).capsules
        for k, name in enumerate(robot.capsule_names):
            g = mj_model.geom(name).id
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
            half = mj_model.geom_size[g, 1]
            ends = np.array([data.geom_xpos[g] - half * axis, data.geom_xpos[g] + half * axis])
            # MuJoCo's geom z may point either way along the axis: compare the unordered end points.
            if np.linalg.norm(ends[0] - a[k]) > np.linalg.norm(ends[1] - a[k]):
                ends = ends[::-1]
            np.testing.assert_allclose(a[k], ends[0], atol=1e-9, err_msg=name)
            np.testing.assert_allclose(b[k], ends[1], atol=1e-9, err_msg=name)
            assert radius[k] == pytest.approx(mj_model.geom_size[g, 0])


def test_frame_position_matches_mujoco_site(robot, mj_model):
    rng = np.random.default_rng(1)
    data = mujoco.MjData(mj_model)
    site = next(mj_model.site(s).name for s in range(mj_model.nsite) if mj_model.site(s).name.startswith("robot/"))
    for _ in range(N_CONFIGS):
        q, _ = random_state(robot, rng)
        set_qpos(robot, mj_model, data, q)
        mujoco.mj_kinematics(mj_model, data)
        np.testing.assert_allclose(robot.frame_position(q, site), data.site(site).xpos, atol=1e-9)


def test_kinematics_is_a_snapshot(robot):
    """A Kinematics keeps its state when the robot computes another one (shared Pinocchio data)."""
    rng = np.random.default_rng(2)
    q1, dq1 = random_state(robot, rng)
    q2, dq2 = random_state(robot, rng)
    first = robot.kinematics(q1, dq1)
    a1 = first.capsules.a.copy()
    cap = np.arange(robot.n_capsules)
    jac1, drift1 = first.point_jacobian(cap, a1), first.point_drift(cap, a1)
    robot.kinematics(q2, dq2).capsules  # noqa: B018 - overwrites the shared Pinocchio data
    fresh = RobotModel(robot.path).kinematics(q1, dq1)
    np.testing.assert_array_equal(first.capsules.a, a1)
    np.testing.assert_allclose(first.point_jacobian(cap, a1), jac1)
    np.testing.assert_allclose(first.point_drift(cap, a1), drift1)
    np.testing.assert_allclose(fresh.point_drift(cap, a1), drift1, atol=1e-12)


# --- derivatives against finite differences ------------------------------------------------


@pytest.mark.parametrize("with_payload", [False, True], ids=["links", "payload"])
def test_point_derivatives_match_finite_differences(robot, with_payload):
    rng = np.random.default_rng(3)
    payload = Payload(joint=robot.nq, a=np.array([0.02, 0.0, 0.01]), b=np.array([0.12, 0.05, 0.0]), radius=0.04)
    payload = payload if with_payload else None
    joints = robot.capsule_joints + ((payload.joint,) if payload else ())
    for _ in range(N_CONFIGS):
        q, dq = random_state(robot, rng)
        kin = robot.kinematics(q, dq, payload)
        world, local = body_points(robot, kin, rng, joints)
        cap = np.arange(len(joints))
        jac = kin.point_jacobian(cap, world)
        assert jac.shape == (len(joints), 3, robot.nq)
        fd_jac = np.stack(
            [
                (
                    world_points(robot, q + FD_STEP * e, joints, local)
                    - world_points(robot, q - FD_STEP * e, joints, local)
                )
                / (2 * FD_STEP)
                for e in np.eye(robot.nq)
            ],
            axis=-1,
        )
        np.testing.assert_allclose(jac, fd_jac, atol=1e-7)
        # ċ = J_c θ̇ along q(t) = q + t θ̇.
        fd_vel = (
            world_points(robot, q + FD_STEP * dq, joints, local) - world_points(robot, q - FD_STEP * dq, joints, local)
        ) / (2 * FD_STEP)
        np.testing.assert_allclose(kin.point_velocity(cap, world), fd_vel, atol=1e-6)
        np.testing.assert_allclose(kin.point_velocity(cap, world), jac @ dq, atol=1e-12)
        # H_c = J̇_c θ̇ is c̈ along q(t) = q + t θ̇ (u = θ̈ = 0): second central difference.
        h = 1e-4
        fd_acc = (
            world_points(robot, q + h * dq, joints, local)
            - 2 * world_points(robot, q, joints, local)
            + world_points(robot, q - h * dq, joints, local)
        ) / h**2
        np.testing.assert_allclose(kin.point_drift(cap, world), fd_acc, atol=1e-5 * max(1.0, np.abs(fd_acc).max()))


def test_point_functions_broadcast_like_loops(robot):
    rng = np.random.default_rng(4)
    kin = robot.kinematics(*random_state(robot, rng))
    cap = rng.integers(0, robot.n_capsules, size=(4, 3))
    points = rng.normal(size=(4, 3, 3))
    jac, vel, drift = kin.point_jacobian(cap, points), kin.point_velocity(cap, points), kin.point_drift(cap, points)
    assert jac.shape == (4, 3, 3, robot.nq) and vel.shape == drift.shape == (4, 3, 3)
    for idx in np.ndindex(cap.shape):
        one_cap, one_point = np.array(cap[idx]), points[idx]
        np.testing.assert_allclose(jac[idx], kin.point_jacobian(one_cap, one_point), atol=1e-14)
        np.testing.assert_allclose(vel[idx], kin.point_velocity(one_cap, one_point), atol=1e-14)
        np.testing.assert_allclose(drift[idx], kin.point_drift(one_cap, one_point), atol=1e-14)


def test_static_capsules_do_not_move(robot):
    rng = np.random.default_rng(5)
    kin = robot.kinematics(*random_state(robot, rng))
    for name in robot.static_capsules:
        k = robot.capsule_names.index(name)
        point = kin.capsules.b[k]
        np.testing.assert_array_equal(kin.point_jacobian(np.array(k), point), 0.0)
        np.testing.assert_array_equal(kin.point_drift(np.array(k), point), 0.0)
    moving = [k for k, n in enumerate(robot.capsule_names) if n not in robot.static_capsules]
    assert np.abs(kin.point_jacobian(np.array(moving), kin.capsules.b[moving])).max() > 0.1


# --- payload -------------------------------------------------------------------------------


def test_payload_capsule_moves_with_its_joint(robot):
    rng = np.random.default_rng(6)
    joint = 1  # the first joint: only dof 0 may move the payload
    payload = Payload(joint=joint, a=np.array([0.1, 0.0, 0.05]), b=np.array([0.3, 0.1, 0.0]), radius=0.07)
    for _ in range(N_CONFIGS):
        q, dq = random_state(robot, rng)
        bare, loaded = robot.kinematics(q, dq), robot.kinematics(q, dq, payload)
        assert len(loaded.capsules.radius) == robot.n_capsules + 1
        for x, y in zip(bare.capsules, loaded.capsules):
            np.testing.assert_array_equal(x, y[:-1])
        pose = joint_pose(robot, q, joint)
        np.testing.assert_allclose(loaded.capsules.a[-1], pose.act(payload.a), atol=1e-12)
        np.testing.assert_allclose(loaded.capsules.b[-1], pose.act(payload.b), atol=1e-12)
        assert loaded.capsules.radius[-1] == payload.radius
        expected_support = np.zeros(robot.nq)
        expected_support[0] = 1.0
        np.testing.assert_array_equal(loaded.support[-1], expected_support)
        jac = loaded.point_jacobian(np.array(robot.n_capsules), loaded.capsules.b[-1])
        np.testing.assert_array_equal(jac[:, 1:], 0.0)


def test_payload_changes_are_seen(robot):
    """Kinematics never reuses the capsule of a different payload."""
    q, dq = robot.neutral, np.zeros(robot.nq)
    first = Payload(joint=robot.nq, a=np.zeros(3), b=np.array([0.1, 0.0, 0.0]), radius=0.05)
    second = Payload(joint=robot.nq, a=np.zeros(3), b=np.array([0.0, 0.2, 0.0]), radius=0.05)
    b1 = robot.kinematics(q, dq, first).capsules.b[-1]
    b2 = robot.kinematics(q, dq, second).capsules.b[-1]
    assert np.linalg.norm(b1 - b2) == pytest.approx(np.hypot(0.1, 0.2))
    np.testing.assert_array_equal(robot.kinematics(q, dq, first).capsules.b[-1], b1)
    listed = Payload(joint=robot.nq, a=[0.0, 0.0, 0.0], b=[0.0, 0.2, 0.0], radius=0.05)
    np.testing.assert_array_equal(robot.kinematics(q, dq, listed).capsules.b[-1], b2)


def test_payload_with_bad_joint_is_rejected(robot):
    payload = Payload(joint=robot.nq + 1, a=np.zeros(3), b=np.ones(3), radius=0.05)
    with pytest.raises(RobotModelError, match=r"Payload.joint must be a Pinocchio joint index in \[0, "):
        robot.kinematics(robot.neutral, np.zeros(robot.nq), payload)


def test_payload_with_bad_shape_is_rejected(robot):
    payload = Payload(joint=robot.nq, a=np.zeros(2), b=np.ones(3), radius=0.05)
    with pytest.raises(RobotModelError, match=r"must have shape \(3,\), got \(2,\)"):
        robot.kinematics(robot.neutral, np.zeros(robot.nq), payload)


def test_payload_with_negative_radius_is_rejected(robot):
    payload = Payload(joint=robot.nq, a=np.zeros(3), b=np.ones(3), radius=-0.05)
    with pytest.raises(RobotModelError, match="Payload.radius must be a finite number >= 0"):
        robot.kinematics(robot.neutral, np.zeros(robot.nq), payload)


# --- limits --------------------------------------------------------------------------------


def test_limits_are_read_from_the_mjcf(robot, mj_model):
    for i, name in enumerate(robot.joint_names):
        low, high = mj_model.joint(name).range
        assert robot.limits.lower[i] == pytest.approx(low)
        assert robot.limits.upper[i] == pytest.approx(high)
    for field, numeric in [("velocity", "velocity_limit"), ("acceleration", "acceleration_limit")]:
        np.testing.assert_array_equal(getattr(robot.limits, field), mj_model.numeric(f"rsis/{numeric}").data)
    np.testing.assert_array_equal(robot.neutral, mj_model.numeric("rsis/neutral").data)
    assert np.all(robot.limits.lower < robot.limits.upper)
    assert np.all(robot.limits.velocity > 0) and np.all(robot.limits.acceleration > 0)
    assert np.all((robot.limits.lower <= robot.neutral) & (robot.neutral <= robot.limits.upper))


def test_planar2link_limits_are_the_papers_with_a_wider_elbow():
    # θ1 ∈ [−2π/3, 2π/3] as in the paper (Section IV-D); θ2 ∈ [−3π/4, 3π/4] instead of the paper's
    # [−π/2, π/2], under which a hand at the outside of the fully bent elbow corners the arm.
    limits = RobotModel.load("planar2link").limits
    np.testing.assert_allclose(limits.lower, [-2 * np.pi / 3, -3 * np.pi / 4], atol=1e-7)
    np.testing.assert_allclose(limits.upper, [2 * np.pi / 3, 3 * np.pi / 4], atol=1e-7)


def test_planar2link_neutral_pose_is_straight_along_x():
    robot = RobotModel.load("planar2link")
    a, b, _ = robot.kinematics(robot.neutral, np.zeros(2)).capsules
    np.testing.assert_allclose(a, [[0, 0, 0], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(b, [[1, 0, 0], [2, 0, 0]], atol=1e-12)


# --- bad input -----------------------------------------------------------------------------


def test_wrong_q_shape_is_rejected(robot):
    with pytest.raises(RobotModelError, match=rf"expected q of shape \({robot.nq},\), got shape \({robot.nq + 1},\)"):
        robot.kinematics(np.zeros(robot.nq + 1), np.zeros(robot.nq))


def test_wrong_dq_shape_is_rejected(robot):
    with pytest.raises(RobotModelError, match=rf"expected dq of shape \({robot.nq},\), got shape \(1, {robot.nq}\)"):
        robot.kinematics(np.zeros(robot.nq), np.zeros((1, robot.nq)))


def test_frame_position_rejects_wrong_q_shape(robot):
    with pytest.raises(RobotModelError, match=rf"expected q of shape \({robot.nq},\)"):
        robot.frame_position(np.zeros(robot.nq - 1), "universe")


def test_unknown_frame_is_rejected(robot):
    with pytest.raises(RobotModelError, match=r"unknown frame 'robot/nose'; expected one of \[.*'universe'"):
        robot.frame_position(robot.neutral, "robot/nose")


def test_unknown_robot_is_rejected():
    with pytest.raises(
        RobotModelError, match=r"unknown robot 'ur5'; expected one of \['lrmate200id7l', 'planar2link'\]"
    ):
        RobotModel.load("ur5")


def test_missing_file_is_rejected(tmp_path):
    with pytest.raises(RobotModelError, match=r"robot MJCF '.*nowhere.xml' does not exist"):
        RobotModel(tmp_path / "nowhere.xml")


ONE_LINK = """
<mujoco model="onelink">
  <custom>
    {numerics}
  </custom>
  <worldbody>
    <body name="robot/link1">
      <joint name="joint1" type="hinge" axis="0 0 1" range="-1 1"/>
      <geom name="{geom}" type="capsule" size="0.05" fromto="0 0 0 1 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""
NUMERICS = {
    "velocity_limit": '<numeric name="rsis/velocity_limit" data="2"/>',
    "acceleration_limit": '<numeric name="rsis/acceleration_limit" data="8"/>',
    "neutral": '<numeric name="rsis/neutral" data="0"/>',
}


def write_one_link(tmp_path, numerics=NUMERICS, geom="robot/link1"):
    path = tmp_path / "onelink.xml"
    path.write_text(ONE_LINK.format(numerics="\n    ".join(numerics.values()), geom=geom))
    return path


def test_inline_mjcf_loads(tmp_path):
    robot = RobotModel(write_one_link(tmp_path))
    assert robot.capsule_names == ("robot/link1",)
    np.testing.assert_allclose(robot.kinematics([0.5], [0.0]).capsules.b, [[np.cos(0.5), np.sin(0.5), 0.0]], atol=1e-12)


def test_missing_velocity_limit_numeric_is_rejected(tmp_path):
    numerics = {k: v for k, v in NUMERICS.items() if k != "velocity_limit"}
    with pytest.raises(
        RobotModelError, match=r"onelink.xml: robot MJCF lacks <numeric name='rsis/velocity_limit'> with 1 values"
    ):
        RobotModel(write_one_link(tmp_path, numerics))


def test_numeric_of_wrong_size_is_rejected(tmp_path):
    numerics = {**NUMERICS, "neutral": '<numeric name="rsis/neutral" data="0 0"/>'}
    with pytest.raises(RobotModelError, match=r"<numeric name='rsis/neutral'> has 2 values, expected 1"):
        RobotModel(write_one_link(tmp_path, numerics))


def test_mjcf_without_robot_capsules_is_rejected(tmp_path):
    with pytest.raises(RobotModelError, match=r"no 'robot/...' capsule geoms found"):
        RobotModel(write_one_link(tmp_path, geom="link1"))


def test_malformed_mjcf_is_rejected(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    with pytest.raises(RobotModelError, match="broken.xml: not a valid robot MJCF"):
        RobotModel(path)
