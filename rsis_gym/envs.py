"""Single-agent Gymnasium views of the multi-agent core.

* :class:`RobotEnv` — the robot's view (``rsis/PlanarReach-v0``, ``rsis/NeutralHold-v0``,
  ``rsis/PickPlace-v0``): the human is driven by an agent object.
* :class:`HumanEnv` — the inverse view (``rsis/PlanarReachHuman-v0``, …): the robot is driven
  by a fixed policy (optionally through a shield) and the learner is the human, e.g. an
  adversarial human searching for a shield's weak spots.

Both take the options of :class:`rsis_gym.core.RSISParallelEnv` as keyword arguments.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rsis_gym.actions import filter_joint_action
from rsis_gym.core import RSISParallelEnv
from rsis_gym.human_registry import make_human

#: The core's own truncation is off in the Gymnasium views; the registered TimeLimit applies.
_NO_LIMIT = 2**62


class HumanAgentError(TypeError):
    """A human agent that does not provide ``reset(seed)`` / ``act(obs)``."""


def resolve_human(human: Any, env: RSISParallelEnv):
    """A registered human name, or any object with ``reset(seed)`` and ``act(obs)``, bound to ``env``."""
    if isinstance(human, str):
        human = make_human(human)
    if not (callable(getattr(human, "reset", None)) and callable(getattr(human, "act", None))):
        raise HumanAgentError(
            f"human must be a registered name or an object with reset(seed) and act(obs), got {type(human).__name__}"
        )
    if callable(getattr(human, "bind", None)):
        human.bind(env.human_spec)
    return human


class _CoreView:
    """What controllers, wrappers and users read through ``env.unwrapped`` of either view."""

    core: RSISParallelEnv
    robot = property(lambda self: self.core.robot)
    control_dt = property(lambda self: self.core.control_dt)
    #: Seconds per ``step()`` (the control period), as Gymnasium's ``MujocoEnv.dt``.
    dt = property(lambda self: self.core.control_dt)
    d_min = property(lambda self: self.core.d_min)
    action_scale = property(lambda self: self.core.action_scale)
    model = property(lambda self: self.core.model)
    data = property(lambda self: self.core.data)
    task = property(lambda self: self.core.task)

    def controller_view(self):
        """The robot controller's inputs (joint state, perceived obstacle hands, bounds)."""
        return self.core.controller_view()

    def render(self):
        """A frame (``"rgb_array"``) or a viewer sync (``"human"``)."""
        return self.core.render()

    def close(self):
        """Release rendering resources."""
        self.core.close()


class RobotEnv(_CoreView, gym.Env):
    """The robot's view of an rsis task; the human is an agent object.

    Action: ``Box(−1, 1, (n,))`` joint accelerations scaled by ``action_scale`` (= ū, the Ω box),
    plus one suction entry (> 0 = on) for pick-and-place. Out-of-range entries saturate; NaN/inf
    or a wrong shape raise :class:`rsis_gym.core.RSISActionError`.

    Observation: see :mod:`rsis_gym.core` (robot row), a finite Box (:mod:`rsis_gym.spaces`);
    observations are clipped to it (perceived hands under noise or dropout can leave it).

    Info (every step): ``min_distance``, ``collision``, ``violation``, ``is_success``, and
    ``phase`` for pick-and-place; the safe-RL costs ``cost`` (1.0 on a step with a contact with a
    hand to avoid, i.e. ``collision``, else 0.0) and ``cost_d_min`` (1.0 when ``violation``).
    :class:`rsis_gym.wrappers.SafetyGymStep` returns ``cost`` as safety-gymnasium's 6-tuple.

    Args:
        task: task name of the core.
        human: registered human name (``"waypoints"``, ``"random"``, ``"approach"``,
            ``"handover"``, …; :mod:`rsis_gym.human_registry`) or an object with ``reset(seed)`` /
            ``act(obs)``; default ``"waypoints"``.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        **options: options of :class:`~rsis_gym.core.RSISParallelEnv`.
    """

    #: Whose actions this env takes (a robot-side wrapper such as ``SafeSetShield`` checks it).
    controlled_agent = "robot"

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(self, task: str, human: Any = "waypoints", render_mode: str | None = None, **options: Any):
        options.setdefault("max_episode_steps", _NO_LIMIT)  # gym.make's TimeLimit truncates
        self.core = RSISParallelEnv(task, render_mode=render_mode, **options)
        self.human = resolve_human(human, self.core)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.core.metadata["render_fps"]}
        self.observation_space = self.core.observation_space("robot")
        self.action_space = self.core.action_space("robot")
        self.human_observation_space = self.core.observation_space("human")
        self.human_action_space = self.core.action_space("human")
        self._human_obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset world and human agent; the seed determines both."""
        super().reset(seed=seed)
        core_seed, human_seed = (int(s) for s in self.np_random.integers(0, 2**31 - 1, size=2))
        obs, infos = self.core.reset(seed=core_seed, options=options)
        self.human.reset(seed=human_seed)
        self._human_obs = obs["human"]
        return obs["robot"], infos["robot"]

    def step(self, action):
        """Step with the robot's action; the human agent acts on its own observation."""
        human_action = self.human.act(self._human_obs)
        obs, rewards, terms, truncs, infos = self.core.step({"robot": action, "human": human_action})
        self._human_obs = obs["human"]
        return obs["robot"], rewards["robot"], terms["robot"], truncs["robot"], infos["robot"]



class HumanEnv(_CoreView, gym.Env):
    """The human's view: the learner drives the hands, a fixed policy drives the robot.

    Args:
        task: task name of the core.
        robot_policy: an object with SB3's ``predict(obs, deterministic=True) -> (action, state)``,
            a callable ``obs -> action``, or a class built as ``robot_policy(env)`` (e.g.
            :class:`planners.expert.NeutralPD`); default: zero acceleration (robot coasts).
        robot_shield: optional object with ``filter(view, u_ref) -> (u, diagnostics)`` (e.g.
            :class:`shields.SafeSetAlgorithm`) applied to the robot's joint accelerations.
        human_reward: default ``"adversarial"``.
        render_mode, **options: as for :class:`RobotEnv`.

    Observation: see :mod:`rsis_gym.core` (human row), a finite Box (:mod:`rsis_gym.spaces`),
    clipped like the robot's.

    Info: the same keys as :class:`RobotEnv`'s; ``cost`` and ``cost_d_min`` still count the
    robot's contacts and d_min violations (what an adversarial human's reward seeks).
    """

    #: Whose actions this env takes: the hands' accelerations, not the robot's.
    controlled_agent = "human"

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(self, task: str, robot_policy: Any = None, robot_shield: Any = None,
                 human_reward: str = "adversarial", render_mode: str | None = None, **options: Any):
        options.setdefault("max_episode_steps", _NO_LIMIT)  # gym.make's TimeLimit truncates
        self.core = RSISParallelEnv(task, render_mode=render_mode, human_reward=human_reward, **options)
        if isinstance(robot_policy, type):
            robot_policy = robot_policy(self)
        if robot_policy is not None and not (callable(robot_policy) or hasattr(robot_policy, "predict")):
            raise TypeError(f"robot_policy must have predict(obs) or be callable, got {type(robot_policy).__name__}")
        if robot_shield is not None and not callable(getattr(robot_shield, "filter", None)):
            raise TypeError(f"robot_shield must have filter(view, u_ref), got {type(robot_shield).__name__}")
        self.robot_policy = robot_policy
        self.robot_shield = robot_shield
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.core.metadata["render_fps"]}
        self.observation_space = self.core.observation_space("human")
        self.action_space = self.core.action_space("human")
        self._robot_obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset the world; the seed determines the episode."""
        super().reset(seed=seed)
        obs, infos = self.core.reset(seed=int(self.np_random.integers(0, 2**31 - 1)), options=options)
        self._robot_obs = obs["robot"]
        return obs["human"], infos["human"]

    def _robot_action(self) -> np.ndarray:
        space = self.core.action_space("robot")
        if self.robot_policy is None:
            action = np.zeros(space.shape, dtype=np.float32)
        elif hasattr(self.robot_policy, "predict"):
            action, _ = self.robot_policy.predict(self._robot_obs, deterministic=True)
        else:
            action = self.robot_policy(self._robot_obs)
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if self.robot_shield is not None:
            shield, view = self.robot_shield, self.core.controller_view()
            action, _ = filter_joint_action(action, self.core.action_scale, lambda u_ref: shield.filter(view, u_ref))
        return action

    def step(self, action):
        """Step with the human's action; the robot policy acts on its own observation."""
        obs, rewards, terms, truncs, infos = self.core.step({"robot": self._robot_action(), "human": action})
        self._robot_obs = obs["robot"]
        return obs["human"], rewards["human"], terms["human"], truncs["human"], infos["human"]
