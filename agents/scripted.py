"""Scripted humans. All respect the world's bounds by construction (the world enforces them too).

* :class:`WaypointHuman` — each hand moves between waypoints sampled in its region (the paper's
  dummy-robot platform, Section VI-B, where operators move the boxes around).
* :class:`RandomHuman` — smoothly varying random accelerations (an Ornstein–Uhlenbeck process).
* :class:`ApproachHuman` — one hand goes for the robot as fast as the bounds allow, then leaves
  (the Fig. 10 scenario), optionally repeatedly.
* :class:`HandoverHuman` — the left hand comes to a hand-over point in front of the robot to
  receive the workpiece and stays; the right hand idles.
"""

from __future__ import annotations

import numpy as np

from agents.base import HumanAgent, normalise
from rsis_gym.geometry import segment_point


class WaypointHuman(HumanAgent):
    """Hands travel between random waypoints of their regions, pausing at each.

    Args:
        speed: cruise speed as a fraction of the speed bound.
        pause: seconds a hand rests at a reached waypoint.
        tolerance: distance at which a waypoint counts as reached [m].
    """

    def __init__(self, speed: float = 0.5, pause: float = 0.5, tolerance: float = 0.05):
        super().__init__()
        if not 0 < speed <= 1:
            raise ValueError(f"speed must be a fraction in (0, 1] of the speed bound, got {speed!r}")
        self.speed, self.pause, self.tolerance = speed, pause, tolerance
        self._goals: np.ndarray | None = None
        self._wait = np.zeros(2)

    def reset(self, seed: int | None = None) -> None:
        """New waypoints from the seed."""
        super().reset(seed)
        self._goals = None
        self._wait = np.zeros(2)

    def _sample(self, i: int) -> np.ndarray:
        return self._require_spec().regions[int(i)].sample(self.rng)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """PD toward each hand's waypoint; a new waypoint after the pause."""
        spec = self._require_spec()
        pos, vel = self.hands(obs)
        if self._goals is None:
            self._goals = np.array([self._sample(i) for i in range(spec.n_hands)])
        reached = np.linalg.norm(self._goals - pos, axis=1) < self.tolerance
        for i in np.flatnonzero(reached):
            self._wait[i] += spec.control_dt
            if self._wait[i] >= self.pause:
                self._goals[i] = self._sample(int(i))
                self._wait[i] = 0.0
        return self.toward(pos, vel, self._goals, self.speed * spec.bounds.max_speed)


class RandomHuman(HumanAgent):
    """Bounded random accelerations, correlated in time (OU process with time constant ``tau`` [s])."""

    def __init__(self, tau: float = 0.5, scale: float = 1.0):
        super().__init__()
        self.tau, self.scale = tau, scale
        self._a: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        """Restart the random process from the seed."""
        super().reset(seed)
        self._a = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Next sample of the OU process, pulled back toward the waypoint regions when outside them."""
        spec = self._require_spec()
        n = spec.n_hands
        if self._a is None:
            self._a = np.zeros((n, 3))
        alpha = np.exp(-spec.control_dt / self.tau)
        self._a = alpha * self._a + np.sqrt(1 - alpha**2) * self.rng.normal(size=(n, 3)) * self.scale
        pos, vel = self.hands(obs)
        centre = np.array([(np.add(r.low, r.high)) / 2 for r in spec.regions])
        pull = 0.5 * (centre - pos) - 0.5 * vel
        acc = self._a * spec.bounds.max_acceleration + pull
        if spec.planar:
            acc[:, 2] = 0.0
        return normalise(acc, spec.bounds.max_acceleration)


class ApproachHuman(HumanAgent):
    """A hand goes for the robot at full acceleration and speed, then retreats (paper Fig. 10).

    At the start of each approach the hand aims at the closest point of the robot's capsules and
    lunges there at full acceleration and speed for ``approach_time`` seconds, then returns to
    where it started during ``retreat_time``; the cycle starts after ``delay`` and repeats if
    ``repeat``. With ``chase=True`` the aim is renewed every step, so the hand follows a
    retreating arm (a stronger adversary: a fixed-base arm can be cornered against its joint
    limits, which no shield can prevent).

    Args:
        hand: ``"right"`` or ``"left"`` (or ``"both"``).
        delay: seconds before the first approach.
        approach_time: seconds of each approach.
        retreat_time: seconds of each retreat.
        repeat: cycle for the whole episode.
        chase: re-aim at the robot's closest point every step.
    """

    def __init__(self, hand: str = "right", delay: float = 0.5, approach_time: float = 1.5,
                 retreat_time: float = 1.5, repeat: bool = True, chase: bool = False):
        super().__init__()
        if hand not in ("left", "right", "both"):
            raise ValueError(f"hand must be 'left', 'right' or 'both', got {hand!r}")
        self.hands_moving = {"left": [0], "right": [1], "both": [0, 1]}[hand]
        self.delay, self.approach_time, self.retreat_time, self.repeat = delay, approach_time, retreat_time, repeat
        self.chase = chase
        self._t = 0.0
        self._home: np.ndarray | None = None
        self._aim: dict[int, np.ndarray] = {}

    def reset(self, seed: int | None = None) -> None:
        """Restart the cycle."""
        super().reset(seed)
        self._t = 0.0
        self._home = None
        self._aim = {}

    def approaching(self) -> bool:
        """True while in the approach phase."""
        t = self._t - self.delay
        if t < 0:
            return False
        period = self.approach_time + self.retreat_time
        if not self.repeat and t >= period:
            return False
        return (t % period) < self.approach_time

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Full acceleration toward the robot's nearest capsule point, or PD back home."""
        spec = self._require_spec()
        pos, vel = self.hands(obs)
        if self._home is None:
            self._home = pos.copy()
        cmd = self.toward(pos, vel, self._home).reshape(-1, 3)
        if not self.approaching():
            self._aim = {}
        else:
            a, b = self.capsules(obs)
            for i in self.hands_moving:
                if self.chase or i not in self._aim:
                    sp = segment_point(a, b, pos[i])
                    self._aim[i] = sp.closest[np.argmin(sp.distance)]
                direction = self._aim[i] - pos[i]
                if spec.planar:
                    direction[2] = 0.0
                # Bang-bang: full acceleration along the desired velocity change.
                desired = direction / max(np.linalg.norm(direction), 1e-9) * spec.bounds.max_speed
                change = desired - vel[i]
                cmd[i] = change / max(np.linalg.norm(change), 1e-9)  # norm 1 = the acceleration bound
        self._t += spec.control_dt
        return cmd.astype(np.float32).ravel()


class HandoverHuman(HumanAgent):
    """The left hand comes to a hand-over point and waits; the right hand stays where it is.

    Args:
        point: hand-over point [m]; default: the far corner of the left hand's region nearest
            the robot.
        speed: fraction of the speed bound.
    """

    def __init__(self, point: tuple[float, float, float] | None = None, speed: float = 0.4):
        super().__init__()
        self.point = None if point is None else np.asarray(point, dtype=float)
        self.speed = speed
        self._home: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        """Forget the starting pose."""
        super().reset(seed)
        self._home = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """PD of the left hand to the hand-over point, of the right hand to its start."""
        spec = self._require_spec()
        pos, vel = self.hands(obs)
        if self._home is None:
            self._home = pos.copy()
        goal = self._home.copy()
        region = spec.regions[0]
        goal[0] = self.point if self.point is not None else [region.low[0], region.low[1], region.high[2]]
        return self.toward(pos, vel, goal, self.speed * spec.bounds.max_speed)
