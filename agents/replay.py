"""A human that plays a recorded hand trajectory back (:mod:`agents.recording`).

The world moves the hands only by bounded accelerations, so a replay cannot set positions: it
*tracks* the recording. Between samples the world's hands have constant acceleration, i.e.
piecewise-linear velocity and piecewise-quadratic position, which :meth:`ReplayHuman.reference`
interpolates exactly. Each control step the command is

    p̈ = (v_ref(t + t_s) − v_ref(t)) / t_s + k_p (p_ref(t) − p) + k_d (v_ref(t) − v),

a velocity feed-forward that reproduces the recorded step exactly when the hands are on the
trajectory, plus a PD correction (ω = min(``omega``, 0.8 / t_s), k_p = ω², k_d = 2ω, stable for
the sampled double integrator), norm-clipped to the acceleration bound. The world's speed clip
and boundary brakes (:mod:`rsis_gym.human`) may alter a command, so the replay refines it with
Gauss–Newton steps on a copy of the hand model (the world is deterministic and its bounds are
known) until the *realised* state is the recorded next sample (on track) or the PD's intent.

Accuracy: replayed in an env reset with the recording's seed (``recording.metadata.seed``), the
hands start where they started and the replay reproduces the recorded positions to float
precision while the recorded hands stay off the world's boundaries; where the recording was
projected onto a boundary (a hand pressed against a workspace face or the keep-out cylinder at
the speed bound) the step can be missed by up to ~1 cm, corrected within a few steps. From
another start the hands converge to the trajectory within about 4/ω seconds.

``time_scale`` > 1 plays faster (τ = time_scale · t in recording time; velocities scale by
time_scale, accelerations by time_scale²); the scaled speeds must respect the env's bound.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.base import HumanAgent, normalise
from agents.recording import Recording, RecordingMismatchError, load_recording, resolve_recording
from rsis_gym.human import HandDynamics


class ReplayHuman(HumanAgent):
    """Replays a :class:`~agents.recording.Recording` (``make_human("replay", path=...)``).

    Args:
        path: recording file (``.npz``, see :mod:`agents.recording`); a bare file name such as
            ``"neutral_hold_approach.npz"`` (or ``"agents/data/<name>"``) that is not a file here
            names a recording shipped with rsis-gym (:func:`agents.recording.data_path`).
        recording: a :class:`Recording` object instead of ``path``.
        loop: start over at the end; otherwise hold the last recorded position.
        time_scale: playback speed factor (> 0).
        strict: require the env's task and control period to equal the recording's (the
            number of hands must always match).
        omega: bandwidth of the tracking PD [rad/s].

    Raises:
        ValueError: neither or both of ``path`` and ``recording``; bad ``time_scale``/``omega``.
        FileNotFoundError, agents.recording.RecordingFormatError: ``path`` is not a recording
            (:class:`~agents.recording.RecordingTooLargeError`: above the loader's size limits).
        agents.recording.RecordingMismatchError: (at ``bind``) the recording does not fit the env.
    """

    def __init__(self, path: str | Path | None = None, recording: Recording | None = None, loop: bool = True,
                 time_scale: float = 1.0, strict: bool = True, omega: float = 8.0):
        super().__init__()
        if (path is None) == (recording is None):
            raise ValueError(
                "ReplayHuman needs exactly one of path= (a recording file) or recording= (a Recording); "
                f"got path={path!r}, recording={type(recording).__name__ if recording is not None else None}"
            )
        if not (np.isfinite(time_scale) and time_scale > 0):
            raise ValueError(f"time_scale must be a positive number, got {time_scale!r}")
        if not (np.isfinite(omega) and omega > 0):
            raise ValueError(f"omega must be a positive bandwidth in rad/s, got {omega!r}")
        if path is not None:
            path = resolve_recording(path)
        loaded = recording if path is None else load_recording(path)
        if not isinstance(loaded, Recording):
            raise TypeError(f"recording must be an agents.recording.Recording, got {type(loaded).__name__}")
        self.recording: Recording = loaded
        self.path = None if path is None else Path(path)
        self.loop, self.time_scale, self.strict, self.omega = bool(loop), float(time_scale), strict, float(omega)
        rec = self.recording
        dt = rec.metadata.control_dt
        # Per-interval constant accelerations of the recording (the world's integrator).
        self._acc = np.diff(rec.velocity, axis=0) / dt
        self._k = 0
        self.kp = self.kd = 0.0
        self._model: HandDynamics | None = None

    #: Fixed-point iterations that correct the command for the world's clips and brakes.
    refine_iterations = 10

    @property
    def seed(self) -> int | None:
        """The env seed the recording was made with (reset the env with it to start in place)."""
        return self.recording.metadata.seed

    def bind(self, spec) -> None:
        """Check the recording against the env (:meth:`Recording.check_compatible`) and set the gains."""
        rec = self.recording
        rec.check_compatible(spec, strict=self.strict)
        if rec.max_speed * self.time_scale > spec.bounds.max_speed * (1 + 1e-6):
            raise RecordingMismatchError(
                f"at time_scale {self.time_scale} the replayed speed reaches {rec.max_speed * self.time_scale:.3f} "
                f"m/s, the env's bound is {spec.bounds.max_speed} m/s"
            )
        super().bind(spec)
        w = min(self.omega, 0.8 / spec.control_dt)
        self.kp, self.kd = w * w, 2.0 * w
        self._model = HandDynamics(spec.bounds, spec.n_hands, planar_z=0.0 if spec.planar else None)

    def reset(self, seed: int | None = None) -> None:
        """Restart playback from the beginning of the recording."""
        super().reset(seed)
        self._k = 0

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference hand positions [m] and velocities [m/s] ``(n_hands, 3)`` at env time ``t`` [s].

        Exact interpolation of the recording's constant-acceleration intervals at recording
        time τ = time_scale · t (wrapped if ``loop``; the last sample, at rest, after the end).
        """
        rec = self.recording
        dt = rec.metadata.control_dt
        tau = self.time_scale * t
        if self.loop:
            tau = tau % rec.duration
        elif tau > rec.duration * (1 + 1e-12):
            return rec.position[-1].copy(), np.zeros_like(rec.velocity[-1])
        i = int(np.floor(tau / dt + 1e-9))
        s = tau - i * dt
        if abs(s) < 1e-12 or i >= rec.n_steps:
            i = min(i, rec.n_steps)
            return rec.position[i].copy(), rec.velocity[i] * self.time_scale
        a = self._acc[i]
        p = rec.position[i] + rec.velocity[i] * s + 0.5 * a * s * s
        v = rec.velocity[i] + a * s
        return p, v * self.time_scale

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Feed-forward + PD acceleration tracking the recording (normalised, within bounds)."""
        spec = self._require_spec()
        dt = spec.control_dt
        pos, vel = self.hands(obs)
        pos, vel = pos.astype(float), vel.astype(float)
        t = self._k * dt
        p_ref, v_ref = self.reference(t)
        p_next, v_next = self.reference(t + dt)
        wraps = self.loop and self._wraps(t, t + dt)
        if wraps:
            v_next = v_ref  # no feed-forward across the jump back to the start
        acc = (v_next - v_ref) / dt + self.kp * (p_ref - pos) + self.kd * (v_ref - vel)
        if spec.planar:
            acc[:, 2] = 0.0
        self._k += 1
        amax = spec.bounds.max_acceleration
        acc = _clip_norm(acc, amax)
        on_track = not wraps and np.abs(pos - p_ref).max() < self.on_track_tolerance
        if on_track:  # aim at the recorded next state itself (it was reachable from here)
            target = (p_next, v_next)
        else:
            v_target = vel + acc * dt
            target = (pos + 0.5 * (vel + v_target) * dt, v_target)
        return normalise(self._realise(pos, vel, acc, target, dt), amax)

    #: Position error [m] below which the replay aims at the recorded next sample directly.
    on_track_tolerance = 1e-3

    def _realise(self, pos, vel, acc, target, dt: float) -> np.ndarray:
        """A command whose realised state (after the world's clips and brakes) is closest to ``target``.

        Gauss–Newton steps on a copy of the hand model, residual ``[v_err; p_err / t_s]``,
        Jacobian ``[t_s; t_s / 2]`` of the unconstrained double integrator.
        """
        model, amax = self._model, self._require_spec().bounds.max_acceleration
        assert model is not None  # set by bind, which _require_spec checked
        p_target, v_target = target
        cmd, best, best_err = acc, acc, np.inf
        for _ in range(self.refine_iterations):
            model.position, model.velocity = pos.copy(), vel.copy()
            model.step(cmd, dt)
            err_v = v_target - model.velocity
            err_p = (p_target - model.position) / dt
            e = float(np.abs(err_v).max() + np.abs(err_p).max())
            if e < best_err:
                best, best_err = cmd, e
            if e < 1e-10:
                break
            cmd = _clip_norm(cmd + (err_v + 0.5 * err_p) / (1.25 * dt), amax)
        return best

    def _wraps(self, t0: float, t1: float) -> bool:
        d = self.recording.duration
        return int(np.floor(self.time_scale * t1 / d + 1e-9)) != int(np.floor(self.time_scale * t0 / d + 1e-9))


def _clip_norm(acc: np.ndarray, bound: float) -> np.ndarray:
    norm = np.linalg.norm(acc, axis=-1, keepdims=True)
    return acc * np.minimum(1.0, bound / np.maximum(norm, 1e-12))
