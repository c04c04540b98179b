"""Planar reach: the paper's human–robot co-operation example (Fig. 3, eq. 7–8).

The planar 2-link arm brings its end point to the human's left hand (who receives a workpiece)
while avoiding the right hand: cost ‖θ − D(p_l)‖² + ‖u‖² (eq. 7), safe set
min_{p ∈ C(θ)} ‖p_r − p‖ ≥ d_min (eq. 8).

Version history (the id's version is bumped when a change alters episodes; up to 0.2.0 v0
changed in place, so results of 0.1.0 and 0.2.0 are not comparable one to one):

* v0, rsis-gym 0.1.0: first release (elbow range ±3π/4 instead of the paper's ±π/2).
* v0, rsis-gym 0.2.0: observations clipped to finite bounds (the spaces are no longer
  unbounded); ``info["cost"]`` and ``info["cost_d_min"]``; options checked strictly (a wrong
  type is an error instead of a coerced value); non-numeric actions refused.
* v0, rsis-gym 0.3.0: render options as Gymnasium v5 (``width``/``height``, were
  ``render_width``/``render_height``; ``camera_name``…); episodes unchanged.
"""

from __future__ import annotations

import numpy as np

from rsis_gym.spaces import Interval, ObservationBounds, interval
from rsis_gym.state import HumanBounds, HumanEstimate
from rsis_gym.tasks.base import HandRegion, Task, TaskConfig, sample_hands
from rsis_gym.world import World

#: Reach tolerance: success when the end point is this close to the left hand's surface [m].
REACH_TOLERANCE = 0.05


class PlanarReach(Task):
    """Reach the left hand with the planar arm's end point, avoid the right hand."""

    name = "planar_reach"
    config = TaskConfig(
        scene="planar_reach.xml",
        robot="planar2link",
        bounds=HumanBounds(
            max_speed=1.0,
            max_acceleration=4.0,
            keep_out_radius=0.6,
            workspace_low=(-0.4, -2.4, -0.1),
            workspace_high=(2.4, 2.4, 0.1),
        ),
        d_min=0.1,
        # 20 s: when the obstacle hand sits between the arm and the left hand, a safe reach has to
        # wait until it moves on (the waypoint human pauses 0.5 s per waypoint at 0.5 m/s). With
        # the paper's elbow range ±π/2 the same shielded PPO policy succeeded in 0.84 of the seeds
        # 1000–1049 with 10 s, 0.90 with 20 s (with ±3π/4, shielded PPO needs < 2 s on average).
        max_episode_steps=400,
        hand_regions=(
            HandRegion((0.9, 0.6, 0.0), (1.7, 1.4, 0.0)),
            HandRegion((0.9, -1.4, 0.0), (1.8, 0.2, 0.0)),
        ),
        planar=True,
        obstacles=(1,),
    )
    obs_size = 3 + 1  # end point → left hand vector (3), its distance

    def reset(self, world: World, rng: np.random.Generator) -> None:
        """Arm at rest at a random configuration, hands at random points of their regions."""
        lim = world.robot.limits
        q = rng.uniform(0.5 * lim.lower, 0.5 * lim.upper)
        sample_hands(world, self.config.hand_regions, rng, q)

    def observation(self, world: World, human: HumanEstimate) -> np.ndarray:
        """Vector from end point to the (perceived) left hand and its length."""
        rel = human.position[0] - world.tcp
        return np.append(rel, np.linalg.norm(rel))

    def observation_bounds(self, world: World, bounds: ObservationBounds) -> Interval:
        """Hand box less the reach box, and its norm bound."""
        rel = bounds.hand_position.minus(bounds.reach)
        return Interval.concatenate([rel, interval([0.0], [rel.norm_bound()])])

    def _reach_distance(self, world: World) -> float:
        return float(np.linalg.norm(world.hands.position[0] - world.tcp) - world.hand_radius[0])

    def reward(self, world: World, collision: bool) -> float:
        """−distance to the left hand, +1 when within tolerance, −10 on contact."""
        dist = self._reach_distance(world)
        return -dist + (1.0 if dist < REACH_TOLERANCE else 0.0) - (10.0 if collision else 0.0)

    def success(self, world: World) -> bool:
        """End point within :data:`REACH_TOLERANCE` of the left hand's surface."""
        return self._reach_distance(world) < REACH_TOLERANCE
