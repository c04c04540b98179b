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

Reading is bounded: a file above :data:`MAX_FILE_BYTES`, or whose members add up to more than
:data:`MAX_UNCOMPRESSED_BYTES` by the archive's own directory (read before anything is
decompressed), is refused with :class:`RecordingTooLargeError`; whatever else is wrong with a
file is a :class:`RecordingFormatError` that says what was expected. The recordings shipped with
rsis-gym (``agents/data/``) are found by bare name from any directory (:func:`data_path`).

Recording: :class:`RecordHuman` wraps any rsis Gymnasium env (robot's or human's view) and
records every episode; :class:`HumanRecorder` does the same for the PettingZoo core.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
import zipfile
from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from numbers import Real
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
#: Largest recording file :func:`load_recording` reads by default [bytes] (a 200-step one is ~30 kB).
MAX_FILE_BYTES = 64 * 2**20
#: Largest sum of the members' uncompressed sizes :func:`load_recording` accepts by default [bytes].
MAX_UNCOMPRESSED_BYTES = 256 * 2**20
#: Most archive members :func:`load_recording` accepts (a recording has about ten).
MAX_MEMBERS = 256


class RecordingError(ValueError):
    """Base class of recording errors."""


class RecordingFormatError(RecordingError):
    """A file that is not a valid recording: corrupt, wrong format or version, bad arrays."""


class RecordingTooLargeError(RecordingFormatError):
    """A file above the loader's size limits (on disk, or uncompressed by the archive's directory)."""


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

    Raises:
        RecordingFormatError: a field of the wrong type (a string ``control_dt``, a bool
            ``n_hands``), ``control_dt`` not a positive finite period, ``n_hands`` < 1, or
            ``bounds`` that are not valid :class:`HumanBounds` (NaN, non-positive, unknown keys).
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

    def __post_init__(self):
        for name in ("task", "source", "created", "notes"):
            if not isinstance(getattr(self, name), str):
                raise RecordingFormatError(f"recording metadata {name} must be a string, got {getattr(self, name)!r}")
        dt = self.control_dt
        if isinstance(dt, bool) or not isinstance(dt, Real) or not (math.isfinite(dt) and dt > 0):
            raise RecordingFormatError(f"recording metadata control_dt must be a positive number [s], got {dt!r}")
        object.__setattr__(self, "control_dt", float(dt))
        if isinstance(self.n_hands, bool) or not isinstance(self.n_hands, int) or self.n_hands < 1:
            raise RecordingFormatError(f"recording metadata n_hands must be an integer ≥ 1, got {self.n_hands!r}")
        names = self.hand_names
        if not isinstance(names, (tuple, list)) or not all(isinstance(n, str) for n in names):
            raise RecordingFormatError(f"recording metadata hand_names must be a list of strings, got {names!r}")
        object.__setattr__(self, "hand_names", tuple(names))
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, int)):
            raise RecordingFormatError(f"recording metadata seed must be an integer or null, got {self.seed!r}")
        if not isinstance(self.generated, bool):
            raise RecordingFormatError(f"recording metadata generated must be true or false, got {self.generated!r}")
        if not isinstance(self.bounds, dict):
            raise RecordingFormatError(f"recording metadata bounds must be an object of HumanBounds fields, "
                                       f"got {self.bounds!r}")
        self.human_bounds()  # the recorded bounds must be bounds

    def human_bounds(self) -> HumanBounds | None:
        """The recorded bounds as :class:`HumanBounds` (``None`` if not recorded).

        Raises:
            RecordingFormatError: the recorded values do not make a :class:`HumanBounds`.
        """
        if not self.bounds:
            return None
        known = {f.name for f in fields(HumanBounds)}
        if not set(self.bounds) <= known:
            unknown = sorted(set(self.bounds) - known)
            raise RecordingFormatError(f"recording metadata bounds has unknown keys {unknown}; "
                                       f"expected HumanBounds fields {sorted(known)}")
        try:  # non-finite numbers are stored as strings ("inf"): standard JSON has none
            values: dict[str, Any] = {k: (float(v) if isinstance(v, str) else v) for k, v in self.bounds.items()}
            return HumanBounds(**values)
        except (TypeError, ValueError) as err:
            raise RecordingFormatError(f"recording metadata bounds are not valid HumanBounds: {err}") from err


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
            arr = np.asarray(getattr(self, name))
            if arr.dtype.kind not in "fiu":
                raise RecordingFormatError(f"recording {name} must be a real-number array, got dtype {arr.dtype}")
            arr = arr.astype(float)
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
        extras = {}
        for key, value in self.extras.items():
            arr = np.asarray(value)
            if arr.dtype.kind not in "fiub":
                raise RecordingFormatError(f"recording extra {key!r} must be a numeric array, got dtype {arr.dtype}")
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


def bounds_metadata(bounds: HumanBounds) -> dict[str, Any]:
    """The ``bounds`` metadata of a recording made under ``bounds`` (JSON-ready; infinities as strings)."""
    out = asdict(bounds)
    out["workspace_low"] = list(out["workspace_low"])
    out["workspace_high"] = list(out["workspace_high"])
    # Standard JSON has no infinity (an unbounded keep-out height): store it as a string.
    return {k: (str(v) if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}


def data_path(name: str) -> Path:
    """The file of a recording shipped with rsis-gym, ``agents/data/<name>``, from any directory.

    Raises:
        FileNotFoundError: no shipped recording of that name (the message lists them).
    """
    shipped = resources.files("agents").joinpath("data")
    resource = shipped.joinpath(name)
    if Path(name).name != name or not resource.is_file():
        names = sorted(r.name for r in shipped.iterdir() if r.name.endswith((".npz", ".bvh")))
        raise FileNotFoundError(f"no shipped recording {name!r}; rsis-gym ships {names}")
    return Path(str(resource))  # the package is installed on a file system (its MJCF assets are, too)


def resolve_recording(path: str | Path) -> Path:
    """``path`` if it is a file; else, for a bare file name or ``agents/data/<name>``, the shipped one.

    Raises:
        FileNotFoundError: neither exists.
    """
    path = Path(path)
    if path.is_file():
        return path
    if path.parent == Path(".") or path.parent == Path("agents", "data"):
        try:
            return data_path(path.name)
        except FileNotFoundError as err:
            raise FileNotFoundError(f"no recording at {path}, nor among the shipped ones ({err})") from None
    raise FileNotFoundError(f"no recording at {path}")


def load_recording(path: str | Path, *, max_bytes: int = MAX_FILE_BYTES,
                   max_uncompressed_bytes: int = MAX_UNCOMPRESSED_BYTES) -> Recording:
    """Read a recording written by :meth:`Recording.save`.

    ``path`` is resolved by :func:`resolve_recording` (a shipped recording by bare name). The
    file is an untrusted input: it is read whole only below ``max_bytes``, its members are
    decompressed only if the archive's directory says they add up to at most
    ``max_uncompressed_bytes``, and NumPy reads them without pickle.

    Raises:
        FileNotFoundError: no file at ``path`` (nor a shipped recording of that name).
        RecordingTooLargeError: the file or its uncompressed members exceed the limits.
        RecordingFormatError: the file is not a readable ``.npz``, lacks keys, has another
            ``format`` or ``version``, malformed metadata or arrays.
    """
    path = resolve_recording(path)
    size = path.stat().st_size
    if size > max_bytes:
        raise RecordingTooLargeError(f"{path} has {size} bytes; recordings are read up to {max_bytes} bytes "
                                     "(load_recording(..., max_bytes=...))")
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise RecordingTooLargeError(f"{path} grew beyond {max_bytes} bytes while being read")
    files = _read_npz(path, data, max_uncompressed_bytes)
    missing = [k for k in ("format", "version", "metadata", "position", "velocity") if k not in files]
    if missing:
        raise RecordingFormatError(f"{path} lacks the recording keys {missing}; it has {sorted(files)}")
    fmt = files["format"]
    if fmt.shape != () or fmt.dtype.kind != "U" or str(fmt) != FORMAT_NAME:
        raise RecordingFormatError(f"{path} has format {str(fmt)!r}, expected {FORMAT_NAME!r}")
    version = files["version"]
    if version.shape != () or version.dtype.kind not in "iu":
        raise RecordingFormatError(f"{path} has version {version!r}, expected an integer scalar")
    if int(version) != FORMAT_VERSION:
        raise RecordingFormatError(
            f"{path} is recording format version {int(version)}; this rsis-gym reads version {FORMAT_VERSION}"
        )
    metadata = _metadata_from_json(path, files["metadata"])
    extras = {k[len("extra/"):]: v for k, v in files.items() if k.startswith("extra/")}
    try:
        return Recording(files["position"], files["velocity"], metadata, extras)
    except RecordingFormatError as err:
        raise RecordingFormatError(f"{path}: {err}") from None


def _read_npz(path: Path, data: bytes, max_uncompressed_bytes: int) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` archive ``data``, its directory checked against the limits first."""
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile as err:
        raise RecordingFormatError(f"{path} is not a readable .npz recording (expected a zip archive of "
                                   f".npy arrays, as Recording.save writes): {err}") from err
    with archive:
        members = archive.infolist()
        if len(members) > MAX_MEMBERS:
            raise RecordingTooLargeError(f"{path} has {len(members)} archive members; a recording has at most "
                                         f"{MAX_MEMBERS}")
        total = sum(m.file_size for m in members)
        if total > max_uncompressed_bytes:
            raise RecordingTooLargeError(
                f"{path} would decompress to {total} bytes (by its zip directory); recordings are read up to "
                f"{max_uncompressed_bytes} bytes (load_recording(..., max_uncompressed_bytes=...))")
        not_npy = [m.filename for m in members if not m.filename.endswith(".npy")]
        if not_npy:
            raise RecordingFormatError(f"{path} is not a readable .npz recording: members {not_npy} are not .npy")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise RecordingFormatError(f"{path} is not a readable .npz recording: {err}") from err


def _reject_constant(name: str):
    raise ValueError(f"{name} is not standard JSON")


def _metadata_from_json(path: Path, value: np.ndarray) -> RecordingMetadata:
    """The ``metadata`` member: a JSON object of :class:`RecordingMetadata` fields."""
    if value.shape != () or value.dtype.kind != "U":
        raise RecordingFormatError(f"{path} has metadata of dtype {value.dtype} and shape {value.shape}; "
                                   "expected one JSON string")
    try:
        meta = json.loads(str(value), parse_constant=_reject_constant)
    except ValueError as err:  # json.JSONDecodeError is one
        raise RecordingFormatError(f"{path} has malformed metadata (expected a JSON object): {err}") from err
    if not isinstance(meta, dict):
        raise RecordingFormatError(f"{path} has malformed metadata: expected a JSON object of "
                                   f"{[f.name for f in fields(RecordingMetadata)]}, got {type(meta).__name__}")
    unknown = set(meta) - {f.name for f in fields(RecordingMetadata)}
    if unknown:
        raise RecordingFormatError(f"{path} has malformed metadata: unknown keys {sorted(unknown)}")
    try:
        return RecordingMetadata(**meta)
    except TypeError as err:  # a required field is missing
        raise RecordingFormatError(f"{path} has malformed metadata: {err}") from err
    except RecordingFormatError as err:
        raise RecordingFormatError(f"{path} has malformed metadata: {err}") from None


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
        meta = RecordingMetadata(
            task=spec.task,
            control_dt=float(spec.control_dt),
            n_hands=spec.n_hands,
            hand_names=tuple(HAND_NAMES),
            bounds=bounds_metadata(spec.bounds),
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
