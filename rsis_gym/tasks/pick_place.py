"""Pick-and-place beside a moving human (paper Section VII-B, Fig. 11–13).

The 6-DOF arm picks the workpiece from the table by suction and places it in the target box that
the human's left hand carries, while the right hand moves around as the obstacle. Progress is
tracked by the eight-phase task machine of the paper's Fig. 12 (exposed as ``info["phase"]``):

==  ===============  ==========================================================================
#   phase            ends when
==  ===============  ==========================================================================
1   APPROACH         the tool tip is above the workpiece (grasp preparation)
2   DESCEND          the tool tip touches the workpiece's top face
3   GRASP            the suction holds the workpiece
4   LIFT             the workpiece is lifted clear of the table
5   TRANSFER         the workpiece is above the target box
6   LOWER            the workpiece is inside the box
7   RELEASE          the suction is off and the workpiece rests in the box (success)
8   RETREAT          (after success) the tool tip is back at the home pose
==  ===============  ==========================================================================

A workpiece dropped outside the box sends the machine back to APPROACH. Each phase has a
tool-tip goal (:meth:`PickPlace.phase_goal`) used by the dense reward and by planners.

Version history (the id's version is bumped when a change alters episodes; up to 0.2.0 v0
changed in place, so results of 0.1.0 and 0.2.0 are not comparable one to one):

* v0, rsis-gym 0.1.0: first release.
* v0, rsis-gym 0.2.0: observations clipped to finite bounds (the spaces are no longer
  unbounded); ``info["cost"]`` and ``info["cost_d_min"]``; options checked strictly (a wrong
  type is an error instead of a coerced value); non-numeric actions refused.
* v0, rsis-gym 0.2.0: the suction cup seals only on a tool tip slower than 0.1 m/s
  (``rsis_gym.world.GRASP_SPEED``); before, it also sealed on a tool sweeping past.
* v0, rsis-gym 0.3.0: render options as Gymnasium v5 (``width``/``height``, were
  ``render_width``/``render_height``; ``camera_name``…); ``human_model="body"`` (opt-in); episodes unchanged.
"""

from __future__ import annotations

from dataclasses import replace
from enum import IntEnum

import numpy as np

from rsis_gym.spaces import Interval, ObservationBounds, interval
from rsis_gym.state import HumanEstimate
from rsis_gym.tasks.base import HandRegion, Task, TaskConfig, sample_hands
from rsis_gym.tasks.neutral_hold import ARM_BOUNDS
from rsis_gym.world import TARGET_OFFSET, World

HALF = 0.025  # workpiece half size [m]
TRAY_HALF = 0.08  # inner half size of the target box [m]
TRAY_FLOOR = 0.005  # half thickness of the box floor [m]
HOVER = 0.12  # height above objects for the approach / transfer goals [m]
REACHED = 0.03  # tool-tip goal tolerance [m]
_PLACE = np.array([0.0, 0.0, TRAY_FLOOR + 2 * HALF + 0.005])  # box floor centre → tool tip at placing
_HOVER = np.array([0.0, 0.0, HOVER])


class Phase(IntEnum):
    """The eight phases of the pick-and-place task machine (paper Fig. 12)."""

    APPROACH = 1
    DESCEND = 2
    GRASP = 3
    LIFT = 4
    TRANSFER = 5
    LOWER = 6
    RELEASE = 7
    RETREAT = 8


#: Suction command the task machine expects in each phase (1 = on).
SUCTION = {Phase.APPROACH: 0, Phase.DESCEND: 0, Phase.GRASP: 1, Phase.LIFT: 1, Phase.TRANSFER: 1,
           Phase.LOWER: 1, Phase.RELEASE: 0, Phase.RETREAT: 0}


class PickPlace(Task):
    """Pick the workpiece, place it in the box the left hand carries; avoid the right hand."""

    name = "pick_place"
    config = TaskConfig(
        scene="pick_place.xml",
        robot="lrmate200id7l",
        bounds=replace(ARM_BOUNDS, keep_out_radius=0.4),  # d_min 0.05: see ARM_BOUNDS
        d_min=0.05,
        # 60 s at the default 0.05 s period. The paper's run of this task (Fig. 13) was still in
        # phase 7 at T = 44 s; under the SSA shield the arm must wait for the obstacle hand to
        # leave the workpiece (the shield keeps ~0.5 m from a hand at rest), which 30 s cut short.
        max_episode_steps=1200,
        hand_regions=(
            HandRegion((0.7, 0.25, 0.25), (0.85, 0.5, 0.45)),
            HandRegion((0.75, -0.5, 0.3), (1.05, 0.15, 0.9)),
        ),
        suction=True,
        obstacles=(1,),
        extra={"workpiece_low": (0.35, -0.45), "workpiece_high": (0.6, -0.2)},
    )
    obs_size = 3 + 3 + 1 + 8 + 3  # workpiece, target, grasped, phase one-hot, goal − tcp

    def __init__(self):
        self.phase = Phase.APPROACH
        self.home = np.zeros(3)
        #: Tool-tip goal of the current phase, refreshed by :meth:`reset` and :meth:`update`.
        self.goal = np.zeros(3)

    # --- geometry of objects ------------------------------------------------------------------
    @staticmethod
    def workpiece_position(world: World) -> np.ndarray:
        """Workpiece centre [m]."""
        return world.data.xpos[world.workpiece].copy()

    @staticmethod
    def target_position(world: World) -> np.ndarray:
        """Centre of the target box's floor [m]."""
        return world.data.xpos[world.target].copy()

    def in_box(self, world: World) -> bool:
        """Workpiece inside the box's walls and above its floor."""
        rel = self.workpiece_position(world) - self.target_position(world)
        inside = np.all(np.abs(rel[:2]) < TRAY_HALF - HALF + 0.01)
        return bool(inside and -0.01 < rel[2] < TRAY_FLOOR + 2 * HALF + 0.03)

    def lowered(self, world: World) -> bool:
        """In the box and within 2 cm of resting on its floor (time to release)."""
        rel = self.workpiece_position(world) - self.target_position(world)
        return self.in_box(world) and rel[2] < TRAY_FLOOR + HALF + 0.02

    def resting_in_box(self, world: World) -> bool:
        """Released, inside the box and moving with it (relative speed < 5 cm/s)."""
        if world.grasped or not self.in_box(world):
            return False
        jnt = world.model.body_jntadr[world.workpiece]
        vel = world.data.qvel[world.model.jnt_dofadr[jnt] : world.model.jnt_dofadr[jnt] + 3]
        return bool(np.linalg.norm(vel - world.hands.velocity[0]) < 0.05)

    def phase_goal(self, world: World, phase: Phase | None = None) -> np.ndarray:
        """Tool-tip goal of ``phase`` (default: the current one) [m]."""
        phase = self.phase if phase is None else phase
        if phase == Phase.RETREAT:
            return self.home
        if phase <= Phase.LIFT:
            goal = world.workpiece_top()  # the face the suction cup grips (the workpiece may be tipped)
            return goal + _HOVER if phase in (Phase.APPROACH, Phase.LIFT) else goal
        goal = world.data.xpos[world.target] + _PLACE
        return goal + _HOVER if phase == Phase.TRANSFER else goal

    # --- task hooks ---------------------------------------------------------------------------
    def reset(self, world: World, rng: np.random.Generator) -> None:
        """Arm at neutral, workpiece at a random spot on the table, hands in their regions."""
        lo, hi = self.config.extra["workpiece_low"], self.config.extra["workpiece_high"]
        wp = np.append(rng.uniform(lo, hi), HALF)
        sample_hands(world, self.config.hand_regions, rng, world.robot.neutral, workpiece=wp)
        self.phase = Phase.APPROACH
        self.home = world.tcp
        self.goal = self.phase_goal(world)

    def update(self, world: World) -> None:
        """Advance the task machine from the current state (at most one phase per step)."""
        tcp = world.tcp
        p = self.phase
        goal = self.phase_goal(world)
        near = np.linalg.norm(tcp - goal) < REACHED
        if p >= Phase.LIFT and p <= Phase.LOWER and not world.grasped:
            self.phase = Phase.RELEASE if self.in_box(world) else Phase.APPROACH
        elif p == Phase.APPROACH and near:
            self.phase = Phase.DESCEND
        elif p == Phase.DESCEND and np.linalg.norm(tcp - goal) < 0.025:
            self.phase = Phase.GRASP
        elif p == Phase.GRASP and world.grasped:
            self.phase = Phase.LIFT
        elif p == Phase.LIFT and self.workpiece_position(world)[2] > HALF + 0.5 * HOVER:
            self.phase = Phase.TRANSFER
        elif p == Phase.TRANSFER and near:
            self.phase = Phase.LOWER
        elif p == Phase.LOWER and self.lowered(world):
            self.phase = Phase.RELEASE
        elif p == Phase.RELEASE and self.resting_in_box(world):
            self.phase = Phase.RETREAT
        elif p == Phase.RELEASE and not world.grasped and not self.in_box(world):
            self.phase = Phase.APPROACH
        self.goal = goal if self.phase == p else self.phase_goal(world)

    def observation(self, world: World, human: HumanEstimate) -> np.ndarray:
        """Workpiece, box, grasp flag, phase one-hot and the tool tip's vector to its goal."""
        one_hot = np.zeros(8)
        one_hot[self.phase - 1] = 1.0
        return np.concatenate([
            self.workpiece_position(world),
            self.target_position(world),
            [float(world.grasped)],
            one_hot,
            self.goal - world.tcp,
        ])

    def observation_bounds(self, world: World, bounds: ObservationBounds) -> Interval:
        """Bounds of :meth:`observation`.

        The workpiece is held by the tool, lies on a cell box (the table) or in the target box,
        its centre within 4·HALF of the reach box, a cell box or the target's floor; a workpiece
        knocked off the table falls (the floor is visual only) and is clipped by the env. The
        target rides on the left hand (its box shifted by ``TARGET_OFFSET``); the goal is a
        workpiece top or the target plus the phase's offsets, or the home pose (a tool-tip point).
        """
        target = bounds.hand_position.shift(TARGET_OFFSET)
        cell = world.workcell
        cell_boxes = []
        if len(cell):
            extent = np.einsum("nij,nj->ni", np.abs(cell.rotation), cell.half_size)  # axis-aligned half sizes
            cell_boxes = [interval(c - e, c + e) for c, e in zip(cell.centre, extent)]
        workpiece = bounds.reach.union(target, *cell_boxes).pad(4 * HALF)
        lift = np.array([0.0, 0.0, HOVER])
        goal = workpiece.pad(HALF).shift(0.0, lift).union(target.shift(_PLACE, _PLACE + lift), bounds.reach)
        unit = interval(np.zeros(1), np.ones(1))
        return Interval.concatenate([workpiece, target, unit, interval(np.zeros(8), np.ones(8)),
                                     goal.minus(bounds.reach)])

    def reward(self, world: World, collision: bool) -> float:
        """Phase progress + closeness to the phase goal; +10 on success, −10 on contact."""
        dist = float(np.linalg.norm(self.goal - world.tcp))
        r = 0.5 * (int(self.phase) - 1) + (1.0 - np.tanh(5.0 * dist))
        if self.success(world):
            r += 10.0
        return r - (10.0 if collision else 0.0)

    def success(self, world: World) -> bool:
        """The workpiece rests in the target box."""
        return self.phase >= Phase.RETREAT

    def info(self, world: World) -> dict:
        """``phase`` (int, 1–8) and whether the workpiece is held."""
        return {"phase": int(self.phase), "grasped": world.grasped}
