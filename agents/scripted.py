"""Scripted humans. All respect the world's bounds by construction (the world enforces them too).

* :class:`WaypointHuman` — each hand moves between waypoints sampled in its region (the paper's
  dummy-robot platform, Section VI-B, where operators move the boxes around).
* :class:`RandomHuman` — smoothly varying random accelerations (an Ornstein–Uhlenbeck process).
* :class:`ApproachHuman` — one hand goes for the robot as fast as the bounds allow, then leaves
  (the Fig. 10 scenario), optionally repeatedly.
* :class:`ReachHuman` — one hand reaches for the robot along a minimum-jerk profile (Flash &
  Hogan 1985: the smooth, bell-shaped speed of human point-to-point arm movements), dwells there
  and returns, after a reaction time (the paper's human subject in Fig. 10).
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


def minimum_jerk(start: np.ndarray, goal: np.ndarray, duration: float, t: float) -> tuple[np.ndarray, ...]:
    """Position, velocity and acceleration at ``t`` of the minimum-jerk move ``start → goal`` in ``duration``.

    Flash & Hogan (1985): ``x(s) = x₀ + (x₁ − x₀)(10 s³ − 15 s⁴ + 6 s⁵)``, ``s = t / T``; peak speed
    ``1.875 ‖x₁ − x₀‖ / T``, peak acceleration ``5.77 ‖x₁ − x₀‖ / T²``. Before 0 the move rests at
    ``start``, after ``T`` at ``goal``.
    """
    s = min(max(t / duration, 0.0), 1.0)
    delta = goal - start
    pos = start + delta * (10 * s**3 - 15 * s**4 + 6 * s**5)
    vel = delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    acc = delta * (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    if s in (0.0, 1.0):
        vel, acc = np.zeros_like(delta), np.zeros_like(delta)
    return pos, vel, acc


class ReachHuman(HumanAgent):
    """A hand reaches for the robot along a minimum-jerk profile, dwells, and returns (paper Fig. 10).

    After ``delay`` seconds (the reaction time included) the hand aims at the robot's capsule
    point closest to it, stopping ``stop_short`` metres before that point's axis, and moves there
    in ``duration`` seconds along :func:`minimum_jerk`; it stays ``dwell`` seconds (following the
    aim if ``track``), returns home in ``duration`` seconds, and, with ``repeat``, waits ``delay``
    again. The profile is tracked with its own acceleration plus a PD term, clipped to the bounds;
    the peak speed of a 0.4 m reach in 1 s is 0.75 m/s, of human arm reaches at a comfortable pace.

    Args:
        hand: ``"right"`` or ``"left"``.
        delay: seconds before each reach (≥ 0).
        duration: seconds of each reach and return (> 0).
        dwell: seconds at the aim (≥ 0).
        stop_short: distance [m] before the aimed capsule axis point the reach ends (≥ 0).
        repeat: cycle for the whole episode.
    """

    #: PD gains [1/s², 1/s] that hold the hand on its profile.
    track_kp: float = 60.0
    track_kd: float = 15.0

    def __init__(self, hand: str = "right", delay: float = 2.0, duration: float = 1.0, dwell: float = 6.0,
                 stop_short: float = 0.0, repeat: bool = False):
        super().__init__()
        if hand not in ("left", "right"):
            raise ValueError(f"hand must be 'left' or 'right', got {hand!r}")
        for name, value, low in (("delay", delay, 0.0), ("dwell", dwell, 0.0), ("stop_short", stop_short, 0.0)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < low:
                raise ValueError(f"{name} must be a finite number ≥ {low:g}, got {value!r}")
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not (
                np.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        self.hand = {"left": 0, "right": 1}[hand]
        self.delay, self.duration, self.dwell = float(delay), float(duration), float(dwell)
        self.stop_short, self.repeat = float(stop_short), bool(repeat)
        self._t = 0.0
        self._home: np.ndarray | None = None
        self._aim: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        """Restart the cycle."""
        super().reset(seed)
        self._t, self._home, self._aim = 0.0, None, None

    def _profile(self, t: float) -> tuple[np.ndarray, ...] | None:
        """The hand's desired (position, velocity, acceleration) at cycle time ``t``, or ``None`` at home."""
        assert self._home is not None and self._aim is not None
        home = self._home[self.hand]
        if t < 0:
            return None
        if t < self.duration:
            return minimum_jerk(home, self._aim, self.duration, t)
        t -= self.duration
        if t < self.dwell:
            return self._aim, np.zeros(3), np.zeros(3)
        t -= self.dwell
        if t < self.duration:
            return minimum_jerk(self._aim, home, self.duration, t)
        return None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Profile acceleration plus PD to the profile for the reaching hand; the other hand holds still."""
        spec = self._require_spec()
        pos, vel = self.hands(obs)
        if self._home is None:
            self._home = pos.copy()
        cmd = self.kp * (self._home - pos) - self.kd * vel  # PD to home (the reaching hand is overridden)
        period = self.delay + 2 * self.duration + self.dwell
        t = self._t - self.delay
        if self.repeat:
            t = (self._t % period) - self.delay
        if t < 0 or (not self.repeat and self._t >= period):
            self._aim = None
        else:
            i = self.hand
            if self._aim is None:
                a, b = self.capsules(obs)
                sp = segment_point(a, b, pos[i])
                k = int(np.argmin(sp.distance))
                target = sp.closest[k]
                offset = pos[i] - target
                if spec.planar:
                    offset[2] = 0.0
                norm = float(np.linalg.norm(offset))
                self._aim = target + offset / max(norm, 1e-9) * min(self.stop_short, norm)
                if spec.planar:
                    self._aim[2] = pos[i][2]
            profile = self._profile(t)
            if profile is not None:
                p_des, v_des, a_des = profile
                cmd[i] = a_des + self.track_kp * (p_des - pos[i]) + self.track_kd * (v_des - vel[i])
        self._t += spec.control_dt
        return normalise(cmd, spec.bounds.max_acceleration)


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
