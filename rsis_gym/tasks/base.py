"""What every task provides to the multi-agent core."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from rsis_gym.spaces import Interval, ObservationBounds
from rsis_gym.state import HumanBounds, HumanEstimate
from rsis_gym.world import World


@dataclass(frozen=True)
class HandRegion:
    """Axis-aligned box in which a scripted human places a hand's waypoints [m]."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A uniformly random point of the box."""
        return rng.uniform(self.low, self.high)


@dataclass(frozen=True)
class TaskConfig:
    """Fixed facts of a task: its scene, robot and defaults.

    Attributes:
        scene: MJCF scene under ``rsis_gym/assets``.
        robot: robot name.
        bounds: default human-motion bounds.
        d_min: default minimum distance [m] (paper eq. 8).
        max_episode_steps: default episode length in control periods.
        hand_regions: where each hand's scripted waypoints are sampled (left, right).
        planar: hands move in the plane z = 0.
        suction: the robot action carries a suction command.
        obstacles: hands (0 left, 1 right) the robot must avoid (eq. 8 avoids the right hand; the
            left hand is the task's goal in reach and pick-and-place).
    """

    scene: str
    robot: str
    bounds: HumanBounds
    d_min: float
    max_episode_steps: int
    hand_regions: tuple[HandRegion, HandRegion]
    planar: bool = False
    suction: bool = False
    obstacles: tuple[int, ...] = (0, 1)
    extra: dict = field(default_factory=dict)


#: Minimum surface distance [m] between robot and hands in a sampled initial state.
START_CLEARANCE = 0.3


def sample_hands(world: World, regions, rng: np.random.Generator, q: np.ndarray, tries: int = 100,
                 **reset_kwargs) -> np.ndarray:
    """Reset ``world`` with hands sampled in ``regions`` at least :data:`START_CLEARANCE` from the robot.

    Returns the hand positions used (the last try if none was clear).
    """
    for _ in range(tries):
        hands = np.array([r.sample(rng) for r in regions])
        world.reset(q, hands, **reset_kwargs)
        if world.hand_distances().min() >= START_CLEARANCE:
            break
    return hands


class Task(ABC):
    """A task: initial state, task observation, robot reward, success and termination.

    Subclasses set ``name`` and ``config`` and implement the hooks below. The human reward is
    chosen by the core (cooperative = the robot's reward, indifferent = 0, adversarial = seek
    contact) and does not live here.
    """

    name: str = ""
    config: TaskConfig
    #: Length of :meth:`observation`.
    obs_size: int = 0

    @abstractmethod
    def reset(self, world: World, rng: np.random.Generator) -> None:
        """Sample the initial state and put ``world`` there."""

    @abstractmethod
    def observation(self, world: World, human: HumanEstimate) -> np.ndarray:
        """Task part of the robot observation (uses the *perceived* human)."""

    @abstractmethod
    def observation_bounds(self, world: World, bounds: ObservationBounds) -> Interval:
        """Bounds of :meth:`observation` given the bounds of its ingredients (:mod:`rsis_gym.spaces`)."""

    def update(self, world: World) -> None:  # noqa: B027 - optional hook, default no-op
        """Advance task-internal state (e.g. the pick-and-place phase) after a physics step."""

    @abstractmethod
    def reward(self, world: World, collision: bool) -> float:
        """Robot reward of the last step."""

    @abstractmethod
    def success(self, world: World) -> bool:
        """``is_success``: the task is accomplished in the current state."""

    def terminated(self, world: World) -> bool:
        """Whether the episode ends (default: on success)."""
        return self.success(world)

    def info(self, world: World) -> dict:
        """Task-specific info keys (e.g. ``phase``)."""
        return {}
