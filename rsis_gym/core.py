"""The multi-agent core: robot and human as agents of one PettingZoo ``ParallelEnv`` (eq. 1–4).

Each agent i has dynamics ẋ_i = f_i(x_i, u_i) (eq. 1), a behaviour u_i = B_i(π_i) (eq. 2, the
policy outside this class) and observations y_i = h_i(x, v_i) (eq. 3). Here:

* ``"robot"`` — the arm, u_R = θ̈ (normalised to [−1, 1] per joint, plus a suction command for
  pick-and-place). It observes its joint state and the human as *perceived*
  (:mod:`rsis_gym.perception`: exact, or noisy / delayed / dropping frames).
* ``"human"`` — two hands driven by bounded accelerations (normalised to [−1, 1]³ per hand),
  never faster than the speed bound, never inside the keep-out zone. It observes the true state:
  its hands, the robot's joints and capsules, the task objects.

Observation layouts (float32):

=========  ===================================================================================
agent      entries
=========  ===================================================================================
robot      θ (n), θ̇ (n), tool tip (3), perceived hand positions (2×3), perceived hand
           velocities (2×3), task part (see the task's ``observation``)
human      hand positions (2×3), hand velocities (2×3), θ (n), θ̇ (n), capsule axis end
           points a (k×3) and b (k×3), tool tip (3), task part
=========  ===================================================================================

``human_layout`` gives the slices of the human observation by name.

Observation spaces are finite boxes derived from what each entry holds (:mod:`rsis_gym.spaces`:
joint ranges, reachable joint speeds, the arm's reach, the human bounds' workspace box and speed,
the task's own bounds). Observations are clipped to them, which acts on the *perceived* hands
(noise, dropout extrapolation) and the task entries computed from them, on joints a hand presses
past their range, and on a pick-and-place workpiece knocked off the table.

``state()`` (PettingZoo's global state) is the robot row computed from the *true* hands: θ, θ̇,
tool tip, true hand positions and velocities, and the task part as the env knows it; its space
``state_space`` is the robot's observation space.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from rsis_gym.checks import finite_array
from rsis_gym.options import (  # noqa: F401 - re-exported
    HUMAN_REWARDS,
    OPTIONS,
    RENDER_MODES,
    RSISOptionError,
    check_options,
    read_options,
)
from rsis_gym.perception import Perception, SkeletonPerception
from rsis_gym.rendering import frame_renderer, view_camera
from rsis_gym.spaces import Interval, observation_bounds
from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate, Payload
from rsis_gym.tasks import TASKS, Task
from rsis_gym.world import HAND_NAMES, World


class RSISActionError(ValueError):
    """An action that is not a numeric array of the action space's shape, or has NaN/inf entries."""


@dataclass(frozen=True)
class HumanSpec:
    """What a human agent needs to know about the env it is bound to (see ``agents``).

    Attributes:
        task: task name.
        bounds: the human-motion bounds the world enforces.
        regions: (left, right) boxes for scripted waypoints.
        control_dt: control period [s].
        layout: slices of the human observation by name.
        planar: hands move in the plane z = 0.
        n_hands: number of hands.
    """

    task: str
    bounds: HumanBounds
    regions: tuple
    control_dt: float
    layout: dict[str, slice]
    planar: bool
    n_hands: int = len(HAND_NAMES)


class RSISParallelEnv(ParallelEnv):
    """Robot and human as a PettingZoo parallel env.

    Args:
        task: ``"planar_reach"``, ``"neutral_hold"`` or ``"pick_place"``.
        control_dt: control period t_s [s] over which actions are held (default 0.05 s).
        d_min: minimum distance [m] for the ``violation`` info key (default per task).
        human_bounds: ``None`` (the task's), a :class:`HumanBounds` or a dict of overrides of
            the task's.
        perception: ``None`` (exact), a :class:`PerceptionConfig` or a dict of its fields, for
            the robot's human estimate.
        human_reward: ``"cooperative"`` (the robot's reward), ``"indifferent"`` (0) or
            ``"adversarial"`` (−min_distance, +10 on contact).
        max_episode_steps: truncation length (default per task).
        terminate_on_collision: end the episode on a robot–human contact.
        human_substeps: hand-pose refreshes (and contact checks) per control period (default 5).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        width, height: ``"rgb_array"`` frame size in pixels (default 640 × 480), as Gymnasium v5's.
        camera_id, camera_name, default_camera_config: the view of ``"rgb_array"`` frames, as
            Gymnasium v5's ``MujocoEnv`` means them (:func:`rsis_gym.rendering.view_camera`): a camera
            of the model by id or name, or the free camera (default: an overview of the task) with
            some of its fields set.
        human_model: ``"hands"`` (default: the paper's two hand spheres) or ``"body"`` (an
            articulated person whose arms follow the hands, :mod:`rsis_gym.human_body`; 3-D
            tasks only). The human's action stays the hands' accelerations; every body part
            counts for ``min_distance`` / ``collision`` and is perceived (a skeleton).

    Every option is checked once (:func:`rsis_gym.options.read_options`): a value of the wrong
    type or out of range raises :class:`RSISOptionError` naming the option; nothing is coerced.

    Infos (one dict, shared by the agents): ``min_distance``, ``collision``, ``human_contact``,
    ``unsafe_contact``, ``violation``, ``is_success``, the task's keys (``phase``), and the
    safe-RL costs ``cost`` = float(``collision``) and ``cost_d_min`` = float(``violation``).
    """

    metadata = {"name": "rsis_v0", "render_modes": list(RENDER_MODES), "render_fps": 20, "is_parallelizable": True}

    def __init__(self, task: str = "planar_reach", **options: Any):
        if not isinstance(task, str) or task not in TASKS:
            raise RSISOptionError(f"unknown task {task!r}; expected one of {sorted(TASKS)}")
        self.task: Task = TASKS[task]()
        cfg = self.task.config
        self.task_name = task
        #: The checked options (:mod:`rsis_gym.options`).
        self.options = opts = read_options(options, cfg)
        bounds, perception, control_dt = opts.human_bounds, opts.perception, opts.control_dt
        self.d_min = opts.d_min
        self.human_reward = opts.human_reward
        self.max_episode_steps = opts.max_episode_steps
        self.terminate_on_collision = opts.terminate_on_collision
        self.render_mode = opts.render_mode

        self.world = World(cfg.scene, cfg.robot, bounds, control_dt, planar=cfg.planar,
                           human_substeps=opts.human_substeps, obstacles=cfg.obstacles,
                           human_model=opts.human_model, body_stance=opts.body_stance)
        self.robot = self.world.robot
        self.bounds = bounds
        self.control_dt = self.world.control_dt
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.control_dt))}
        self._view_camera()  # an unknown camera fails here, not at the first frame
        body = self.world.body
        self.perception: Perception | SkeletonPerception = (
            Perception(perception, HAND_NAMES, self.world.hand_radius, bounds, self.control_dt) if body is None
            else SkeletonPerception(perception, body, bounds, self.control_dt))
        self.action_scale = self.robot.limits.acceleration.copy()
        self.has_suction = cfg.suction

        self.possible_agents = ["robot", "human"]
        self.agents = list(self.possible_agents)
        layout = self._build_spaces(task)
        self.human_spec = HumanSpec(task, bounds, cfg.hand_regions, self.control_dt, layout, cfg.planar)
        self.np_random, _ = seeding.np_random(None)
        self._estimate: HumanEstimate | None = None
        self._steps = 0
        self._renderer = None
        self._viewer = None
        self._payload = _payload_capsule(self.world) if self.has_suction else None
        self._build_view_index(cfg.obstacles)

    def _build_spaces(self, task: str) -> dict[str, slice]:
        """Observation and action spaces of both agents (finite bounds, rsis_gym.spaces); the human's layout."""
        n, k = self.robot.nq, self.robot.n_capsules
        robot_obs = 2 * n + 3 + 12 + self.task.obs_size
        names = [("hand_position", 6), ("hand_velocity", 6), ("q", n), ("dq", n), ("capsule_a", 3 * k),
                 ("capsule_b", 3 * k), ("tcp", 3), ("task", self.task.obs_size)]
        layout, start = {}, 0
        for name, size in names:
            layout[name] = slice(start, start + size)
            start += size
        self.human_layout = layout
        parts = observation_bounds(self.world)
        task_part = self.task.observation_bounds(self.world, parts)
        hands = len(HAND_NAMES)
        pos, vel, reach = [parts.hand_position] * hands, [parts.hand_velocity] * hands, [parts.reach]
        self._obs_bounds = {
            "robot": Interval.concatenate([parts.q, parts.dq, *reach, *pos, *vel, task_part]),
            "human": Interval.concatenate([*pos, *vel, parts.q, parts.dq, *reach * (2 * k + 1), task_part]),
        }
        self._obs_spaces = {
            agent: gymnasium.spaces.Box(b.low.astype(np.float32), b.high.astype(np.float32), dtype=np.float32)
            for agent, b in self._obs_bounds.items()
        }
        sizes = {agent: space.shape[0] for agent, space in self._obs_spaces.items()}
        if sizes != {"robot": robot_obs, "human": start}:  # a task whose two hooks disagree
            raise ValueError(
                f"task {task!r}: observation_bounds() has {len(task_part.low)} entries, observation() "
                f"{self.task.obs_size} (obs_size); the bounds must match the observation entry for entry"
            )
        self._act_spaces = {
            "robot": gymnasium.spaces.Box(-1.0, 1.0, (n + int(self.has_suction),), np.float32),
            "human": gymnasium.spaces.Box(-1.0, 1.0, (3 * len(HAND_NAMES),), np.float32),
        }
        #: PettingZoo's dicts of the spaces, and the global state's space (the robot row, true hands).
        self.observation_spaces = dict(self._obs_spaces)
        self.action_spaces = dict(self._act_spaces)
        self.state_space = self._obs_spaces["robot"]
        return layout

    def _build_view_index(self, obstacles_of_task: tuple[int, ...]) -> None:
        """controller_view()'s index arrays, built once: obstacle parts (→ human), the others (→ others).

        With the body, the arm of a hand the task receives with (PickPlace's left hand, which
        holds the tray) joins ``others`` too: the robot works next to it as next to the hand;
        ``receiving`` marks the hand alone (only it may meet the tool).
        """
        body = self.world.body
        # The hands the task does not avoid (with the body, every other part is an obstacle).
        free = {HAND_NAMES[i] for i in range(len(HAND_NAMES)) if i not in obstacles_of_task}
        arms = {f"{hand.removesuffix('_hand')}_{limb}" for hand in free for limb in ("forearm", "upper_arm")}
        entries = self.perception.names
        part = entries if body is None else body.entry_part
        others = [i for i, p in enumerate(part) if p in free or (body is not None and p in arms)]
        obstacles = [i for i in range(len(part)) if i not in others]
        self._view_index = None if not others else tuple(
            (np.array(i, dtype=np.intp), tuple(entries[k] for k in i)) for i in (obstacles, others)
        )
        self._receiving = None if body is None or not others else np.array([part[i] in free for i in others])

    # --- PettingZoo API -----------------------------------------------------------------------
    @functools.cache  # noqa: B019 - spaces are fixed per agent
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """Observation space of ``agent`` (``"robot"`` or ``"human"``)."""
        return self._obs_spaces[_check_agent(agent)]

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """Action space of ``agent``: normalised accelerations in [−1, 1]."""
        return self._act_spaces[_check_agent(agent)]

    def state(self) -> np.ndarray:
        """The global state (module doc): the robot row with the true hands, in ``state_space``."""
        self._require_estimate()  # reset first, as for observations
        return self._clip("robot", self._raw_observations(self._true_hands())["robot"])

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; same seed, same episode."""
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        self.agents = list(self.possible_agents)
        self.task.reset(self.world, self.np_random)
        self._steps = 0
        self._estimate = self.perception.reset(*self.world.skeleton(), self.np_random)
        info = self._info()
        return self._observations(), {a: info for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        """Apply both agents' actions for one control period."""
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset()")
        if not isinstance(actions, Mapping):
            raise RSISActionError(
                f"actions must be a dict with keys {self.agents}, got {type(actions).__name__}"
            )
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise RSISActionError(f"actions for {missing} missing; expected a dict with keys {self.agents}")
        robot_action = self._check_action("robot", actions["robot"])
        human_action = self._check_action("human", actions["human"])
        world = self.world
        n = self.robot.nq
        u = robot_action[:n] * self.action_scale
        if self.has_suction:
            world.set_suction(robot_action[n] > 0.0)
        world.step(u, human_action.reshape(-1, 3) * self.bounds.max_acceleration)
        self.task.update(world)
        self._steps += 1
        self._estimate = self.perception.observe(*world.skeleton(), self.np_random)
        info = self._info()
        collision = info["collision"]
        r_robot = float(self.task.reward(world, collision))
        if self.human_reward == "cooperative":
            r_human = r_robot
        elif self.human_reward == "adversarial":
            r_human = -info["min_distance"] + (10.0 if collision else 0.0)
        else:
            r_human = 0.0
        terminated = bool(self.task.terminated(world) or (self.terminate_on_collision and collision))
        truncated = (not terminated) and self._steps >= self.max_episode_steps
        obs = self._observations()
        agents = list(self.agents)
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return (
            obs,
            {"robot": r_robot, "human": r_human},
            {a: terminated for a in agents},
            {a: truncated for a in agents},
            {a: info for a in agents},  # one dict, shared by the agents
        )

    def render(self):
        """``"rgb_array"``: an (H, W, 3) uint8 frame; ``"human"``: sync MuJoCo's passive viewer."""
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = frame_renderer(self.world.model, self.options.width, self.options.height)
                self._camera = self._view_camera()
            self._renderer.update_scene(self.world.data, camera=self._camera)
            return self._renderer.render()
        if self.render_mode == "human":
            import mujoco.viewer

            if self._viewer is None:
                self._viewer = mujoco.viewer.launch_passive(self.world.model, self.world.data)
            self._viewer.sync()
            return None
        gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
        return None

    def _view_camera(self):
        """The camera of ``"rgb_array"`` frames (a fresh one: MuJoCo's cameras do not pickle)."""
        o = self.options
        return view_camera(self.world.model, o.camera_id, o.camera_name, o.default_camera_config,
                           _default_camera(self.task.config.planar), RSISOptionError)

    def close(self):
        """Release the renderer / viewer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # --- MuJoCo inspection (Gymnasium MujocoEnv convention) ---------------------------------------
    @property
    def model(self):
        """The MuJoCo ``MjModel``."""
        return self.world.model

    @property
    def data(self):
        """The MuJoCo ``MjData``."""
        return self.world.data

    # --- controller side ------------------------------------------------------------------------
    @property
    def n_obstacle_parts(self) -> int:
        """Entries of ``controller_view().human``: the parts the robot avoids (hands, or the body's spheres)."""
        return len(self.perception.names) if self._view_index is None else len(self._view_index[0][0])

    def controller_view(self) -> ControllerView:
        """What a controller may read now: joint state, perceived hands, bounds, payload, workcell.

        ``human`` holds the hands the task says to avoid (``TaskConfig.obstacles``) and, with
        ``human_model="body"``, every other body part's spheres; ``others`` the perceived hands
        that are not obstacles (the receiving left hand of reach and pick-and-place, with the body
        also its arm, ``receiving`` marking the hand; ``None`` when every part is an obstacle);
        ``workcell`` the static ``cell/...`` obstacles. The
        robot observation carries the perceived hands. ``bounds`` are the hands' bounds; the
        body's parts carry their own (``HumanEstimate.max_speed`` / ``max_acceleration``).
        """
        est = self._require_estimate()
        others = None
        if self._view_index is not None:  # the shield avoids the obstacle hands only
            obstacles, non_obstacles = self._view_index
            others = _select(est, *non_obstacles)
            est = _select(est, *obstacles)
        return ControllerView(
            q=self.world.q,
            dq=self.world.dq,
            human=est,
            bounds=self.bounds,
            control_dt=self.control_dt,
            payload=self._payload if self.world.grasped else None,
            time=self.world.time,
            workcell=self.world.workcell,
            others=others,
            receiving=self._receiving,
        )

    # --- internals ------------------------------------------------------------------------------
    def _require_estimate(self) -> HumanEstimate:
        if self._estimate is None:
            raise RuntimeError("the env has not been reset; call reset() first")
        return self._estimate

    def _check_action(self, agent: str, action) -> np.ndarray:
        space = self._act_spaces[agent]
        a = finite_array(action, space.shape, f"{agent} action", RSISActionError)  # space.dtype: any numeric
        return a.clip(-1.0, 1.0)  # out-of-range entries saturate (documented)

    def _info(self) -> dict:
        world = self.world
        d = world.min_distance()
        collision, violation = bool(world.collision), bool(d < self.d_min)
        info = {
            "min_distance": d,
            "collision": collision,
            "human_contact": bool(world.human_contact),
            "unsafe_contact": bool(world.unsafe_contact),
            "violation": violation,
            "is_success": bool(self.task.success(world)),
            # Safe-RL costs (safety-gymnasium convention): one home for both, floats.
            "cost": float(collision),
            "cost_d_min": float(violation),
        }
        info.update(self.task.info(world))
        return info

    def _observations(self) -> dict[str, np.ndarray]:
        rows = self._raw_observations(self._require_estimate())
        return {agent: self._clip(agent, row) for agent, row in rows.items()}

    def _clip(self, agent: str, row: np.ndarray) -> np.ndarray:
        """``row`` clipped to ``agent``'s observation bounds, as float32 (module doc)."""
        b = self._obs_bounds[agent]
        return np.minimum(np.maximum(row, b.low), b.high).astype(np.float32)

    def _raw_observations(self, est: HumanEstimate) -> dict[str, np.ndarray]:
        """The unclipped float64 rows for the hand estimate ``est`` (the human row has the true hands)."""
        world = self.world
        q, dq, tcp = world.q, world.dq, world.tcp
        task_obs = self.task.observation(world, est)
        hands = len(HAND_NAMES)  # the estimate's first entries (the body's other parts are not observed)
        robot = np.concatenate([q, dq, tcp, est.position[:hands].ravel(), est.velocity[:hands].ravel(), task_obs])
        a, b = world.capsule_segments()
        human = np.concatenate([
            world.hands.position.ravel(), world.hands.velocity.ravel(), q, dq, a.ravel(), b.ravel(), tcp, task_obs,
        ])
        return {"robot": robot, "human": human}

    def _true_hands(self) -> HumanEstimate:
        """The hands as they are (what perception estimates)."""
        hands = self.world.hands
        return HumanEstimate(HAND_NAMES, hands.position, hands.velocity, self.world.hand_radius,
                             np.zeros(len(HAND_NAMES)))


def _check_agent(agent: str) -> str:
    if agent not in ("robot", "human"):
        raise KeyError(f"unknown agent {agent!r}; expected 'robot' or 'human'")
    return agent


def _select(est: HumanEstimate, index: np.ndarray, names: tuple[str, ...]) -> HumanEstimate:
    """The parts ``index`` (named ``names``) of a human estimate."""
    bounds = [b[index] if b.size else b for b in (est.max_speed, est.max_acceleration, est.speed_bound)]
    return HumanEstimate(names, est.position[index], est.velocity[index], est.radius[index], est.uncertainty[index],
                         *bounds)


def _payload_capsule(world: World) -> Payload:
    """The workpiece wrapped in a capsule fixed to the last joint (paper Section VII-B)."""
    from rsis_gym.tasks.pick_place import HALF

    robot = world.robot
    m = world.model
    site = m.site("robot/tcp").id
    # Tool tip in the last joint's frame; the workpiece hangs below it along the tool axis.
    tip = m.site_pos[site].copy()
    axis = tip / np.linalg.norm(tip)
    return Payload(
        joint=robot.nq, a=tip + axis * HALF * 0.5, b=tip + axis * 1.5 * HALF, radius=float(np.sqrt(2) * HALF)
    )


def _default_camera(planar: bool):
    import mujoco

    cam = mujoco.MjvCamera()
    if planar:
        cam.lookat[:] = (0.8, 0.0, 0.0)
        cam.distance, cam.azimuth, cam.elevation = 4.5, 90.0, -89.0
    else:
        cam.lookat[:] = (0.5, 0.0, 0.35)
        cam.distance, cam.azimuth, cam.elevation = 2.4, 150.0, -25.0
    return cam
