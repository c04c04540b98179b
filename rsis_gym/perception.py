"""Perception model: the robot's estimate of the human (the paper's measurement eq. 3, y = h(x, v)).

Exact by default. Noise, delay and dropout make the estimate imperfect so controllers can be
tested under realistic sensing; the estimate carries an ``uncertainty`` radius that bounds the
error a shield must cover (Section IV-A, Γ_H):

* Gaussian position noise with standard deviation ``noise_std`` [m] contributes
  ``noise_bound_sigmas · noise_std`` (default 4σ, violated with probability < 1e-4 per axis);
* a delay of ``delay_steps`` control periods contributes ``max_speed · delay_steps · dt``;
* on dropout (probability ``dropout``) the last estimate is extrapolated at constant velocity and
  its uncertainty grows by ``max_speed · dt`` per missed frame.

With the articulated body (``human_model="body"``) :class:`SkeletonPerception` tracks a Kinect-like
skeleton instead (:data:`rsis_gym.human_body.JOINTS`): the same noise and delay per joint, dropout
per joint (each joint is lost on its own with probability ``dropout``), and every joint's own speed
bound in place of ``max_speed``; :meth:`rsis_gym.human_body.BodyModel.parts` turns the joints into
the estimate's spheres.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rsis_gym.checks import integer, real_number
from rsis_gym.state import HumanBounds, HumanEstimate

if TYPE_CHECKING:  # pragma: no cover
    from rsis_gym.human_body import BodyModel


@dataclass(frozen=True)
class PerceptionConfig:
    """Settings of :class:`Perception`.

    Attributes:
        noise_std: position noise standard deviation [m].
        velocity_noise_std: velocity noise standard deviation [m/s].
        delay_steps: measurement delay in control periods.
        dropout: probability that a frame is lost.
        noise_bound_sigmas: how many σ the reported uncertainty covers.
    """

    noise_std: float = 0.0
    velocity_noise_std: float = 0.0
    delay_steps: int = 0
    dropout: float = 0.0
    noise_bound_sigmas: float = 4.0

    def __post_init__(self):
        # Fail closed, as HumanBounds: real numbers only (True is not 1 m, "0.1" is not 0.1 m).
        for name in ("noise_std", "velocity_noise_std", "noise_bound_sigmas"):
            object.__setattr__(self, name, real_number(getattr(self, name), f"perception {name}", minimum=0.0))
        object.__setattr__(self, "delay_steps", integer(self.delay_steps, "perception delay_steps", minimum=0))
        dropout = real_number(self.dropout, "perception dropout", minimum=0.0)
        if dropout >= 1.0:
            raise ValueError(f"perception dropout must be in [0, 1), got {self.dropout!r}")
        object.__setattr__(self, "dropout", dropout)

    @property
    def exact(self) -> bool:
        """True when the estimate equals the true state."""
        return self.noise_std == 0 and self.velocity_noise_std == 0 and self.delay_steps == 0 and self.dropout == 0


class Perception:
    """Turns the true hand states into the robot's :class:`HumanEstimate`."""

    def __init__(self, config: PerceptionConfig, names: tuple[str, ...], radius: np.ndarray,
                 bounds: HumanBounds, dt: float):
        self.config = config
        self.names = names
        self.radius = np.asarray(radius, dtype=float)
        self.bounds = bounds
        self.dt = dt
        n = len(names)
        self._zero = np.zeros(n)
        self._static = config.noise_bound_sigmas * config.noise_std * np.sqrt(3.0) + (
            bounds.max_speed * config.delay_steps * dt
        )
        self._buffer: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=config.delay_steps + 1)
        self._last: HumanEstimate | None = None

    def reset(self, position: np.ndarray, velocity: np.ndarray, rng: np.random.Generator) -> HumanEstimate:
        """Start a new episode at the given true state."""
        self._buffer.clear()
        self._last = None
        return self.observe(position, velocity, rng)

    def observe(self, position: np.ndarray, velocity: np.ndarray, rng: np.random.Generator) -> HumanEstimate:
        """One control period's estimate of the true hand ``position`` / ``velocity`` (n, 3)."""
        cfg = self.config
        if cfg.exact:
            est = HumanEstimate(self.names, position.copy(), velocity.copy(), self.radius, self._zero)
            self._last = est
            return est
        self._buffer.append((position.copy(), velocity.copy()))
        if self._last is not None and cfg.dropout > 0 and rng.random() < cfg.dropout:
            last = self._last
            est = HumanEstimate(
                self.names,
                last.position + last.velocity * self.dt,
                last.velocity,
                self.radius,
                last.uncertainty + self.bounds.max_speed * self.dt,
            )
        else:
            p, v = self._buffer[0]
            if cfg.noise_std > 0:
                p = p + rng.normal(0.0, cfg.noise_std, size=p.shape)
            if cfg.velocity_noise_std > 0:
                v = v + rng.normal(0.0, cfg.velocity_noise_std, size=v.shape)
            est = HumanEstimate(self.names, p, v, self.radius, self._zero + self._static)
        self._last = est
        return est


class SkeletonPerception:
    """Turns the true skeleton of the articulated body into the robot's :class:`HumanEstimate` (module doc).

    The estimate's entries are :attr:`rsis_gym.human_body.BodyModel.names` (the hands first, as
    in the hands-only estimate); its ``uncertainty`` of a limb sphere is the larger of its two
    joints' (a point between two joints is off by at most the larger of their errors), and its
    ``max_speed`` / ``max_acceleration`` / ``speed_bound`` are the parts' speed profile
    (:mod:`rsis_gym.human_body`: gain × the hand bounds, gain × the perceived hand speed).
    """

    def __init__(self, config: PerceptionConfig, body: BodyModel, bounds: HumanBounds, dt: float):
        self.config = config
        self.body = body
        self.names = body.names
        self.dt = dt
        speed, acc = body.joint_bounds(bounds)
        self._joint_speed = speed
        self._static = config.noise_bound_sigmas * config.noise_std * np.sqrt(3.0) + speed * config.delay_steps * dt
        self.max_speed, self.max_acceleration = body.entry_bounds(speed), body.entry_bounds(acc)
        # speed_bound = entry gains × the perceived speed of the hand driving each joint.
        gain, side = body.joint_gains(bounds), body.joint_sides()
        self._side_weights = np.stack([body.entry_bounds(np.where(side == arm, gain, 0.0)) for arm in (0, 1)], axis=1)
        self._speed_lag = bounds.max_acceleration * config.delay_steps * dt  # a delayed speed may have grown since
        self._zero = np.zeros(len(speed))
        # Exact perception sees the true skeleton, whose limb lengths are constant: so are the chain
        # radii, taken from the first skeleton of an episode (reset).
        self._exact_radius: np.ndarray | None = None
        self._zero_entries = np.zeros(len(self.names))
        self._buffer: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=config.delay_steps + 1)
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def reset(self, position: np.ndarray, velocity: np.ndarray, rng: np.random.Generator) -> HumanEstimate:
        """Start a new episode at the given true skeleton."""
        self._buffer.clear()
        self._last = None
        if self.config.exact:
            self._exact_radius = self.body.parts(position, velocity, self._zero)[2]
        return self.observe(position, velocity, rng)

    def observe(self, position: np.ndarray, velocity: np.ndarray, rng: np.random.Generator) -> HumanEstimate:
        """One control period's estimate of the true joint ``position`` / ``velocity`` ``(len(JOINTS), 3)``."""
        cfg = self.config
        if self._exact_radius is not None:
            centre, vel = self.body.interpolate(position, velocity)
            return HumanEstimate(self.names, centre, vel, self._exact_radius, self._zero_entries, self.max_speed,
                                 self.max_acceleration, self._speed_bound(velocity))
        if cfg.exact:
            raise RuntimeError("SkeletonPerception.observe() before reset()")
        self._buffer.append((position.copy(), velocity.copy()))
        p, v = self._buffer[0]
        if cfg.noise_std > 0:
            p = p + rng.normal(0.0, cfg.noise_std, size=p.shape)
        if cfg.velocity_noise_std > 0:
            v = v + rng.normal(0.0, cfg.velocity_noise_std, size=v.shape)
        unc = self._static.copy()
        if self._last is not None and cfg.dropout > 0:
            lost = rng.random(len(unc)) < cfg.dropout
            if lost.any():
                lp, lv, lu = self._last
                p, v = p.copy(), v.copy()
                p[lost] = lp[lost] + lv[lost] * self.dt
                v[lost] = lv[lost]
                unc[lost] = lu[lost] + self._joint_speed[lost] * self.dt
        self._last = (p, v, unc)
        centre, vel, radius, part_unc = self.body.parts(p, v, unc)
        return HumanEstimate(self.names, centre, vel, radius, part_unc, self.max_speed, self.max_acceleration,
                             self._speed_bound(v))

    def _speed_bound(self, joint_velocity: np.ndarray) -> np.ndarray:
        """Each entry's current speed bound: its gains on the two hands × their (perceived) speeds.

        A delayed estimate's hand speed may since have grown by ``a × delay``, which is added.
        """
        hand_speed = np.sqrt((joint_velocity[0:2] ** 2).sum(axis=1)) + self._speed_lag
        return self._side_weights @ hand_speed
