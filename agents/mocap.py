r"""Motion capture (BVH) onto the articulated human of ``human_model="body"``, and this body out to BVH.

**Import.** :func:`load_bvh` parses a Biovision ``.bvh`` file with pybvh (the optional extra
``mocap``) and runs its forward kinematics: every node's position per frame, in metres, in the
file's own axes. :func:`retarget` turns the clip's arms into a replayable
:class:`~agents.recording.Recording` for an env with the body:

1. *Body frame per frame.* With the file's up axis u (``up``, BVH is usually ``"+y"``), the
   shoulder line l = left shoulder − right shoulder, made horizontal and unit, and the facing
   direction f = l × u, every arm vector is expressed in (f, l, u). So the clip's walking and
   turning drop out; only the arms relative to the chest remain.
2. *Onto our body.* (f, l, u) goes to (−x, ±y, +z): the rsis person faces the robot (−x) with
   its ``left_hand`` arm at +y, i.e. on the person's anatomical right. ``sides="names"`` (the
   default) drives ``left_hand`` with the clip's left arm (a mirror image of the clip);
   ``sides="anatomical"`` drives it with the clip's right arm (a proper rotation).
3. *Retarget.* ``method="segments"`` (default) keeps the clip's segment directions and uses
   ours: hand = shoulder + L₁ û₁ + L₂ û₂ with û₁ the upper arm's direction (shoulder → elbow)
   and û₂ the forearm's (elbow → wrist), L₁ = ``ik.upper``, L₂ = ``ik.lower`` (elbow → hand
   centre, our wrist is straight). So the elbow flexion, hence the fraction of the reach, is the
   clip's. ``method="scale"`` places the clip's wrist relative to its shoulder, scaled by
   (L₁ + L₂) / (clip upper arm + forearm).
4. *Into the env's bounds.* Every target is clipped to the arm's reach (``ik.project``) and the
   workspace box; the clip is resampled (linear interpolation) to the env's control period at
   playback speed ``time_scale``; a clip whose hands would exceed the env's speed bound is
   refused (the message gives the ``time_scale`` that fits), or slowed down with
   ``time_scale="auto"``. Finally the hands' own dynamics (:class:`rsis_gym.human.HandDynamics`
   with this arm reach, the world's model) track the targets (a one-step deadbeat law), so the
   recording is a trajectory the world can realise exactly (bounded acceleration included);
   the largest gap to the targets is refused above ``max_deviation``.

**Export.** :func:`save_bvh` writes the body's skeleton (:meth:`rsis_gym.human_body.BodyModel.skeleton`
per frame) as a BVH in the common convention: centimetres, Y up, the character facing +Z, joint
names ``Hips``, ``Spine``, ``Neck``, ``Head``, ``LeftShoulder`` (clavicle), ``LeftArm``,
``LeftForeArm``, ``LeftHand`` (wrist, end site at the hand centre) and the same on the right;
offsets from our body's dimensions, per frame Z-X-Y Euler rotations of the arms (the shortest
rotation from the rest pose, arms hanging down, to each segment's direction). It is the inverse
of the import's default mapping, so import ∘ export is the identity on our body up to the file's
six decimals (about 1e-8 m).

A clip is an untrusted input: a missing file, a file pybvh cannot parse, a skeleton without the
arm joints, a unit or up axis that does not fit a person, NaN values all raise
:class:`MocapError` (a ``ValueError``) saying what was expected; a missing file raises
``FileNotFoundError``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.recording import Recording, RecordingMetadata, bounds_metadata
from rsis_gym.human import HandDynamics
from rsis_gym.human_body import JOINTS, BodyModel
from rsis_gym.optional import require
from rsis_gym.world import HAND_NAMES

#: Length units of a BVH file → metres per file unit (``unit=`` also takes that number).
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
#: Arm roles a clip must have, per side.
ROLES = ("shoulder", "elbow", "wrist")
#: Default joint names per role, tried in order, case-insensitive, after a ``prefix:`` namespace
#: (``mixamorig:LeftArm``); ``{side}`` is ``Left`` or ``Right``. ``LeftArm`` is the shoulder
#: joint of the CMU / Mixamo naming, whose ``LeftShoulder`` is the clavicle.
DEFAULT_NAMES = {
    "shoulder": ("{side}Arm", "{side}UpArm", "{side}UpperArm", "Shoulder{side}", "{side}Shoulder"),
    "elbow": ("{side}ForeArm", "{side}LowArm", "{side}LowerArm", "{side}Elbow", "Elbow{side}"),
    "wrist": ("{side}Wrist", "Wrist{side}", "{side}Hand"),
}
#: Plausible shoulder → elbow → wrist length of a person [m] (a child to a tall adult); outside it
#: the clip's unit is wrong.
ARM_LENGTH_RANGE = (0.3, 1.2)
#: Most the shoulder line may tilt from horizontal [rad] before the up axis is judged wrong.
MAX_SHOULDER_TILT = math.radians(45.0)
#: Margin on the env's speed bound that ``time_scale="auto"`` keeps.
AUTO_SPEED_MARGIN = 0.95
#: Weight w of the next sample's velocity against its position in the tracker (:func:`_track`).
TRACK_VELOCITY_WEIGHT = 0.05
#: Euler order of the exported rotation channels (the CMU convention).
EXPORT_ORDER = "ZXY"
#: Export axes: BVH (x, y, z) = (world y, world z, −world x), cm. The inverse of the import's
#: default mapping (``up="+y"``, ``sides="names"``).
_EXPORT = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
_J = {name: i for i, name in enumerate(JOINTS)}


class MocapError(ValueError):
    """A motion-capture file or clip that cannot be used: unreadable, missing joints, wrong unit or axes."""


@dataclass(frozen=True)
class MocapClip:
    """Node positions of a BVH clip from its forward kinematics.

    Attributes:
        names: node names (joints and end sites, pybvh's ``EndSite<parent>``), in file order.
        parents: index of each node's parent (-1 for the root).
        position: ``(F, N, 3)`` node positions [m] per frame, in the file's axes.
        frame_time: seconds between frames.
        path: the file read.
        unit: the unit the file was read in (metres per file unit).
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    position: np.ndarray
    frame_time: float
    path: Path
    unit: float

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return len(self.position)

    @property
    def duration(self) -> float:
        """(F − 1) · frame_time [s]."""
        return (self.n_frames - 1) * self.frame_time

    def index(self, name: str) -> int:
        """The node index of ``name`` (exact name)."""
        return self.names.index(name)


def _unit_scale(unit: str | float) -> float:
    if isinstance(unit, str):
        if unit not in UNITS:
            raise MocapError(f"unit must be one of {sorted(UNITS)} or metres per file unit, got {unit!r}")
        return UNITS[unit]
    if isinstance(unit, bool) or not isinstance(unit, (int, float)) or not (math.isfinite(unit) and unit > 0):
        raise MocapError(f"unit must be one of {sorted(UNITS)} or a positive number of metres per unit, got {unit!r}")
    return float(unit)


def _axis(text: str, what: str) -> np.ndarray:
    if not (isinstance(text, str) and len(text) == 2 and text[0] in "+-" and text[1] in "xyz"):
        raise MocapError(f"{what} must be a signed axis such as '+y' or '-z', got {text!r}")
    v = np.zeros(3)
    v["xyz".index(text[1])] = 1.0 if text[0] == "+" else -1.0
    return v


def load_bvh(path: str | Path, unit: str | float = "cm") -> MocapClip:
    """Read a BVH file and compute its node positions per frame (pybvh's forward kinematics).

    Args:
        path: the ``.bvh`` file; a bare name that is not a file here names a clip shipped in
            ``agents/data/`` (:func:`agents.recording.data_path`).
        unit: the file's length unit (``"cm"``, usual for BVH; ``"m"``, ``"mm"``, ``"in"``) or
            metres per file unit.

    Raises:
        FileNotFoundError: no such file (nor shipped clip).
        ImportError: pybvh is missing (``pip install 'rsis-gym[mocap]'``).
        MocapError: pybvh cannot parse the file (its message and the file named), or the clip
            has no frames or non-finite values.
    """
    scale = _unit_scale(unit)
    path = Path(path)
    if not path.is_file():
        from agents.recording import data_path

        if path.parent != Path(".") and path.parent != Path("agents", "data"):
            raise FileNotFoundError(f"no BVH file at {path}")
        try:
            path = data_path(path.name)
        except FileNotFoundError as err:
            raise FileNotFoundError(f"no BVH file at {path}, nor among the shipped clips ({err})") from None
    pybvh = require("pybvh", "reading motion capture (BVH)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pybvh's up-axis and left/right guesses, which we do not use
            bvh = pybvh.read_bvh_file(path, world_up="+y")
            position = bvh.node_positions()
    except Exception as err:  # pybvh raises ValueError, IndexError, ... for a malformed file
        raise MocapError(f"{path} is not a BVH file pybvh can read (expected HIERARCHY with one ROOT, "
                         f"OFFSET/CHANNELS per joint, MOTION with Frames:, Frame Time: and one line per "
                         f"frame): {type(err).__name__}: {err}") from err
    position = np.asarray(position, dtype=float) * scale
    names = tuple(node.name for node in bvh.nodes)
    index = {node: i for i, node in enumerate(bvh.nodes)}
    parents = tuple(-1 if node.parent is None else index[node.parent] for node in bvh.nodes)
    if position.ndim != 3 or len(position) < 1:
        raise MocapError(f"{path} has no motion frames")
    bad = ~np.isfinite(position).all(axis=2)
    if bad.any():
        f, n = np.argwhere(bad)[0]
        raise MocapError(f"{path}: node {names[n]!r} is not finite (NaN or inf) at frame {f}; "
                         "expected finite offsets and channel values")
    frame_time = float(bvh.frame_time)
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise MocapError(f"{path}: Frame Time must be a positive number of seconds, got {frame_time}")
    return MocapClip(names, parents, position, frame_time, path, scale)


def _find(clip: MocapClip, role: str, side: str, joints: dict | None) -> int:
    key = f"{side.lower()}_{role}"
    if joints and key in joints:
        name = joints[key]
        if name not in clip.names:
            raise MocapError(f"{clip.path.name}: joints[{key!r}] = {name!r} is not a joint of the clip; "
                             f"its joints are {list(clip.names)}")
        return clip.index(name)
    bare = [n.rsplit(":", 1)[-1].lower() for n in clip.names]
    tried = [c.format(side=side) for c in DEFAULT_NAMES[role]]
    for candidate in tried:
        if candidate.lower() in bare:
            return bare.index(candidate.lower())
    raise MocapError(f"{clip.path.name} has no {side.lower()} {role} joint: tried {tried}; its joints are "
                     f"{list(clip.names)}; name it with joints={{{key!r}: NAME}}")


def _is_ancestor(clip: MocapClip, a: int, b: int) -> bool:
    while b >= 0:
        b = clip.parents[b]
        if b == a:
            return True
    return False


def arm_joints(clip: MocapClip, joints: dict | None = None) -> dict[str, int]:
    """Node indices of ``{left,right}_{shoulder,elbow,wrist}`` in ``clip``.

    ``joints`` maps any of those keys to a node name; the others are found by
    :data:`DEFAULT_NAMES`.

    Raises:
        MocapError: a role not found (the message lists the clip's joints), or a chain that is
            not shoulder → elbow → wrist down the hierarchy.
    """
    if joints is not None:
        unknown = sorted(set(joints) - {f"{s}_{r}" for s in ("left", "right") for r in ROLES})
        if unknown:
            raise MocapError(f"unknown joints keys {unknown}; expected left_/right_ + shoulder, elbow, wrist")
    out: dict[str, int] = {}
    for side in ("Left", "Right"):
        idx = [_find(clip, role, side, joints) for role in ROLES]
        for (ra, a), (rb, b) in zip(zip(ROLES, idx), zip(ROLES[1:], idx[1:])):
            if not _is_ancestor(clip, a, b):
                raise MocapError(f"{clip.path.name}: {side.lower()} {rb} {clip.names[b]!r} is not below the "
                                 f"{ra} {clip.names[a]!r} in the hierarchy; expected a shoulder → elbow → wrist chain")
        out |= {f"{side.lower()}_{role}": i for role, i in zip(ROLES, idx)}
    return out


def _body_frames(clip: MocapClip, arm: dict[str, int], up: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations whose rows are (f, l, u) per frame (module doc, step 1)."""
    p = clip.position
    line = p[:, arm["left_shoulder"]] - p[:, arm["right_shoulder"]]
    width = np.linalg.norm(line, axis=1)
    if (width < 1e-6).any():
        k = int(np.argmax(width < 1e-6))
        raise MocapError(f"{clip.path.name}: the left and right shoulders coincide at frame {k}; expected "
                         "two shoulder joints apart")
    tilt = np.arcsin(np.clip(np.abs(line @ up) / width, 0.0, 1.0))
    if (tilt > MAX_SHOULDER_TILT).any():
        k = int(np.argmax(tilt > MAX_SHOULDER_TILT))
        raise MocapError(f"{clip.path.name}: the shoulder line is {math.degrees(tilt[k]):.0f}° from horizontal at "
                         f"frame {k} with up axis {_axis_name(up)}; expected a roughly level line (is the file "
                         "another axis up? pass up=)")
    mid = 0.5 * (p[:, arm["left_shoulder"]] + p[:, arm["right_shoulder"]])
    height = (mid - p[:, 0]) @ up
    if height[0] <= 0:
        raise MocapError(f"{clip.path.name}: the shoulders are not above the root joint {clip.names[0]!r} along "
                         f"the up axis {_axis_name(up)} (by {height[0]:.3f} m); is another axis up? pass up=")
    lat = line - (line @ up)[:, None] * up
    lat /= np.linalg.norm(lat, axis=1, keepdims=True)
    forward = np.cross(lat, up)
    return np.stack([forward, lat, np.broadcast_to(up, lat.shape)], axis=1)


def _axis_name(v: np.ndarray) -> str:
    i = int(np.argmax(np.abs(v)))
    return ("+" if v[i] > 0 else "-") + "xyz"[i]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def retarget(clip: MocapClip, body: BodyModel, spec, *, up: str = "+y", joints: dict | None = None,
             sides: str = "names", method: str = "segments", time_scale: float | str = 1.0,
             max_deviation: float = 0.02, generated: bool = False,
             seed: int | None = None) -> Recording:
    """The clip's hands on ``body``, as a recording for the env of ``spec`` (module doc).

    Args:
        clip: from :func:`load_bvh`.
        body: ``env.unwrapped.core.world.body`` of an env made with ``human_model="body"``.
        spec: that env's ``HumanSpec`` (``env.unwrapped.core.human_spec``): task, bounds, control period.
        up: the clip's up axis (``"+y"`` for most BVH, ``"+z"`` for Z-up exports).
        joints: clip joint names by role (``{"left_wrist": "LeftHand", ...}``, :func:`arm_joints`).
        sides: ``"names"`` (clip's left arm → ``left_hand``, a mirror image) or ``"anatomical"``.
        method: ``"segments"`` (segment directions, our lengths) or ``"scale"`` (wrist scaled by
            the arm-length ratio).
        time_scale: playback speed (> 1 faster), or ``"auto"``: 1, or slower where needed to keep
            the speed within :data:`AUTO_SPEED_MARGIN` of the env's bound.
        max_deviation: largest allowed gap [m] between the realised hands and the clipped targets.
        generated: the clip is synthetic (metadata ``generated``).
        seed: metadata ``seed`` (the env seed the clip fits, if any).

    Returns:
        A :class:`~agents.recording.Recording` (source ``"mocap:<file>"``, notes saying what was
        retargeted) with the clipped targets as ``extras["mocap_target"]``.

    Raises:
        MocapError: see :func:`arm_joints` and the module doc; an arm of implausible length for
            the unit; a clip faster than the env allows at this ``time_scale``; hands that cannot
            follow within ``max_deviation``; the env has no body or not two hands.
    """
    if spec.n_hands != 2 or spec.planar:
        raise MocapError(f"retargeting needs an env with two hands in 3-D (human_model='body'), got task "
                         f"{spec.task!r} with {spec.n_hands} hands{' (planar)' if spec.planar else ''}")
    if sides not in ("names", "anatomical"):
        raise MocapError(f"sides must be 'names' or 'anatomical', got {sides!r}")
    if method not in ("segments", "scale"):
        raise MocapError(f"method must be 'segments' or 'scale', got {method!r}")
    if not (time_scale == "auto" or (isinstance(time_scale, (int, float)) and not isinstance(time_scale, bool)
                                     and math.isfinite(time_scale) and time_scale > 0)):
        raise MocapError(f"time_scale must be a positive number or 'auto', got {time_scale!r}")
    if clip.n_frames < 2:
        raise MocapError(f"{clip.path.name} has {clip.n_frames} frame; expected at least 2 to make a motion")
    u = _axis(up, "up")
    arm = arm_joints(clip, joints)
    p = clip.position
    upper = np.linalg.norm(p[:, arm["left_elbow"]] - p[:, arm["left_shoulder"]], axis=1)
    fore = np.linalg.norm(p[:, arm["left_wrist"]] - p[:, arm["left_elbow"]], axis=1)
    length = float(np.median(upper + fore))
    lo, hi = ARM_LENGTH_RANGE
    if not lo <= length <= hi:
        raise MocapError(f"{clip.path.name}: the arm (shoulder → elbow → wrist) is {length:.4g} m long read with "
                         f"{clip.unit:g} m per unit; a person's is {lo}–{hi} m: pass the file's unit= "
                         f"(one of {sorted(UNITS)} or metres per unit)")
    frames = _body_frames(clip, arm, u)  # (F, 3, 3), rows f, l, u
    sign = 1.0 if sides == "names" else -1.0
    to_world = np.array([[-1.0, 0.0, 0.0], [0.0, sign, 0.0], [0.0, 0.0, 1.0]])  # columns: images of f, l, u
    ik = body.ik
    source_side = ("left", "right") if sides == "names" else ("right", "left")
    ratio = (ik.upper + ik.lower) / length
    raw = np.zeros((clip.n_frames, 2, 3))
    for hand, side in enumerate(source_side):
        s, e, w = (p[:, arm[f"{side}_{r}"]] for r in ROLES)

        def world(v):
            return np.einsum("ij,fjk,fk->fi", to_world, frames, v)

        if method == "segments":
            rel = ik.upper * _unit(world(e - s)) + ik.lower * _unit(world(w - e))
        else:
            rel = ratio * world(w - s)
        raw[:, hand] = ik.shoulder[hand] + rel
    # Clip to the arm's reach and the workspace box (the dynamics keep the rest: the keep-out cylinder).
    low, high = np.asarray(spec.bounds.workspace_low), np.asarray(spec.bounds.workspace_high)
    target = np.empty_like(raw)
    for hand in range(2):
        target[:, hand] = [ik.project(hand, row) for row in raw[:, hand].tolist()]
    target = np.clip(target, low, high)
    clipped = float(np.mean(np.linalg.norm(target - raw, axis=2).max(axis=1) > 1e-6))
    dt = float(spec.control_dt)
    vmax = spec.bounds.max_speed

    def resample(scale: float) -> tuple[np.ndarray, np.ndarray]:
        t_clip = np.arange(clip.n_frames) * clip.frame_time
        n = int(math.floor(clip.duration / (dt * scale) + 1e-9))
        if n < 1:
            raise MocapError(f"{clip.path.name} lasts {clip.duration:.3f} s, less than one control period "
                             f"({dt} s at time_scale {scale:g})")
        tau = np.arange(n + 1) * dt * scale
        ref = np.stack([[np.interp(tau, t_clip, target[:, h, i]) for i in range(3)] for h in range(2)])
        ref = ref.transpose(2, 0, 1)
        return ref, np.gradient(ref, dt, axis=0)

    ref, vel = resample(1.0)
    peak = float(np.linalg.norm(vel, axis=2).max())  # at time_scale 1; speeds scale with time_scale
    if time_scale == "auto":
        scale = min(1.0, AUTO_SPEED_MARGIN * vmax / peak) if peak > 0 else 1.0
    else:
        scale = float(time_scale)
    if peak * scale > vmax * (1 + 1e-9):
        raise MocapError(f"{clip.path.name}: the retargeted hands reach {peak * scale:.3f} m/s at time_scale "
                         f"{scale:g}, the env's bound is {vmax} m/s: pass time_scale ≤ "
                         f"{vmax / peak:.3g} (or 'auto')")
    if scale != 1.0:
        ref, vel = resample(scale)
    position, velocity = _track(ref, vel, body, spec.bounds, dt)
    gap = np.linalg.norm(position - ref, axis=2).max(axis=1)
    worst = int(np.argmax(gap))
    if gap[worst] > max_deviation:
        raise MocapError(f"{clip.path.name}: the hands fall {gap[worst]:.3f} m behind the clip at {worst * dt:.2f} s "
                         f"(the env's acceleration bound is {spec.bounds.max_acceleration} m/s²; max_deviation "
                         f"{max_deviation} m): slow it down with time_scale < {scale:g}")
    names = ", ".join(clip.names[arm[f"{s}_{r}"]] for s in source_side for r in ROLES)
    notes = (f"retargeted from {clip.path.name} ({clip.n_frames} frames at {clip.frame_time:.6g} s, unit "
             f"{clip.unit:g} m, up {up}) by agents.mocap.retarget: joints {names} → left_hand, right_hand "
             f"(sides={sides}, method={method}); clip arm {length:.3f} m → ours {ik.upper + ik.lower:.3f} m; "
             f"time_scale {scale:.4g}; {100 * clipped:.1f}% of frames clipped to the arm's reach or workspace; "
             f"largest tracking gap {1000 * gap[worst]:.2f} mm")
    meta = RecordingMetadata(task=spec.task, control_dt=dt, n_hands=2, hand_names=tuple(HAND_NAMES),
                             bounds=bounds_metadata(spec.bounds), seed=seed, source=f"mocap:{clip.path.name}",
                             generated=bool(generated), notes=notes)
    return Recording(position, velocity, meta, {"mocap_target": ref})


def _track(ref: np.ndarray, vel: np.ndarray, body: BodyModel, bounds, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The world's hand dynamics following ``ref``, ``vel`` from rest at ``ref[0]``.

    Each step's constant acceleration a minimises ‖p₁ − p_ref‖² / t_s² + w ‖v₁ − v_ref‖² over the
    next sample (p₁ = p + v t_s + a t_s² / 2, v₁ = v + a t_s), w = :data:`TRACK_VELOCITY_WEIGHT`:
    a = (e_p / 2 + w t_s e_v) / (t_s² (1/4 + w)). On the unclipped double integrator a position
    error is gone after one step and a velocity error shrinks by 1 − (1/2 + w) / (1/4 + w) per
    step (−2/3 at w = 0.05; w = 0 would leave it ringing, larger w trades position for velocity
    accuracy: 0.6 mm vs 6 mm on a recorded reach at w = 0.05 vs 0.25). The hand model then clips
    a to the bounds.
    """
    hands = HandDynamics(bounds, 2, reach=body.ik)
    hands.reset(ref[0])  # at rest, as the world's hands start
    pos, out_v = [hands.position.copy()], [hands.velocity.copy()]
    for k in range(len(ref) - 1):
        e_p = ref[k + 1] - hands.position - hands.velocity * dt
        e_v = vel[k + 1] - hands.velocity
        acc = (0.5 * e_p + TRACK_VELOCITY_WEIGHT * dt * e_v) / (dt * dt * (0.25 + TRACK_VELOCITY_WEIGHT))
        hands.step(acc, dt)
        pos.append(hands.position.copy())
        out_v.append(hands.velocity.copy())
    return np.array(pos), np.array(out_v)


# --- export ---------------------------------------------------------------------------------------
def body_skeletons(body: BodyModel, hands: np.ndarray) -> np.ndarray:
    """Joint positions ``(F, len(JOINTS), 3)`` of ``body`` for hand positions ``(F, 2, 3)`` (in the allowed set)."""
    hands = np.asarray(hands, dtype=float)
    zero = np.zeros((2, 3))
    return np.array([body.skeleton(h, zero)[0] for h in hands])


def _shortest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations taking unit ``a`` ``(3,)`` to unit ``b`` ``(F, 3)`` by the smallest angle.

    Rodrigues: R = I + [v]× + [v]×² / (1 + c), v = a × b, c = a · b; at b = −a a half-turn about
    an axis ⊥ a.
    """
    v = np.cross(a, b)
    c = b @ a
    k = np.zeros((len(b), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k -= k.transpose(0, 2, 1)
    r = np.eye(3) + k + (k @ k) / np.maximum(1.0 + c, 1e-12)[:, None, None]
    flip = c < -1.0 + 1e-9
    if flip.any():
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 0.0, 1.0])
        axis /= np.linalg.norm(axis)
        r[flip] = 2.0 * np.outer(axis, axis) - np.eye(3)
    return r


def save_bvh(path: str | Path, skeleton: np.ndarray, body: BodyModel, frame_time: float) -> Path:
    """Write a motion of ``body`` as a BVH file (module doc: centimetres, Y up, facing +Z).

    Args:
        path: output file (``.bvh``; parent directories are created).
        skeleton: ``(F, len(JOINTS), 3)`` joint positions [m] (:func:`body_skeletons`, or
            ``world.skeleton`` per step); the torso joints must be the body's fixed ones.
        body: the :class:`~rsis_gym.human_body.BodyModel` they belong to (offsets, segment lengths).
        frame_time: seconds between frames (the env's control period).

    Raises:
        MocapError: a skeleton of the wrong shape, non-finite, or whose arm segments are not the
            body's lengths (1 mm tolerance), or a bad ``frame_time``.
    """
    pybvh = require("pybvh", "writing motion capture (BVH)")
    from pybvh.bvhnode import BvhEndSite, BvhJoint, BvhRoot
    from pybvh.rotations import rotmat_to_euler

    sk = np.asarray(skeleton, dtype=float)
    if sk.ndim != 3 or sk.shape[1:] != (len(JOINTS), 3) or len(sk) < 1:
        raise MocapError(f"skeleton must have shape (F ≥ 1, {len(JOINTS)}, 3) (rsis_gym.human_body.JOINTS), "
                         f"got {sk.shape}")
    if not np.isfinite(sk).all():
        raise MocapError("skeleton contains NaN or inf")
    if not (isinstance(frame_time, (int, float)) and math.isfinite(frame_time) and frame_time > 0):
        raise MocapError(f"frame_time must be a positive number of seconds, got {frame_time!r}")
    ik = body.ik
    for side in ("left", "right"):
        for a, b, length in ((f"{side}_shoulder", f"{side}_elbow", ik.upper),
                             (f"{side}_elbow", f"{side}_wrist", body.forearm)):
            err = np.abs(np.linalg.norm(sk[:, _J[b]] - sk[:, _J[a]], axis=1) - length).max()
            if err > 1e-3:
                raise MocapError(f"skeleton segment {a} → {b} differs from the body's {length:.4f} m by {err:.4f} m; "
                                 "expected joint positions of this body (BodyModel.skeleton)")
    cm = sk @ _EXPORT.T * 100.0  # (F, J, 3) in the BVH axes [cm]
    fixed = body.fixed @ _EXPORT.T * 100.0
    down = np.array([0.0, -1.0, 0.0])
    hand_past_wrist = (ik.lower - body.forearm) * 100.0

    def xyz():
        return ["Z", "X", "Y"]

    root = BvhRoot("Hips", [0.0, 0.0, 0.0], ["X", "Y", "Z"], xyz(), [], None)
    nodes: list = [root]
    angles: list[np.ndarray] = []  # per joint (F, 3) radians, in node order
    zero = np.zeros((len(sk), 3))
    angles.append(zero)

    def joint(name, offset, parent, rotation=None):
        node = BvhJoint(name, offset, xyz(), [], parent)
        parent.children = parent.children + [node]
        nodes.append(node)
        angles.append(zero if rotation is None else rotmat_to_euler(rotation, EXPORT_ORDER))
        return node

    def end(offset, parent):
        node = BvhEndSite(f"EndSite{parent.name}", offset, parent)
        parent.children = parent.children + [node]
        nodes.append(node)

    spine = joint("Spine", fixed[_J["spine_mid"]] - fixed[_J["spine_base"]], root)
    neck = joint("Neck", fixed[_J["neck"]] - fixed[_J["spine_mid"]], spine)
    head = joint("Head", fixed[_J["head"]] - fixed[_J["neck"]], neck)
    end([0.0, body.part_radius["head"] * 100.0, 0.0], head)
    for side, name in (("left", "Left"), ("right", "Right")):
        clavicle = joint(f"{name}Shoulder", [0.0, 0.0, 0.0], neck)
        u1 = _unit(cm[:, _J[f"{side}_elbow"]] - cm[:, _J[f"{side}_shoulder"]])
        u2 = _unit(cm[:, _J[f"{side}_wrist"]] - cm[:, _J[f"{side}_elbow"]])
        r1 = _shortest_rotation(down, u1)
        r2 = _shortest_rotation(down, np.einsum("fji,fj->fi", r1, u2))  # R1ᵀ u2: the forearm in the arm's frame
        shoulder = joint(f"{name}Arm", fixed[_J[f"{side}_shoulder"]] - fixed[_J["neck"]], clavicle, r1)
        elbow = joint(f"{name}ForeArm", [0.0, -ik.upper * 100.0, 0.0], shoulder, r2)
        wrist = joint(f"{name}Hand", [0.0, -body.forearm * 100.0, 0.0], elbow)
        end([0.0, -hand_past_wrist, 0.0], wrist)
    root_pos = cm[:, _J["spine_base"]]
    bvh = pybvh.Bvh(nodes=nodes, root_pos=root_pos, joint_angles=np.stack(angles, axis=1),
                    frame_time=float(frame_time), world_up="+y")
    path = Path(path)
    if path.suffix != ".bvh":
        path = path.with_name(path.name + ".bvh")
    path.parent.mkdir(parents=True, exist_ok=True)
    pybvh.write_bvh_file(bvh, path)
    return path


def env_body(env) -> tuple[BodyModel, object]:
    """``(body, spec)`` of an rsis env made with ``human_model="body"`` (the arguments :func:`retarget` needs).

    Raises:
        MocapError: the env has no articulated body.
    """
    core = env.unwrapped.core
    body = getattr(core.world, "body", None)
    if body is None:
        raise MocapError(f"the env runs task {core.human_spec.task!r} without a body; make it with "
                         "human_model='body' to retarget motion capture onto it")
    return body, core.human_spec
