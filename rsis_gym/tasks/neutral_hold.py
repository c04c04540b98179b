"""Neutral hold: the 6-DOF arm keeps its neutral pose while the human approaches (Section VII-A).

The paper's human-in-the-loop experiment (Fig. 9–10): "the robot arm is required to stay in the
neutral position while maintaining a minimum distance d_min = 0.2 m to the human"; sampling time
t_s = 0.1 s. The reward penalises the deviation from the neutral pose.

Version history (the id's version is bumped when a change alters episodes; up to 0.2.0 v0
changed in place, so results of 0.1.0 and 0.2.0 are not comparable one to one):

* v0, rsis-gym 0.1.0: first release.
* v0, rsis-gym 0.2.0: observations clipped to finite bounds (the spaces are no longer
  unbounded); ``info["cost"]`` and ``info["cost_d_min"]``; options checked strictly (a wrong
  type is an error instead of a coerced value); non-numeric actions refused.
* v0, rsis-gym 0.3.0: render options as Gymnasium v5 (``width``/``height``, were
  ``render_width``/``render_height``; ``camera_name``…); ``human_model="body"`` (opt-in); episodes unchanged.
"""

from __future__ import annotations

import numpy as np

from rsis_gym.spaces import Interval, ObservationBounds
from rsis_gym.state import HumanBounds, HumanEstimate
from rsis_gym.tasks.base import HandRegion, Task, TaskConfig
from rsis_gym.world import World

#: Success while every joint is within this of neutral [rad].
HOLD_TOLERANCE = 0.05

#: Human bounds around the 6-DOF arm. The keep-out radius keeps the hands where the arm can
#: still move away: the shoulder (link 1, within 0.13 m of the base axis) turns about J1 only,
#: so a hand must stay d_min + 0.1 m (√D of the shield's index) plus its radius beyond it.
ARM_BOUNDS = HumanBounds(
    max_speed=1.6,
    max_acceleration=6.0,
    keep_out_radius=0.5,
    workspace_low=(-0.6, -1.0, 0.05),
    workspace_high=(1.4, 1.0, 1.4),
)


class NeutralHold(Task):
    """Hold the neutral pose; the human's hands come close and leave."""

    name = "neutral_hold"
    config = TaskConfig(
        scene="neutral_hold.xml",
        robot="lrmate200id7l",
        bounds=ARM_BOUNDS,
        d_min=0.2,
        max_episode_steps=200,
        hand_regions=(
            HandRegion((0.4, 0.1, 0.3), (1.1, 0.8, 1.0)),
            HandRegion((0.4, -0.8, 0.3), (1.1, -0.1, 1.0)),
        ),
    )
    obs_size = 6  # deviation from neutral

    def reset(self, world: World, rng: np.random.Generator) -> None:
        """Arm at rest at neutral, hands at random points of their regions (away from the arm)."""
        hands = np.array([r.sample(rng) for r in self.config.hand_regions])
        hands[:, 0] = np.maximum(hands[:, 0], 0.9)  # start out of reach
        world.reset(world.robot.neutral, hands)

    def observation(self, world: World, human: HumanEstimate) -> np.ndarray:
        """Joint deviation from the neutral pose [rad]."""
        return world.q - world.robot.neutral

    def observation_bounds(self, world: World, bounds: ObservationBounds) -> Interval:
        """θ's bounds less the neutral pose."""
        return bounds.q.shift(-world.robot.neutral)

    def reward(self, world: World, collision: bool) -> float:
        """−‖θ − θ_neutral‖² (−10 on contact)."""
        dev = world.q - world.robot.neutral
        return -float(dev @ dev) - (10.0 if collision else 0.0)

    def success(self, world: World) -> bool:
        """Every joint within :data:`HOLD_TOLERANCE` of neutral."""
        return bool(np.all(np.abs(world.q - world.robot.neutral) < HOLD_TOLERANCE))

    def terminated(self, world: World) -> bool:
        """Holding is a continuing task: never terminates (episodes truncate)."""
        return False
