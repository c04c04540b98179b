"""rsis-gym: the Robot Safe Interaction System (Liu & Tomizuka) as Gymnasium / PettingZoo envs.

Importing the package registers the Gymnasium ids (at once if Gymnasium is imported, else when it
is: :mod:`rsis_gym.registration`):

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

import importlib
from typing import TYPE_CHECKING, Any

from rsis_gym.registration import ENV_IDS, register_when_imported
from rsis_gym.rendering import RSISRenderError, choose_gl_backend

choose_gl_backend()  # MuJoCo reads MUJOCO_GL once, when first imported: before any rsis module imports it

if TYPE_CHECKING:
    from rsis_gym.core import HumanSpec, RSISActionError, RSISOptionError, RSISParallelEnv
    from rsis_gym.envs import HumanAgentError, HumanEnv, RobotEnv
    from rsis_gym.perception import PerceptionConfig
    from rsis_gym.robot import JointLimits, RobotModel, RobotModelError
    from rsis_gym.state import ControllerView, HumanBounds, HumanEstimate, Payload
    from rsis_gym.workcell import Workcell
    from rsis_gym.wrappers import SafetyGymStep, SafetyStatistics

#: Public name → the module that defines it. Loaded on first access (PEP 562), so that
#: ``import rsis_gym`` (and ``import shields``, which needs only the model and state types) does
#: not import Gymnasium, PettingZoo or the envs.
_LAZY = {
    **dict.fromkeys(("HumanSpec", "RSISActionError", "RSISOptionError", "RSISParallelEnv"), "rsis_gym.core"),
    **dict.fromkeys(("HumanAgentError", "HumanEnv", "RobotEnv"), "rsis_gym.envs"),
    "PerceptionConfig": "rsis_gym.perception",
    **dict.fromkeys(("JointLimits", "RobotModel", "RobotModelError"), "rsis_gym.robot"),
    **dict.fromkeys(("ControllerView", "HumanBounds", "HumanEstimate", "Payload"), "rsis_gym.state"),
    "Workcell": "rsis_gym.workcell",
    **dict.fromkeys(("SafetyGymStep", "SafetyStatistics"), "rsis_gym.wrappers"),
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'rsis_gym' has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def _version() -> str:
    """The installed distribution's version (pyproject.toml is the one source)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rsis-gym")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


__version__ = _version()


def parallel_env(task: str = "planar_reach", **options) -> RSISParallelEnv:
    """The PettingZoo multi-agent core (agents ``"robot"`` and ``"human"``)."""
    from rsis_gym.core import RSISParallelEnv

    return RSISParallelEnv(task, **options)


register_when_imported()

__all__ = [
    "ENV_IDS", "ControllerView", "HumanAgentError", "HumanBounds", "HumanEnv", "HumanEstimate", "HumanSpec",
    "JointLimits", "Payload", "PerceptionConfig", "RSISActionError", "RSISOptionError", "RSISParallelEnv",
    "RSISRenderError", "RobotEnv", "RobotModel", "RobotModelError", "SafetyGymStep", "SafetyStatistics", "Workcell",
    "parallel_env",
]
