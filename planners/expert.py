"""Scripted reference policies: IK goals per task phase tracked by a joint-space PD law.

These are the "straight-line reference" controllers of the evaluation: they know the task but
not the human, so on their own they are unsafe and under :class:`shields.SafeSetShield` they are
the paper's stabilising / tracking controller with the SSA on top (Section VII-A uses exactly
such a controller for the neutral pose). They answer SB3's ``predict`` so evaluation treats them
like any other policy.
"""

from __future__ import annotations

import numpy as np

from planners.ik import solve_ik


class JointPD:
    """u = k_p (θ_goal − θ) − k_d θ̇, normalised and saturated to the action box."""

    def __init__(self, kp: float = 25.0, kd: float = 10.0):
        self.kp, self.kd = kp, kd

    def __call__(self, q_goal: np.ndarray, q: np.ndarray, dq: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """Normalised joint-acceleration action in [−1, 1]."""
        return np.clip((self.kp * (q_goal - q) - self.kd * dq) / scale, -1.0, 1.0)


class PickPlaceExpert:
    """Phase-by-phase IK goal + PD tracking for ``rsis/PickPlace-v0`` (suction per phase).

    Args:
        env: the env (any wrapper of an rsis pick-and-place env).
        kp, kd: PD gains [1/s², 1/s].
    """

    def __init__(self, env, kp: float = 25.0, kd: float = 10.0):
        self.env = env.unwrapped
        if getattr(self.env, "core", None) is None or self.env.core.task_name != "pick_place":
            raise TypeError("PickPlaceExpert needs an rsis/PickPlace env")
        self.pd = JointPD(kp, kd)
        self._q_goal: np.ndarray | None = None

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style action for the current state of the bound env."""
        from rsis_gym.tasks.pick_place import SUCTION

        core = self.env.core
        world, task = core.world, core.task
        if episode_start is not None and np.any(episode_start):
            self._q_goal = None
        seed = world.q if self._q_goal is None else self._q_goal
        self._q_goal = solve_ik(core.robot, task.phase_goal(world), seed, raise_on_failure=False)
        joints = self.pd(self._q_goal, world.q, world.dq, core.action_scale)
        suction = 1.0 if SUCTION[task.phase] else -1.0
        return np.append(joints, suction).astype(np.float32), state

    def reset(self) -> None:
        """Forget the IK warm start (call at episode start)."""
        self._q_goal = None


class NeutralPD:
    """The paper's stabilising controller that keeps the arm at its neutral pose (Section VII-A)."""

    def __init__(self, env, kp: float = 16.0, kd: float = 8.0):
        self.env = env.unwrapped
        self.pd = JointPD(kp, kd)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """PD action toward the neutral pose."""
        core = self.env.core
        action = self.pd(core.robot.neutral, core.world.q, core.world.dq, core.action_scale)
        if core.has_suction:
            action = np.append(action, -1.0)
        return action.astype(np.float32), state
