"""The simulated world: MuJoCo model and data, robot dynamics, human hands, suction, contacts.

Robot input is joint acceleration, u = θ̈ (paper Section III-B, ẋ_R = f + g u). Each control
period the world realises it with real MuJoCo dynamics:

* a free-space computed-torque feed-forward τ = M(θ) u + bias(θ, θ̇) (MuJoCo's mass matrix and
  bias forces of the last physics step), applied through ``qfrc_applied`` and held over the
  period;
* plus a stiff velocity servo whose reference velocity integrates u inside MuJoCo (an
  ``integrator`` actuator state reset to θ̇ every period), which removes the drift of the held
  torque as the configuration changes and absorbs the load of a carried workpiece.

So the realised acceleration is u (within 0.3 % in the tests) up to contacts (a hand or the
table pushing the arm) and joint-range limits, which stay physical. Human hands are mocap bodies
moved by :class:`HandDynamics`; their poses are refreshed ``human_substeps`` times per control
period.

Contacts. After every physics chunk the world reads MuJoCo's contacts through one table of bit
codes per geom pair, and ORs them over the period:

* ``collision``: a robot–obstacle-hand contact (the hands the task says to avoid);
* ``human_contact``: a robot contact with *any* human geom, the receiving hand included;
* ``unsafe_contact``: a contact the shield promises to prevent while the robot moves: any robot
  geom touching an obstacle hand, or a robot geom other than the tool (the geoms of the last
  joint's body) touching a hand it hands over to;
* ``touched``: a robot contact with anything a human moves: the hands and what they carry (the
  geoms of mocap bodies and their subtrees, e.g. PickPlace's target box). A touched robot can be
  pushed, which no controller of a back-drivable arm prevents;
* ``robot_env_contact``: any robot contact that is not with an obstacle hand (the table, task
  objects, a receiving hand);
* ``contact_speed``: the largest |θ̇| of the robot joints [rad/s] at the chunks where a
  robot–human contact (any hand) was seen, 0.0 if none: it tells a contact while the arm moves
  from one at standstill (the certified stop's promise).

Final state. ``mj_step`` leaves geom poses and contacts as computed at the *start* of its last
physics step, one timestep behind ``qpos``. So after the last chunk the world runs
``mj_kinematics`` and ``mj_collision`` on the final ``qpos`` / mocap poses: distances
(``capsule_segments``, ``hand_distances``, ``min_distance``), site and body poses (the tool
tip) and the last contact sample describe the state the observation describes. The physics of
a given input sequence is unchanged (the next ``mj_step`` recomputes everything from ``qpos``,
``qvel``, ``act``; tested), but MuJoCo's constraint rows are cleared (``nefc`` is 0 between
steps). Distances come from geom poses (robot capsules vs hand spheres, radii subtracted).

The static workcell (``cell/...`` geoms) is read once into :attr:`World.workcell`.

Articulated body (``human_model="body"``). ``assets/human_body.xml`` is attached to the scene
(torso, neck, head, arms; :mod:`rsis_gym.human_body`), and every one of its geoms is a human geom
for the contact codes above, an obstacle like the obstacle hands (only a non-obstacle hand keeps
its role). The arm bodies are posed by the IK each physics chunk, the elbows along the period's
chord as the hands; ``min_distance`` covers every part (:meth:`World.part_distances`), and
:meth:`World.skeleton` gives the true joints the perception model tracks.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from rsis_gym.human import HandDynamics
from rsis_gym.human_body import BODY_XML, LIMBS, SPHERES, BodyModel, arm_quaternions
from rsis_gym.options import HUMAN_MODELS, RSISOptionError
from rsis_gym.robot import ASSETS, RobotModel
from rsis_gym.state import HumanBounds
from rsis_gym.workcell import Workcell

HAND_NAMES = ("human/left_hand", "human/right_hand")
#: Skin colour of the body's hands (the hands-only model keeps its green / red spheres).
SKIN = (0.90, 0.72, 0.60, 1.0)

#: Where the left hand holds the target box, relative to the hand centre [m].
TARGET_OFFSET = np.array([-0.17, 0.0, -0.07])
#: Fastest tool-tip speed [m/s] at which the suction cup can seal on the workpiece (``set_suction``).
GRASP_SPEED = 0.1

#: Gain [N·m·s/rad per unit joint inertia] of the velocity servo that tracks ∫u dt.
SERVO_GAIN = 200.0


class World:
    """MuJoCo model/data of one scene plus the robot model the controller uses.

    Args:
        scene: MJCF scene file name under ``rsis_gym/assets`` (or a path).
        robot: name of the robot (its MJCF is included by the scene).
        bounds: human-motion bounds the hands obey.
        control_dt: control period [s]; a multiple of the physics timestep.
        human_substeps: how many times per control period hand poses are refreshed and contacts
            checked.
        planar: hands move in the robot's plane z = 0.
        obstacles: indices of the hands (0 left, 1 right) the robot must avoid; ``collision`` and
            ``min_distance`` refer to these (a hand receiving the workpiece is the task's goal).
        human_model: ``"hands"`` (two spheres) or ``"body"`` (the articulated person of
            :mod:`rsis_gym.human_body`, attached from ``assets/human_body.xml``; every body part
            is an obstacle, a non-obstacle hand stays the only part that is not).
    """

    def __init__(self, scene: str | Path, robot: str, bounds: HumanBounds, control_dt: float,
                 human_substeps: int = 5, planar: bool = False, obstacles: tuple[int, ...] = (0, 1),
                 human_model: str = "hands", body_stance: float = 0.0):
        if human_model not in HUMAN_MODELS:
            raise RSISOptionError(f"unknown human_model {human_model!r}; expected one of {list(HUMAN_MODELS)}")
        if human_model == "body" and planar:
            raise RSISOptionError("human_model='body' needs a 3-D task; the planar arm's hands move in its plane")
        path = Path(scene)
        if not path.is_absolute():
            path = ASSETS / path
        spec = mujoco.MjSpec.from_file(str(path))
        self.human_model = human_model
        if human_model == "body":
            _attach_body(spec, body_stance)
        self.robot = RobotModel.load(robot)
        self._add_servos(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._set_timing(control_dt, human_substeps)
        self._index_robot_joints()
        self._classify_geoms(obstacles, human_model)
        self._index_capsules_and_hands()
        #: The articulated body (``human_model="body"``), else ``None``.
        self.body = BodyModel.from_model(self.model) if human_model == "body" else None
        if self.body is not None:
            _check_keep_out(self.body, bounds, body_stance)
        self.hands = HandDynamics(bounds, len(HAND_NAMES), planar_z=0.0 if planar else None,
                                  reach=None if self.body is None else self.body.ik)
        self.bounds = bounds
        self._elbows = np.zeros((2, 3))
        self._elbow_state: tuple[np.ndarray, np.ndarray] | None = None
        if self.body is not None:
            self._index_body_parts()
        self._index_task_objects()

    def _set_timing(self, control_dt: float, human_substeps: int) -> None:
        """Physics substeps per control period, and the chunks at which hands and contacts are refreshed."""
        m = self.model
        timestep = m.opt.timestep
        n_sub = round(control_dt / timestep)
        if n_sub < 1 or abs(n_sub * timestep - control_dt) > 1e-9:
            raise RSISOptionError(
                f"control_dt must be a positive multiple of the physics timestep {timestep} s, got {control_dt}"
            )
        self.control_dt = float(control_dt)
        self._servo_ff = timestep * self._servo_gain
        self.n_substeps = n_sub
        chunks = max(1, min(int(human_substeps), n_sub))
        while n_sub % chunks:
            chunks -= 1
        self._chunks = chunks
        self._chunk_steps = n_sub // chunks
        self._fractions = (np.arange(1, chunks + 1) / chunks)[:, None, None]

    def _index_robot_joints(self) -> None:
        """Addresses of the robot's joints (same names in MuJoCo and Pinocchio) and servos."""
        m = self.model
        nq = self.robot.nq
        self._qadr = np.array([m.joint(n).qposadr[0] for n in self.robot.joint_names])
        self._dadr = np.array([m.joint(n).dofadr[0] for n in self.robot.joint_names])
        if not (np.all(np.diff(self._qadr) == 1) and np.all(np.diff(self._dadr) == 1)):
            raise ValueError("robot joints must be contiguous in the scene's qpos/qvel")
        self._qs = slice(int(self._qadr[0]), int(self._qadr[0]) + nq)
        self._ds = slice(int(self._dadr[0]), int(self._dadr[0]) + nq)
        self._act = slice(0, nq)  # the servos are the scene's first actuators

    def _classify_geoms(self, obstacles: tuple[int, ...], human_model: str) -> None:
        """Each geom's kind (robot, obstacle, other human part, scene) and the contact-code table."""
        m = self.model
        # By prefix (docs/design.md naming).
        names = [m.geom(i).name for i in range(m.ngeom)]
        self.robot_geoms = np.array([i for i, n in enumerate(names) if n.startswith("robot/")])
        self.human_geoms = np.array([i for i, n in enumerate(names) if n.startswith("human/")])
        bad = [i for i in obstacles if i not in range(len(HAND_NAMES))]
        if bad or not obstacles:
            raise ValueError(
                f"obstacles must be a non-empty subset of hand indices 0..{len(HAND_NAMES) - 1}, got {obstacles}"
            )
        self.obstacles = tuple(int(i) for i in obstacles)
        kind = np.zeros(m.ngeom, dtype=np.int8)
        kind[self.robot_geoms] = 1
        kind[self.human_geoms] = 4  # human geoms that are not obstacles (e.g. a receiving hand)
        if human_model == "body":  # every part is an obstacle but a hand the task says is not
            kind[self.human_geoms] = 2
            kind[[m.geom(HAND_NAMES[i]).id for i in range(len(HAND_NAMES)) if i not in self.obstacles]] = 4
        else:
            kind[[m.geom(HAND_NAMES[i]).id for i in self.obstacles]] = 2
        self._geom_kind = kind
        # Pair tables indexed by g1 * ngeom + g2 (obstacles: the hands the robot must avoid;
        # anything else: table, objects, a receiving hand).
        # One table of bit codes: 1 = robot–obstacle contact, 2 = robot–anything-else contact,
        # 4 = robot–any-human contact (obstacle or not), 8 = unsafe: with an obstacle, or a non-tool
        # robot geom with another human geom.
        robot_obstacle = (kind[:, None] | kind[None, :]) == 3
        other = (kind == 0) | (kind == 4)
        is_human = (kind == 2) | (kind == 4)
        is_robot = kind == 1
        robot_env = (is_robot[:, None] & other[None, :]) | (other[:, None] & is_robot[None, :])
        robot_human = (is_robot[:, None] & is_human[None, :]) | (is_human[:, None] & is_robot[None, :])
        last_body = m.jnt_bodyid[m.joint(self.robot.joint_names[-1]).id]
        is_tool = is_robot & (m.geom_bodyid == last_body)
        body = is_robot & ~is_tool
        receiving = kind == 4
        ram = (body[:, None] & receiving[None, :]) | (receiving[:, None] & body[None, :])
        unsafe = robot_obstacle | ram
        moved_body = np.zeros(m.nbody, dtype=bool)  # mocap bodies and their subtrees: moved by a human
        for body in range(1, m.nbody):
            moved_body[body] = m.body_mocapid[body] >= 0 or moved_body[m.body_parentid[body]]
        by_human = moved_body[m.geom_bodyid]
        touch = (is_robot[:, None] & by_human[None, :]) | (by_human[:, None] & is_robot[None, :])
        self._contact_code = (robot_obstacle * 1 + robot_env * 2 + robot_human * 4 + unsafe * 8 + touch * 16).astype(
            np.uint8).ravel()

    def _index_capsules_and_hands(self) -> None:
        """The robot's capsules and the hands, for distances and mocap poses."""
        m = self.model
        caps = [m.geom(n).id for n in self.robot.capsule_names]
        if np.any(np.diff(caps) != 1):
            raise ValueError("the robot's capsule geoms must be consecutive in the scene")
        self._cap_ids = np.array(caps)
        self._cap_slice = slice(caps[0], caps[-1] + 1)
        self._cap_half = m.geom_size[caps, 1].copy()
        self._cap_radius = m.geom_size[caps, 0].copy()
        self._cap_inv_len2 = 1.0 / np.maximum(4.0 * self._cap_half**2, 1e-12)
        self.hand_bodies = np.array([m.body(n).id for n in HAND_NAMES])
        self._mocap = m.body_mocapid[self.hand_bodies]
        if np.any(np.diff(self._mocap) != 1):
            raise ValueError("hand mocap bodies must be consecutive in the scene")
        self._mocap_slice = slice(int(self._mocap[0]), int(self._mocap[-1]) + 1)
        self._hand_geoms = np.array([m.geom(n).id for n in HAND_NAMES])
        self.hand_radius = m.geom_size[self._hand_geoms, 0].copy()
        self._pair_radius = self._cap_radius[:, None] + self.hand_radius[None, :]

    def _index_body_parts(self) -> None:
        """The body's arm mocap bodies and its parts (spheres, limb capsules) for distances."""
        m = self.model
        arms = ("human/left_upper_arm", "human/right_upper_arm", "human/left_forearm", "human/right_forearm")
        ids = [int(m.body_mocapid[m.body(n).id]) for n in arms]
        if np.any(np.diff(ids) != 1):
            raise ValueError("the arm mocap bodies must be consecutive in the scene")
        self._arm_mocap = slice(ids[0], ids[-1] + 1)
        self._forearm_mocap = slice(ids[2], ids[-1] + 1)
        # Body parts for distances: limb capsules and spheres (hands first, as in hand_distances).
        spheres = [f"human/{name}" for name, _ in SPHERES]
        limbs = [f"human/{name}" for name, *_ in LIMBS]
        self.part_names = tuple(spheres + limbs)
        self._part_geoms = np.array([m.geom(n).id for n in self.part_names])
        self._part_len = np.array([2.0 * m.geom_size[g, 1] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
                                   else 0.0 for g in self._part_geoms])
        self._part_len2 = np.maximum(self._part_len**2, 1e-12)
        self._cap_len2 = np.maximum(4.0 * self._cap_half**2, 1e-12)
        radius = m.geom_size[self._part_geoms, 0]
        self._part_pair_radius = self._cap_radius[:, None] + radius[None, :]
        self._part_obstacle = np.array([self._geom_kind[m.geom(n).id] == 2 for n in self.part_names])

    def _index_task_objects(self) -> None:
        """Optional task objects, the contact flags of the last step, and the workcell."""
        m = self.model
        self.workpiece = _maybe_id(m, mujoco.mjtObj.mjOBJ_BODY, "workpiece")
        self.target = _maybe_id(m, mujoco.mjtObj.mjOBJ_BODY, "target")
        self.suction = _maybe_id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "suction")
        carrier = _maybe_id(m, mujoco.mjtObj.mjOBJ_BODY, "target_carrier")
        self._carrier = int(m.body_mocapid[carrier]) if carrier >= 0 else -1
        self._tcp = _maybe_id(m, mujoco.mjtObj.mjOBJ_SITE, "robot/tcp")
        if self._tcp < 0:
            self._tcp = _maybe_id(m, mujoco.mjtObj.mjOBJ_SITE, "robot/ee")
        self._measured: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._parts: np.ndarray | None = None
        self._vec = np.zeros(m.nv)
        self._res = np.zeros(m.nv)
        #: Robot touching an obstacle hand during the last step.
        self.collision = False
        #: Robot touching the table, objects or a non-obstacle hand during the last step (checked
        #: with ``collision``; not a safety event of the shield's model, but it jolts joints).
        self.robot_env_contact = False
        #: Robot touching any human geom (receiving hand included) during the last step.
        self.human_contact = False
        #: A contact the shield promises to prevent while the robot moves (module doc).
        self.unsafe_contact = False
        #: Robot touching anything a human moves (hands, a carried box) during the last step (module doc).
        self.touched = False
        #: Largest robot |θ̇| [rad/s] at the chunks of the last step with a robot–human contact (0.0 if none).
        self.contact_speed = 0.0
        #: The static obstacles of the cell (``cell/...`` box geoms).
        self.workcell = Workcell.from_model(m)
        self.time = 0.0

    def _add_servos(self, spec: mujoco.MjSpec) -> None:
        """Velocity servos on the robot joints tracking an integrated acceleration command."""
        mj = mujoco.MjModel.from_xml_path(str(self.robot.path))
        d = mujoco.MjData(mj)
        mujoco.mj_setConst(mj, d)
        # Per-joint gain scaled by the joint's inertia at qpos0, so every joint tracks alike.
        mujoco.mj_forward(mj, d)
        diag = _mass_diagonal(mj, d)
        self._servo_gain = SERVO_GAIN * diag
        for name, inertia in zip(self.robot.joint_names, diag):
            spec.add_actuator(
                name=f"robot/servo/{name}",
                target=name,
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                dyntype=mujoco.mjtDyn.mjDYN_INTEGRATOR,
                gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                gainprm=[SERVO_GAIN * inertia] + [0.0] * 9,
                biasprm=[0.0, 0.0, -SERVO_GAIN * inertia] + [0.0] * 7,
                actlimited=False,
            )

    # ----------------------------------------------------------------------------------------
    # State
    @property
    def q(self) -> np.ndarray:
        """Robot joint positions [rad] (copy)."""
        return self.data.qpos[self._qs].copy()

    @property
    def dq(self) -> np.ndarray:
        """Robot joint velocities [rad/s] (copy)."""
        return self.data.qvel[self._ds].copy()

    @property
    def tcp(self) -> np.ndarray:
        """Tool centre point (or end point) position [m]."""
        return self.data.site_xpos[self._tcp].copy()

    @property
    def grasped(self) -> bool:
        """True while the suction weld holds the workpiece."""
        return self.suction >= 0 and bool(self.data.eq_active[self.suction])

    def reset(self, q: np.ndarray, hand_position: np.ndarray, workpiece: np.ndarray | None = None) -> None:
        """Put the robot at rest at ``q``, the hands at ``hand_position`` and place objects."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._qs] = q
        if self.workpiece >= 0 and workpiece is not None:
            jnt = m.body_jntadr[self.workpiece]
            adr = m.jnt_qposadr[jnt]
            d.qpos[adr : adr + 3] = workpiece
            d.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
        if self.suction >= 0:
            d.eq_active[self.suction] = 0
        self.hands.reset(hand_position)
        if self.body is not None:
            self._elbow_state = self.body.ik.elbow_state(self.hands.position, self.hands.velocity)
            self._elbows = self._elbow_state[0]
        self._place_hands()
        mujoco.mj_forward(m, d)
        codes = self._contacts()
        self._set_contacts(codes, float(np.abs(d.qvel[self._ds]).max()) if codes & 4 else 0.0)
        self.time = 0.0
        self._measured = None

    # ----------------------------------------------------------------------------------------
    # Dynamics
    def step(self, u: np.ndarray, hand_acceleration: np.ndarray) -> None:
        """Advance one control period with joint accelerations ``u`` and hand accelerations."""
        m, d = self.model, self.data
        # Feed-forward τ = M(θ) u + bias(θ, θ̇) (free-space computed torque; constraints such as
        # joint limits, contacts and the suction weld act on top of it, and the servo absorbs
        # the payload). M and bias are those MuJoCo computed during the last physics step.
        # The implicit integrator treats the servo's damping K_v as (M + h K_v) θ̈: add h K_v u.
        vec = self._vec
        vec[self._ds] = u
        mujoco.mj_mulM(m, d, self._res, vec)
        d.qfrc_applied[self._ds] = self._res[self._ds] + d.qfrc_bias[self._ds] + self._servo_ff * u
        d.act[self._act] = d.qvel[self._ds]
        d.ctrl[self._act] = u
        codes = 0
        speed = 0.0
        dt = self.control_dt
        p0 = self.hands.position
        self.hands.step(hand_acceleration, dt)
        # Hand poses along the period's chord, exact at the period's end.
        poses = p0 + self._fractions * (self.hands.position - p0)
        body = self._body_poses(self.body, poses) if self.body is not None else None
        last = len(poses) - 1
        for k, pose in enumerate(poses):
            if body is None:
                self._place_hands(pose)
            else:  # every mocap pose at once
                d.mocap_pos[:] = body[0][k]
                d.mocap_quat[self._arm_mocap] = body[1][k]
            mujoco.mj_step(m, d, self._chunk_steps)
            if k == last:
                # Poses and contacts of the final qpos/mocap (mj_step leaves them one timestep
                # behind; see the module docstring).
                mujoco.mj_kinematics(m, d)
                mujoco.mj_collision(m, d)
            if d.ncon:
                found = self._contacts()
                if found & 4:
                    speed = max(speed, float(np.abs(d.qvel[self._ds]).max()))
                codes |= found
        self._set_contacts(codes, speed)
        self.time += self.control_dt
        self._measured = None

    def _set_contacts(self, codes: int, speed: float) -> None:
        self.collision = bool(codes & 1)
        self.robot_env_contact = bool(codes & 2)
        self.human_contact = bool(codes & 4)
        self.unsafe_contact = bool(codes & 8)
        self.touched = bool(codes & 16)
        self.contact_speed = speed

    def _place_hands(self, position: np.ndarray | None = None) -> None:
        d = self.data
        p = self.hands.position if position is None else position
        d.mocap_pos[self._mocap_slice] = p
        if self._carrier >= 0:
            d.mocap_pos[self._carrier] = p[0] + TARGET_OFFSET
        if self.body is not None and position is None:
            d.mocap_pos[self._forearm_mocap] = self._elbows
            d.mocap_quat[self._arm_mocap] = self._arm_quaternions(self.body, p, self._elbows)

    def _body_poses(self, body: BodyModel, hands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mocap positions ``(chunks, nmocap, 3)``, arm quaternions ``(chunks, 4, 4)`` for hands ``(chunks, 2, 3)``.

        The IK runs once, at the period's end (where the hands are exact); the elbows move along
        the chord from the last period's, as the hands do, so the segment lengths are exact at
        both ends of the period and off by the chord's sag in between. The upper arms' bodies
        stay at the shoulders, the forearms' follow the elbows.
        """
        e0 = self._elbows
        self._elbow_state = body.ik.elbow_state(hands[-1], self.hands.velocity)
        self._elbows = e1 = self._elbow_state[0]
        elbows = e0 + self._fractions * (e1 - e0)
        mocap = self.data.mocap_pos
        pos = np.empty((len(hands),) + mocap.shape)
        pos[:] = mocap  # the torso and the shoulders
        pos[:, self._mocap_slice] = hands
        if self._carrier >= 0:
            pos[:, self._carrier] = hands[:, 0] + TARGET_OFFSET
        pos[:, self._forearm_mocap] = elbows
        return pos, self._arm_quaternions(body, hands, elbows)

    @staticmethod
    def _arm_quaternions(body: BodyModel, hands: np.ndarray, elbows: np.ndarray) -> np.ndarray:
        """Quaternions ``(..., 4, 4)`` of the (left, right upper arm, left, right forearm) bodies."""
        return arm_quaternions(np.concatenate([body.ik.shoulder - elbows, elbows - hands], axis=-2))

    def skeleton(self) -> tuple[np.ndarray, np.ndarray]:
        """True positions and velocities of the human's tracked points: the hands, or the body's joints.

        ``(2, 3)`` each for ``human_model="hands"``; ``(len(JOINTS), 3)`` for ``"body"``
        (:data:`rsis_gym.human_body.JOINTS`, the hands first).
        """
        hands = self.hands
        if self.body is None:
            return hands.position, hands.velocity
        return self.body.skeleton(hands.position, hands.velocity, self._elbow_state)

    def _contacts(self) -> int:
        """Bit codes of the current MuJoCo contacts: 1 robot–obstacle, 2 robot–anything else, 4 robot–human."""
        d = self.data
        if d.ncon == 0:
            return 0
        geom = d.contact.geom[: d.ncon]
        return int(np.bitwise_or.reduce(self._contact_code[geom[:, 0] * self.model.ngeom + geom[:, 1]]))

    def set_suction(self, on: bool, grasp_distance: float = 0.03) -> None:
        """Suction command: on grasps the workpiece if the tool tip is at its top and nearly still; off releases.

        A suction cup seals only on a workpiece it rests on: the tip must be within
        ``grasp_distance`` of the top and move slower than :data:`GRASP_SPEED`. (A grasp in
        passing welded a workpiece to a tool sweeping over the table, which then dragged it.)
        """
        if self.suction < 0:
            return
        d, m = self.data, self.model
        if not on:
            d.eq_active[self.suction] = 0
            return
        if d.eq_active[self.suction]:
            return
        if np.linalg.norm(self.tcp - self.workpiece_top()) > grasp_distance:
            return
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._tcp, velocity, 0)
        if np.linalg.norm(velocity[3:]) <= GRASP_SPEED:
            # Weld at the current relative pose: pose of the workpiece in body1's frame.
            b1 = m.eq_obj1id[self.suction]
            b2 = m.eq_obj2id[self.suction]
            r1 = d.xmat[b1].reshape(3, 3)
            rel_pos = r1.T @ (d.xpos[b2] - d.xpos[b1])
            q1inv = np.zeros(4)
            mujoco.mju_negQuat(q1inv, d.xquat[b1])
            rel_quat = np.zeros(4)
            mujoco.mju_mulQuat(rel_quat, q1inv, d.xquat[b2])
            m.eq_data[self.suction, 3:6] = rel_pos
            m.eq_data[self.suction, 6:10] = rel_quat
            d.eq_active[self.suction] = 1

    def workpiece_top(self) -> np.ndarray:
        """Centre of the workpiece's top face [m]."""
        geom = self.model.body_geomadr[self.workpiece]
        half = self.model.geom_size[geom, 2]
        return self.data.geom_xpos[geom] + self.data.geom_xmat[geom].reshape(3, 3)[:, 2] * half

    # ----------------------------------------------------------------------------------------
    # Measurements
    def _measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsule segments and hand distances of the current state (computed once per step).

        Same result as :func:`rsis_gym.geometry.capsule_sphere_distance`, specialised to this
        hot path (the capsule lengths are constant, so the segment normalisation is cached).
        """
        if self._measured is None:
            d = self.data
            caps = self._cap_slice
            c = d.geom_xpos[caps]
            off = d.geom_xmat[caps, 2::3] * self._cap_half[:, None]  # rotation's 3rd column = axis
            a = c - off
            self._parts = None
            if self.body is not None:  # the hands' columns come with part_distances()
                self._measured = (a, c + off, np.zeros(0))
                return self._measured
            ab = off + off
            rel = d.mocap_pos[self._mocap_slice][None, :, :] - a[:, None, :]  # (k, h, 3)
            t = (rel @ ab[:, :, None])[..., 0] * self._cap_inv_len2[:, None]
            t = np.minimum(np.maximum(t, 0.0), 1.0)
            gap = rel - t[:, :, None] * ab[:, None, :]
            dist = np.sqrt((gap * gap).sum(axis=2)) - self._pair_radius
            self._measured = (a, c + off, dist)
        return self._measured

    def part_distances(self) -> np.ndarray:
        """Signed surface distance [m] of every (robot capsule, body part) pair, ``(n_capsules, len(part_names))``.

        Body model only: spheres (hands, head) and limb capsules from MuJoCo's geom poses. This is
        :func:`rsis_gym.geometry.segment_segment` (Ericson's closest points) specialised to this
        hot path: the squared lengths are constants, a sphere is a zero-length segment.
        """
        if self.body is None:
            raise RuntimeError("part_distances() needs human_model='body'; use hand_distances()")
        a, b, _ = self._measure()
        if self._parts is None:
            d = self.data
            geoms = self._part_geoms
            centre = d.geom_xpos[geoms]
            d2 = d.geom_xmat[geoms, 2::3] * self._part_len[:, None]  # spheres: zero-length segments
            d1 = b - a
            aa, ee = self._cap_len2[:, None], self._part_len2[None, :]
            a2 = centre - 0.5 * d2
            bb = d1 @ d2.T
            cc = (d1 * a).sum(axis=1)[:, None] - d1 @ a2.T  # d1 · (a1 − a2)
            ff = a @ d2.T - (a2 * d2).sum(axis=1)[None, :]  # (a1 − a2) · d2
            # Closest s on the lines, clamped; for parallel segments (or a sphere) any s ∈ [0, 1]
            # serves, as the clamped t and the s re-minimised for it below give a closest pair.
            s_ = np.minimum(np.maximum((bb * ff - cc * ee) / np.maximum(aa * ee - bb * bb, 1e-30), 0.0), 1.0)
            t = np.minimum(np.maximum((bb * s_ + ff) / ee, 0.0), 1.0)
            # s re-minimised for the clamped t (unchanged where t needed no clamping: the minimiser).
            s_ = np.minimum(np.maximum((bb * t - cc) / aa, 0.0), 1.0)
            gap = (a[:, None, :] - a2[None, :, :]) + s_[..., None] * d1[:, None, :] - t[..., None] * d2[None, :, :]
            self._parts = np.sqrt((gap * gap).sum(axis=2)) - self._part_pair_radius
        return self._parts

    def capsule_segments(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame axis end points ``(a, b)`` of the robot capsules from MuJoCo geom poses."""
        a, b, _ = self._measure()
        return a, b

    def hand_distances(self) -> np.ndarray:
        """Signed surface distance [m] of every (capsule, hand) pair, shape ``(n_capsules, n_hands)``."""
        if self.body is not None:
            return self.part_distances()[:, : len(HAND_NAMES)]
        return self._measure()[2]

    def min_distance(self) -> float:
        """``min_distance`` info key: robot capsules vs the obstacle hands (or body parts), radii subtracted [m]."""
        if self.body is not None:
            return float(self.part_distances()[:, self._part_obstacle].min())
        return float(self._measure()[2][:, self.obstacles].min())


def _attach_body(spec: mujoco.MjSpec, stance: float = 0.0) -> None:
    """Attach ``assets/human_body.xml`` as ``human/...``, ``stance`` m towards the robot (−x); skin the hands."""
    body = mujoco.MjSpec.from_file(str(ASSETS / BODY_XML))
    frame = spec.worldbody.add_frame()
    frame.pos = [-float(stance), 0.0, 0.0]
    part = body.worldbody.first_body()
    while part is not None:
        frame.attach_body(part, "human/", "")
        part = body.worldbody.next_body(part)
    for name in HAND_NAMES:
        spec.geom(name).rgba = SKIN


def _check_keep_out(body: BodyModel, bounds: HumanBounds, stance: float) -> None:
    """Refuse a body whose arms could reach into the keep-out cylinder (the shield's assumption A1 for every part).

    Every point of an arm lies within L₁ + L₂ of its shoulder, so the arms stay out if each
    shoulder's distance from the base axis exceeds that by the keep-out radius (the torso, neck
    and head are farther than the shoulders).
    """
    ik = body.ik
    axis = float(np.hypot(ik.shoulder[:, 0], ik.shoulder[:, 1]).min())
    if bounds.keep_out_height >= float(ik.shoulder[:, 2].min()) - ik.upper - ik.lower and \
            axis - (ik.upper + ik.lower) < bounds.keep_out_radius:
        raise RSISOptionError(
            f"body_stance={stance} puts a shoulder {axis:.3f} m from the robot's base axis, so an arm "
            f"({ik.upper + ik.lower:.3f} m) could reach into the keep-out cylinder of radius "
            f"{bounds.keep_out_radius} m that the shield relies on; stand farther away")


def _maybe_id(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    return mujoco.mj_name2id(m, kind, name)


def _mass_diagonal(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """Diagonal of the joint-space inertia M(θ) of the last ``mj_forward``, one ``mj_mulM`` per dof.

    ``eᵢᵀ M eᵢ`` through ``mj_mulM``, whose signature is the same in every MuJoCo ≥ 3.2, unlike
    ``mj_fullM`` (``(m, dst, qM)`` up to 3.9, ``(m, d, dst)`` since).
    """
    diag, unit, res = np.zeros(m.nv), np.zeros(m.nv), np.zeros(m.nv)
    for i in range(m.nv):
        unit[i] = 1.0
        mujoco.mj_mulM(m, d, res, unit)
        diag[i] = res[i]
        unit[i] = 0.0
    return diag
