"""Tracking controller: a planned joint trajectory → joint-acceleration references (Section VII-B).

The long-term plan is a sequence of joint positions ``θ^0…θ^h`` sampled every ``t_s`` from the
time the plan was requested. The tracker turns it into the control input ``u = θ̈`` every control
step:

    ``u = θ̈_d(t) + k_p (θ_d(t) − θ) + k_d (θ̇_d(t) − θ̇)``

with the desired motion from finite differences of the plan: positions interpolated linearly
between samples, velocities ``(θ^{q+1} − θ^q)/t_s`` interpolated between segment midpoints, and the
feed-forward acceleration ``(θ^{q+1} − 2θ^q + θ^{q−1})/t_s²`` (the same finite difference the cost
penalises, eq. 21a). Over the first half step the velocity runs from the plan's initial velocity
``θ̇^0`` (the measured velocity the plan was made from, if known; else ``(θ^1 − θ^0)/t_s``) to the
first segment's, with the acceleration ``2((θ^1 − θ^0)/t_s − θ̇^0)/t_s`` that the smooth-replanning
term of the cost penalises. Strictly before the plan's start it holds ``θ^0``; after its end it
holds ``θ^h`` at rest. The action is ``u / ū`` clipped to the box ``[−1, 1]`` (Ω).

A plan replaces the previous one at its start time, so the first sample a plan is asked for is
``s = 0``: that sample must continue the motion (desired velocity ``θ̇^0``), not stop it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.problem import ProblemError


@dataclass(frozen=True, eq=False)
class Plan:
    """A time-stamped joint trajectory.

    Attributes:
        start_time: time of sample 0 [s] (the time the plan was requested).
        ts: sampling time [s].
        trajectory: ``(h+1, n)`` joint positions [rad].
        velocity0: joint velocity at sample 0 [rad/s] (the state the plan starts from), or ``None``.
    """

    start_time: float
    ts: float
    trajectory: np.ndarray
    velocity0: np.ndarray | None = None

    def __post_init__(self):
        traj = np.asarray(self.trajectory, dtype=float)
        if traj.ndim != 2 or traj.shape[0] < 2 or not np.isfinite(traj).all():
            raise ProblemError(f"Plan.trajectory must be a finite (h+1, n) array with h ≥ 1, got shape {traj.shape}")
        if not np.isfinite(self.ts) or self.ts <= 0:
            raise ProblemError(f"Plan.ts must be a positive number of seconds, got {self.ts!r}")
        traj.flags.writeable = False
        object.__setattr__(self, "trajectory", traj)
        if self.velocity0 is not None:
            v0 = np.array(self.velocity0, dtype=float).reshape(-1)
            if v0.shape != (traj.shape[1],) or not np.isfinite(v0).all():
                raise ProblemError(f"Plan.velocity0 must be a finite ({traj.shape[1]},) vector, got {v0}")
            v0.flags.writeable = False
            object.__setattr__(self, "velocity0", v0)

    @property
    def end_time(self) -> float:
        """Time of the last sample [s]."""
        return self.start_time + self.ts * (self.trajectory.shape[0] - 1)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired ``(θ_d, θ̇_d, θ̈_d)`` at time ``t`` [s]."""
        traj, ts = self.trajectory, self.ts
        h = traj.shape[0] - 1
        s = (t - self.start_time) / ts  # in samples
        zero = np.zeros(traj.shape[1])
        if s < 0.0:
            return traj[0].copy(), zero, zero
        if s >= h:
            return traj[h].copy(), zero, zero
        k = min(int(s), h - 1)
        frac = s - k
        pos = traj[k] + frac * (traj[k + 1] - traj[k])
        # Segment velocities v_k = (θ^{k+1} − θ^k)/t_s live at the segment midpoints k + ½; the
        # velocity is 0 at the plan's end (the tracker then holds θ^h) and runs from θ̇^0 to v_0
        # over the first half step.
        vel_seg = np.diff(traj, axis=0) / ts  # (h, n)
        m = s - 0.5
        if m <= 0:
            if self.velocity0 is None:
                return pos, vel_seg[0].copy(), zero
            acc0 = (vel_seg[0] - self.velocity0) / (0.5 * ts)
            return pos, self.velocity0 + s * ts * acc0, acc0
        j = min(int(m), h - 1)
        v_a = vel_seg[j]
        v_b = vel_seg[j + 1] if j + 1 < h else zero
        f = m - j
        vel = v_a + f * (v_b - v_a)
        acc = (v_b - v_a) / ts
        return pos, vel, acc


class TrajectoryTracker:
    """Feed-forward + PD tracking of a :class:`Plan`, normalised to the action box.

    Args:
        kp: position gain [1/s²] (scalar or per joint).
        kd: velocity gain [1/s] (scalar or per joint).
    """

    def __init__(self, kp: float | np.ndarray = 25.0, kd: float | np.ndarray = 10.0):
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        if not (np.isfinite(self.kp).all() and np.isfinite(self.kd).all() and (self.kp >= 0).all()
                and (self.kd >= 0).all()):
            raise ProblemError(f"kp and kd must be finite and ≥ 0, got kp={kp!r}, kd={kd!r}")

    def acceleration(self, plan: Plan, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``u = θ̈_d + k_p (θ_d − θ) + k_d (θ̇_d − θ̇)`` [rad/s²]."""
        pos, vel, acc = plan.sample(t)
        return acc + self.kp * (pos - q) + self.kd * (vel - dq)

    def action(self, plan: Plan, t: float, q: np.ndarray, dq: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """``u / ū`` clipped to ``[−1, 1]`` (the joint part of an rsis action)."""
        return np.clip(self.acceleration(plan, t, q, dq) / scale, -1.0, 1.0)
