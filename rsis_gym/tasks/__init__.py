"""The three tasks of rsis-gym, by name."""

from rsis_gym.tasks.base import HandRegion, Task, TaskConfig
from rsis_gym.tasks.neutral_hold import NeutralHold
from rsis_gym.tasks.pick_place import Phase, PickPlace
from rsis_gym.tasks.planar_reach import PlanarReach

#: Task name → class (the ``task`` argument of :func:`rsis_gym.parallel_env`).
TASKS: dict[str, type[Task]] = {
    "planar_reach": PlanarReach,
    "neutral_hold": NeutralHold,
    "pick_place": PickPlace,
}

__all__ = ["TASKS", "HandRegion", "NeutralHold", "Phase", "PickPlace", "PlanarReach", "Task", "TaskConfig"]
