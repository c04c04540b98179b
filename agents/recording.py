"""Recorded human motion: the hand trajectories of an episode, saved to and loaded from a file.

A :class:`Recording` holds the hand states of one episode at every control step — positions and
velocities ``(T + 1, n_hands, 3)``, from the reset state to the last step — plus the metadata
that says under which conditions they were produced (task, control period, human-motion bounds,
seed, source). :class:`~agents.replay.ReplayHuman` plays it back; the paper's human-in-the-loop
platform stores such data "for offline analysis in order to let the robot build better
cognitive models" (Section VI-A), e.g. to fit the predictor of eq. 9.

File format (version :data:`FORMAT_VERSION`), a NumPy ``.npz`` archive read with
``allow_pickle=False``:

===================  =========================================================================
key                  content
===================  =========================================================================
``format``           the string ``"rsis-human-recording"``
``version``          integer format version (currently 1)
``metadata``         JSON object: ``task``, ``control_dt`` [s], ``n_hands``, ``hand_names``,
                     ``bounds`` (the :class:`~rsis_gym.state.HumanBounds` fields), ``seed``
                     (int or null), ``source`` (e.g. ``"scripted:waypoints"``, ``"teleop"``),
                     ``generated`` (true for synthetic data), ``created`` (ISO time),
                     ``notes``
``position``         float64 ``(T + 1, n_hands, 3)`` hand centres [m], world frame
``velocity``         float64 ``(T + 1, n_hands, 3)`` hand velocities [m/s]
``extra/<name>``     optional float arrays with first dimension ``T + 1`` (e.g. ``robot_q``,
                     ``min_distance``)
===================  =========================================================================

Recording: :class:`RecordHuman` wraps any rsis Gymnasium env (robot's or human's view) and
records every episode; :class:`HumanRecorder` does the same for the PettingZoo core.
"""

from __future__ import annotations

import datetime as _dt
import json
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rsis_gym.state import HumanBounds
from rsis_gym.world import HAND_NAMES

#: Value of the ``format`` key.
FORMAT_NAME = "rsis-human-recording"
#: Version written by :meth:`Recording.save`; the only one :func:`load_recording` reads.
FORMAT_VERSION = 1
#: Relative tolerance on ``control_dt`` when a recording is checked against an env.
DT_RTOL = 1e-6


class RecordingError(ValueError):
    """Base class of recording errors."""


class RecordingFormatError(RecordingError):
    """A file that is not a valid recording: corrupt, wrong format or version, bad arrays."""


class RecordingMismatchError(RecordingError):
    """A valid recording that does not fit the env it is used with (task, period, hands, bounds)."""


@dataclass(frozen=True)
class RecordingMetadata:
    """Conditions under which a recording was made.

    Attributes:
        task: task name (``"planar_reach"``, ``"neutral_hold"``, ``"pick_place"``).
        control_dt: control period t_s between samples [s].
        n_hands: number of hands.
        hand_names: MuJoCo names of the hands.
        bounds: the :class:`~rsis_gym.state.HumanBounds` fields of the env.
        seed: env seed of the episode (``None`` if unknown).
        source: who moved the hands, e.g. ``"scripted:waypoints"``, ``"teleop"``, ``"learned"``.
        generated: the data are synthetic (scripted or learned), not a person's motion.
        created: ISO-8601 creation time.
        notes: free text.
    """

    task: str
    control_dt: float
    n_hands: int
    hand_names: tuple[str, ...] = ()
    bounds: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None
    source: str = "unknown"
    generated: bool = False
    created: str = ""
    notes: str = ""

    def human_bounds(self) -> HumanBounds | None:
        """The recorded bounds as :class:`HumanBounds` (``None`` if not recorded)."""
        if not self.bounds:
            return None
        b: dict[str, Any] = {k: (float(v) if isinstance(v, str) else v) for k, v in self.bounds.items()}
        for key in ("workspace_low", "workspace_high"):
            if key in b:
                b[key] = tuple(float(x) for x in b[key])
        return HumanBounds(**b)


@dataclass(frozen=True)
class Recording:
    """Hand trajectories of one episode and their metadata.

    Attributes:
        position: ``(T + 1, n_hands, 3)`` hand positions [m] at the reset and after every step.
        velocity: ``(T + 1, n_hands, 3)`` hand velocities [m/s], same samples.
        metadata: :class:`RecordingMetadata`.
        extras: optional per-sample arrays ``(T + 1, ...)`` by name.

    Raises:
        RecordingFormatError: shapes disagree with each other or with ``metadata.n_hands``, or
            the arrays contain NaN/inf.
    """

    position: np.ndarray
    velocity: np.ndarray
    metadata: RecordingMetadata
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        n = self.metadata.n_hands
        for name in ("position", "velocity"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 3 or arr.shape[1:] != (n, 3) or arr.shape[0] < 2:
                raise RecordingFormatError(
                    f"recording {name} must have shape (T + 1 ≥ 2, n_hands={n}, 3), got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise RecordingFormatError(f"recording {name} contains NaN or inf")
            object.__setattr__(self, name, arr)
        if self.position.shape != self.velocity.shape:
            raise RecordingFormatError(
                f"recording position {self.position.shape} and velocity {self.velocity.shape} differ in shape"
            )
        if not (np.isfinite(self.metadata.control_dt) and self.metadata.control_dt > 0):
            raise RecordingFormatError(f"recording control_dt must be > 0 s, got {self.metadata.control_dt!r}")
        extras = {}
        for key, value in self.extras.items():
            arr = np.asarray(value)
            if arr.shape[:1] != (len(self.position),):
                raise RecordingFormatError(
                    f"recording extra {key!r} must have first dimension {len(self.position)}, got shape {arr.shape}"
                )
            extras[key] = arr
        object.__setattr__(self, "extras", extras)

    @property
    def n_steps(self) -> int:
        """Number of control steps T (samples − 1)."""
        return len(self.position) - 1

    @property
    def duration(self) -> float:
        """T · t_s [s]."""
        return self.n_steps * self.metadata.control_dt

    @property
    def max_speed(self) -> float:
        """Largest recorded hand speed [m/s]."""
        return float(np.linalg.norm(self.velocity, axis=-1).max())

    # --- files ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the recording as a version-:data:`FORMAT_VERSION` ``.npz`` (see the module doc)."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = asdict(self.metadata)
        meta["hand_names"] = list(meta["hand_names"])
        arrays: dict[str, Any] = {
            "format": np.array(FORMAT_NAME),
            "version": np.array(FORMAT_VERSION),
            "metadata": np.array(json.dumps(meta, sort_keys=True, allow_nan=False)),
            "position": self.position,
            "velocity": self.velocity,
        }
        for key, value in self.extras.items():
            arrays[f"extra/{key}"] = value
        with open(path, "wb") as f:
            np.savez_compressed(f, **arrays)
        return path

    def check_compatible(self, spec, *, strict: bool = True) -> None:
        """Raise :class:`RecordingMismatchError` unless the recording fits an env's ``HumanSpec``.

        Checks the number of hands always; with ``strict`` also the task and the control
        period; and that the recorded speeds and positions respect the env's bounds (a
        trajectory the world would not allow cannot be replayed).
        """
        meta = self.metadata
        if meta.n_hands != spec.n_hands:
            raise RecordingMismatchError(
                f"recording has {meta.n_hands} hands, the env has {spec.n_hands}"
            )
        if strict and meta.task != spec.task:
            raise RecordingMismatchError(
                f"recording was made on task {meta.task!r}, the env runs task {spec.task!r} "
                "(pass strict=False to replay it anyway)"
            )
        if strict and not np.isclose(meta.control_dt, spec.control_dt, rtol=DT_RTOL, atol=0.0):
            raise RecordingMismatchError(
                f"recording has control_dt {meta.control_dt} s, the env has {spec.control_dt} s "
                "(pass strict=False to resample it)"
            )
        bounds = spec.bounds
        if self.max_speed > bounds.max_speed * (1 + 1e-6) + 1e-9:
            raise RecordingMismatchError(
                f"recorded hand speed reaches {self.max_speed:.3f} m/s, the env's bound is {bounds.max_speed} m/s"
            )
        low, high = np.asarray(bounds.workspace_low), np.asarray(bounds.workspace_high)
        outside = (self.position < low - 1e-6) | (self.position > high + 1e-6)
        if spec.planar:
            outside[..., 2] = False
        if outside.any():
            k = int(np.argwhere(outside.any(axis=(1, 2)))[0, 0])
            raise RecordingMismatchError(
                f"recorded hand positions leave the env's workspace [{low}, {high}] (first at sample {k}: "
                f"{self.position[k].tolist()})"
            )


def load_recording(path: str | Path) -> Recording:
    """Read a recording written by :meth:`Recording.save`.

    Raises:
        FileNotFoundError: no file at ``path``.
        RecordingFormatError: the file is not a readable ``.npz``, lacks keys, has another
            ``format`` or ``version``, malformed metadata or arrays.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    try:
        with np.load(path, allow_pickle=False) as npz:
            files = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise RecordingFormatError(f"{path} is not a readable .npz recording: {err}") from err
    missing = [k for k in ("format", "version", "metadata", "position", "velocity") if k not in files]
    if missing:
        raise RecordingFormatError(f"{path} lacks the recording keys {missing}; it has {sorted(files)}")
    fmt = str(files["format"])
    if fmt != FORMAT_NAME:
        raise RecordingFormatError(f"{path} has format {fmt!r}, expected {FORMAT_NAME!r}")
    try:
        version = int(files["version"])
    except (TypeError, ValueError) as err:
        raise RecordingFormatError(f"{path} has a non-integer version {files['version']!r}") from err
    if version != FORMAT_VERSION:
        raise RecordingFormatError(
            f"{path} is recording format version {version}; this rsis-gym reads version {FORMAT_VERSION}"
        )
    try:
        meta = json.loads(str(files["metadata"]))
        meta["hand_names"] = tuple(meta.get("hand_names", ()))
        metadata = RecordingMetadata(**meta)
    except (json.JSONDecodeError, TypeError) as err:
        raise RecordingFormatError(f"{path} has malformed metadata: {err}") from err
    extras = {k[len("extra/"):]: v for k, v in files.items() if k.startswith("extra/")}
    return Recording(files["position"], files["velocity"], metadata, extras)


# --- recording episodes -------------------------------------------------------------------------
def _core_of(env):
    """The :class:`~rsis_gym.core.RSISParallelEnv` of a Gymnasium rsis env or the core itself."""
    base = env.unwrapped if isinstance(env, gym.Env) else env
    core = getattr(base, "core", base)
    if not (hasattr(core, "world") and hasattr(core, "human_spec")):
        raise TypeError(f"expected an rsis env (Gymnasium view or parallel core), got {type(env).__name__}")
    return core


class HumanRecorder:
    """Samples the true hand states of an rsis core into :class:`Recording` objects.

    Call :meth:`start` after a reset, :meth:`sample` after every step and :meth:`finish` at the
    end of the episode.

    Args:
        env: an rsis Gymnasium env or :class:`~rsis_gym.core.RSISParallelEnv`.
        source: the ``source`` metadata entry.
        generated: the ``generated`` metadata entry.
        robot_state: also record ``robot_q``, ``robot_dq`` and ``min_distance`` extras.
        notes: the ``notes`` metadata entry.
    """

    def __init__(self, env, source: str = "unknown", generated: bool = False, robot_state: bool = True,
                 notes: str = ""):
        self.core = _core_of(env)
        self.source, self.generated, self.robot_state, self.notes = source, generated, robot_state, notes
        self._samples: list[tuple] | None = None
        self._seed: int | None = None

    @property
    def recording(self) -> bool:
        """An episode is being recorded."""
        return self._samples is not None

    def start(self, seed: int | None = None) -> None:
        """Begin a new episode at the current (reset) state."""
        self._samples = []
        self._seed = seed
        self.sample()

    def sample(self) -> None:
        """Append the current hand (and robot) state."""
        if self._samples is None:
            raise RuntimeError("HumanRecorder.sample() before start(); call start() after the env's reset")
        world = self.core.world
        robot = (world.q, world.dq, world.min_distance(), float(world.collision)) if self.robot_state else ()
        self._samples.append((world.hands.position.copy(), world.hands.velocity.copy(), *robot))

    def finish(self) -> Recording | None:
        """The recording of the episode so far (``None`` if it has no step yet); stops recording."""
        samples, self._samples = self._samples, None
        if not samples or len(samples) < 2:
            return None
        core = self.core
        spec = core.human_spec
        bounds = asdict(spec.bounds)
        bounds["workspace_low"] = list(bounds["workspace_low"])
        bounds["workspace_high"] = list(bounds["workspace_high"])
        # Standard JSON has no infinity (an unbounded keep-out height): store it as a string.
        bounds = {k: (str(v) if isinstance(v, float) and not np.isfinite(v) else v) for k, v in bounds.items()}
        meta = RecordingMetadata(
            task=spec.task,
            control_dt=float(spec.control_dt),
            n_hands=spec.n_hands,
            hand_names=tuple(HAND_NAMES),
            bounds=bounds,
            seed=self._seed,
            source=self.source,
            generated=self.generated,
            created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            notes=self.notes,
        )
        cols = list(zip(*samples))
        extras = {}
        if self.robot_state:
            extras = {"robot_q": np.array(cols[2]), "robot_dq": np.array(cols[3]),
                      "min_distance": np.array(cols[4]), "collision": np.array(cols[5])}
        return Recording(np.array(cols[0]), np.array(cols[1]), meta, extras)


class RecordHuman(gym.Wrapper):
    """Record the human's hand trajectories of every episode of an rsis Gymnasium env.

    Finished episodes (terminated, truncated, or cut short by a new ``reset``) are appended to
    :attr:`recordings`; :meth:`save` writes the latest one.

    Args:
        env: an rsis env (``rsis/...-v0`` or ``rsis/...Human-v0``, possibly wrapped).
        source, generated, robot_state, notes: see :class:`HumanRecorder`.
    """

    def __init__(self, env: gym.Env, source: str = "unknown", generated: bool = False, robot_state: bool = True,
                 notes: str = ""):
        super().__init__(env)
        self.recorder = HumanRecorder(env, source, generated, robot_state, notes)
        self.recordings: list[Recording] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Close the running episode's recording and start a new one."""
        self._close_episode()
        out = self.env.reset(seed=seed, options=options)
        self.recorder.start(seed)
        return out

    def step(self, action):
        """Step and record the new hand state; close the recording when the episode ends."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.recorder.recording:
            self.recorder.sample()
            if terminated or truncated:
                self._close_episode()
        return obs, reward, terminated, truncated, info

    def _close_episode(self) -> None:
        if self.recorder.recording:
            rec = self.recorder.finish()
            if rec is not None:
                self.recordings.append(rec)

    def finish(self) -> Recording | None:
        """Close the running episode now and return the latest recording (``None`` if none)."""
        self._close_episode()
        return self.recordings[-1] if self.recordings else None

    def save(self, path: str | Path) -> Path:
        """Write the latest recording (closing the running episode first)."""
        rec = self.finish()
        if rec is None:
            raise RuntimeError("nothing recorded yet: reset() and step() the env first")
        return rec.save(path)

    def close(self):
        """Close the running episode's recording and the env."""
        self._close_episode()
        super().close()
