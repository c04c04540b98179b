"""rsis-gym: the Robot Safe Interaction System (Liu & Tomizuka) as Gymnasium / PettingZoo envs.

Importing the package registers the Gymnasium ids:

========================  =====================================================================
id                        what
========================  =====================================================================
rsis/PlanarReach-v0       planar 2-link arm: reach the left hand, avoid the right (eq. 7–8)
rsis/NeutralHold-v0       6-DOF arm holds its neutral pose while a human approaches (VII-A)
rsis/PickPlace-v0         6-DOF arm: pick the workpiece, place it in the box the left hand
                          carries, avoid the right hand (VII-B)
rsis/*Human-v0            the same tasks seen by the human (fixed robot policy), for training
                          learned humans
========================  =====================================================================
"""

from __future__ import annotations

import gymnasium as gym

from rsis_gym.rendering import RSISRenderError, choose_gl_backend

choose_gl_backend()  # MuJoCo reads MUJOCO_GL once, when first imported: before rsis_gym.core imports it

from rsis_gym.core import HumanSpec, RSISActionError, RSISOptionError, RSISParallelEnv
from rsis_gym.envs import HumanAgentError, HumanEnv, RobotEnv
from rsis_gym.perception import PerceptionConfig
from rsis_gym.robot import JointLimits, RobotModel, RobotModelError
from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate, Payload
from rsis_gym.workcell import Workcell
from rsis_gym.wrappers import SafetyGymStep, SafetyStatistics


def _version() -> str:
    """The installed distribution's version (pyproject.toml is the one source)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rsis-gym")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


__version__ = _version()

#: Gymnasium id → task name.
ENV_IDS = {
    "rsis/PlanarReach-v0": "planar_reach",
    "rsis/NeutralHold-v0": "neutral_hold",
    "rsis/PickPlace-v0": "pick_place",
}


def parallel_env(task: str = "planar_reach", **options) -> RSISParallelEnv:
    """The PettingZoo multi-agent core (agents ``"robot"`` and ``"human"``)."""
    return RSISParallelEnv(task, **options)


def _register() -> None:
    from rsis_gym.tasks import TASKS

    for env_id, task in ENV_IDS.items():
        # Episodes end by Gymnasium's TimeLimit (so gym.make(..., max_episode_steps=N) works).
        steps = TASKS[task].config.max_episode_steps
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="rsis_gym.envs:RobotEnv", kwargs={"task": task}, max_episode_steps=steps)
        human_id = env_id.replace("-v0", "Human-v0")
        if human_id not in gym.registry:
            gym.register(human_id, entry_point="rsis_gym.envs:HumanEnv", kwargs={"task": task}, max_episode_steps=steps)


_register()

__all__ = [
    "ENV_IDS", "ControllerView", "HumanAgentError", "HumanBounds", "HumanEnv", "HumanEstimate", "HumanSpec",
    "JointLimits", "Payload", "PerceptionConfig", "RSISActionError", "RSISOptionError", "RSISParallelEnv",
    "RSISRenderError", "RobotEnv", "RobotModel", "RobotModelError", "SafetyGymStep", "SafetyStatistics", "Workcell",
    "parallel_env",
]
