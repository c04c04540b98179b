"""The Gymnasium ids of rsis-gym, registered once Gymnasium is imported.

``import rsis_gym`` must not import Gymnasium: ``shields`` imports ``rsis_gym``'s model and state
types, and a shield on a real controller needs no Gymnasium (docs/design.md, "Layering").
Gymnasium 1.x has no plugin entry points, so :func:`register_when_imported` registers the ids at
once if Gymnasium is already imported, and otherwise right after its first import (a one-shot
import hook). Either way ``import rsis_gym; import gymnasium as gym; gym.make("rsis/PickPlace-v0")``
works in any order.
"""

from __future__ import annotations

import importlib.abc
import sys
from types import ModuleType
from typing import Any

#: Gymnasium id → task name.
ENV_IDS = {
    "rsis/PlanarReach-v0": "planar_reach",
    "rsis/NeutralHold-v0": "neutral_hold",
    "rsis/PickPlace-v0": "pick_place",
}


def human_id(env_id: str) -> str:
    """The id of the human's view of ``env_id`` (``rsis/PickPlace-v0`` → ``rsis/PickPlaceHuman-v0``)."""
    return env_id.replace("-v0", "Human-v0")


def register_envs() -> None:
    """Register the robot's and the human's view of every task (idempotent)."""
    import gymnasium as gym

    from rsis_gym.tasks import TASKS

    for env_id, task in ENV_IDS.items():
        # Episodes end by Gymnasium's TimeLimit (so gym.make(..., max_episode_steps=N) works).
        steps = TASKS[task].config.max_episode_steps
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="rsis_gym.envs:RobotEnv", kwargs={"task": task}, max_episode_steps=steps)
        if human_id(env_id) not in gym.registry:
            gym.register(human_id(env_id), entry_point="rsis_gym.envs:HumanEnv", kwargs={"task": task},
                         max_episode_steps=steps)


class _RegisteringLoader:
    """Gymnasium's own loader, followed by :func:`register_envs`; everything else is the loader's."""

    def __init__(self, loader: Any):
        self.loader = loader

    def __getattr__(self, name: str) -> Any:  # get_resource_reader, is_package, … of the real loader
        return getattr(self.loader, name)

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self.loader.exec_module(module)
        sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _GymnasiumHook)]
        register_envs()


class _GymnasiumHook(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium`` through the other finders and wraps its loader.

    It stays on ``sys.meta_path`` until Gymnasium is executed (a ``find_spec`` that only probes
    for it, as optional-dependency checks do, imports nothing).
    """

    def find_spec(self, fullname, path, target=None):
        if fullname != "gymnasium" or "gymnasium" in sys.modules:
            return None
        for finder in sys.meta_path:
            find = None if finder is self else getattr(finder, "find_spec", None)
            spec = None if find is None else find(fullname, path, target)
            if spec is not None:
                if spec.loader is not None:
                    spec.loader = _RegisteringLoader(spec.loader)
                return spec
        return None


def register_when_imported() -> None:
    """Register the ids now if Gymnasium is imported, else as soon as it is."""
    if "gymnasium" in sys.modules:
        register_envs()
    elif not any(isinstance(f, _GymnasiumHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _GymnasiumHook())

