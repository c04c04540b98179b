"""The articulated human of ``human_model="body"``: arm inverse kinematics, skeleton and its parts.

The hands stay the human agent's controlled points (:class:`rsis_gym.human.HandDynamics`); the
arms follow them. Geometry (shoulders, segment lengths, radii) is read from the compiled scene, so
``assets/human_body.xml`` (dimensions and anthropometric source there) is its single source.

**Arm IK.** With the shoulder s fixed, upper arm L₁ (shoulder → elbow) and L₂ (elbow → hand
centre, the wrist straight), a hand at h = s + r u (‖u‖ = 1) puts the elbow at

    e = s + L₁ (cos β u + sin β w),   cos β = (L₁² + r² − L₂²) / (2 L₁ r),

β the angle between upper arm and shoulder–hand line (law of cosines) and w ⊥ u the *swivel*
direction: the direction a person's elbow points for a forward-down reach b (down and outward,
w₀ ⊥ b), carried to u by the smallest rotation taking b to u,

    w = w₀ − (u·w₀) / (1 + b·u) · (b + u)     (Rodrigues, w₀ ⊥ b),

which is a smooth unit tangent field everywhere except u = −b (a hand straight behind and above
the shoulder, which no person's shoulder reaches). Joint limits: elbow flexion in
[:data:`FLEXION_MIN`, :data:`FLEXION_MAX`] (r² = L₁² + L₂² + 2 L₁ L₂ cos flexion, so r in
[r_min, r_max]), and u within :data:`FRONT_CONE` (60°) of the facing direction f = −x (−b is
149° from f; the set lies inside the workspace box). A hand outside that set is
clipped onto it (:meth:`ArmIK.project`, used by ``HandDynamics`` as the workspace box is), so
the hand's state follows the clipped position.

**Speed and acceleration of the parts.** The elbow is a smooth function e(h) of the hand on the
allowed set, so ‖ė‖ ≤ ‖J‖ ‖ḣ‖ and ‖ë‖ ≤ ‖J‖ ‖ḧ‖ + ‖D²e‖ ‖ḣ‖² with J = ∂e/∂h. The bounds
sup ‖J‖ and sup ‖D²e‖ (the latter as √Σₖ‖∂²eₖ/∂h²‖₂², which bounds ‖D²e[v, v]‖ for unit v)
are **numerical**: central differences on a grid over the whole allowed set (every allowed
direction, r from r_min to r_max), times :data:`BOUND_MARGIN` (:func:`arm_motion_bounds`); not a
proof. The wrist (1 − λ) e + λ h, λ = L_f / L₂, and every point (1 − t) a + t b of a limb move
with the same affine combination of their joints' velocities.

**What the shield is told: a speed profile.** A hand obeys ‖ḣ(t)‖ ≤ min(‖ḣ(0)‖ + a t, v)
(a, v the hand bounds). Every joint j of its arm obeys ‖q̇ⱼ‖ ≤ kⱼ ‖ḣ‖ with the gain
kⱼ = sup ‖J‖ for the elbow, (1 − λ) sup ‖J‖ + λ for the wrist, 1 for the hand and 0 for the
fixed joints (:meth:`BodyModel.joint_gains`), hence ‖q̇ⱼ(t)‖ ≤ min(kⱼ ‖ḣ(0)‖ + kⱼ a t, kⱼ v) for
all t ≥ 0, and its distance travelled is at most kⱼ times the hand's. That is the profile the
shield needs (its rows' worst approach over a period and the certified stop's reachable balls
use only it), with the *current speed bound* kⱼ ‖ḣ(0)‖ (``HumanEstimate.speed_bound``) in place
of the part's own speed; kⱼ a is the profile's growth rate, not a bound on ‖q̈ⱼ‖, which the
curvature term ‖D²e‖ ‖ḣ‖² can exceed (50 m/s² at the elbow: as an acceleration bound it would
let the elbow reach 2.5 m/s within one 50 ms period from rest and hold the arm 0.65 m away). A
point (1 − t) a + t b of a limb has the combined gain (1 − t) k_a + t k_b
(:meth:`BodyModel.entry_bounds`).

**Skeleton → parts.** The robot sees a Kinect-like skeleton (:data:`JOINTS`) and turns it into
spheres (:meth:`BodyModel.parts`): the hands and the head as themselves, every limb capsule
(radius r between two joints) as a covering chain of n + 1 spheres at spacing s = ℓ / n, each of
radius R = √(r² + (s/2)²). Covering proof: a point p of the capsule has a closest axis point c
with ‖p − c‖ ≤ r. If c is an end point, p is within r ≤ R of that end's sphere. Otherwise p − c
is perpendicular to the axis and c lies within s/2 along the axis of the nearest centre q, so
‖p − q‖² = ‖p − c‖² + ‖c − q‖² ≤ r² + (s/2)² = R². So a robot that keeps clear of the spheres
keeps clear of the capsule.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from rsis_gym.state import HumanBounds

#: MJCF of the body (torso, arms), attached with the prefix ``human/`` to a scene with the hands.
BODY_XML = "human_body.xml"
#: Elbow flexion range [rad] of the IK, inside the anatomical 0°–145° (AAOS). The ends are chosen
#: for the bounds the shield needs (``arm_motion_bounds``): towards a straight elbow ‖J‖ ∝ 1/sin β
#: and ‖D²e‖ ∝ 1/sin³ β, and a folded arm puts the hand near the shoulder, where the swivel field
#: turns fast. With 45°–120° and the front cone below, sup ‖J‖ = 1.57 and sup ‖D²e‖ = 15.9 /m
#: (2.5 m/s, 50 m/s² for the default hand bounds; 30°–145° and any direction but a 30° cone
#: around −b gave 4.0 and 62 /m, i.e. 6.5 m/s and 184 m/s²). Reach 0.33–0.60 m from the shoulder
#: (0.20–0.63 m before).
FLEXION_MIN, FLEXION_MAX = math.radians(45.0), math.radians(120.0)
#: Largest angle [rad] between a hand's shoulder direction u and the facing direction
#: :data:`FACING`. 60° keeps the swivel field's singular direction −b far away (149°) and the
#: reach inside the default workspace box; 90° (the frontal half-space) gave sup ‖J‖ = 2.2.
FRONT_CONE = math.radians(60.0)
#: The direction the person faces (towards the robot).
FACING = np.array([-1.0, 0.0, 0.0])
#: Safety factor on the numerical bounds of the elbow's Jacobian and second derivative.
BOUND_MARGIN = 1.1
#: Forward-down reach direction b (the person faces −x) and the elbow's direction for it.
REACH = np.array([-1.0, 0.0, -0.6]) / math.sqrt(1.36)
#: Down-and-outward elbow hint (outward = +y for the left arm, mirrored for the right).
ELBOW_HINT = np.array([0.0, 0.5, -1.0])

#: Skeleton joints (Kinect-like), the hands first as in the hands-only estimate.
JOINTS = ("left_hand", "right_hand", "head", "neck", "spine_base", "spine_mid", "left_shoulder",
          "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
_J = {name: i for i, name in enumerate(JOINTS)}
#: Limb capsules as (geom name, joint a, joint b): MuJoCo geom ``human/<name>`` between the joints.
LIMBS = (("torso", "spine_base", "spine_mid"), ("shoulders", "left_shoulder", "right_shoulder"),
         ("neck", "neck", "head"), ("left_upper_arm", "left_shoulder", "left_elbow"),
         ("right_upper_arm", "right_shoulder", "right_elbow"), ("left_forearm", "left_elbow", "left_wrist"),
         ("right_forearm", "right_elbow", "right_wrist"))
#: Sphere parts as (geom name, joint).
SPHERES = (("left_hand", "left_hand"), ("right_hand", "right_hand"), ("head", "head"))
#: Limb chain spacing as a multiple of the limb's radius: s = 2 r gives R = √2 r.
CHAIN_SPACING = 2.0
_ARMS = ("left", "right")
_FACING = FACING.tolist()


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass(frozen=True)
class ArmIK:
    """Inverse kinematics of both arms (module doc), arrays with a leading arm axis of 2.

    Attributes:
        shoulder: ``(2, 3)`` shoulder centres [m] (left, right).
        upper, lower: L₁ (shoulder → elbow) and L₂ (elbow → hand centre) [m].
        forward: ``(2, 3)`` unit reach direction b of each arm.
        hint: ``(2, 3)`` unit elbow direction w₀ ⊥ b for that reach.
        r_min, r_max: shoulder–hand distance range from the flexion limits [m].
    """

    shoulder: np.ndarray
    upper: float
    lower: float
    forward: np.ndarray
    hint: np.ndarray
    r_min: float
    r_max: float

    def __post_init__(self):
        # Plain-Python copies for project(), which HandDynamics calls per hand and step.
        object.__setattr__(self, "_plain", (self.shoulder.tolist(), self.forward.tolist(), self.hint.tolist()))

    @classmethod
    def build(cls, shoulder: np.ndarray, upper: float, lower: float) -> ArmIK:
        """The IK of arms with these shoulders and segment lengths, and the module's limits."""
        shoulder = np.asarray(shoulder, dtype=float).reshape(2, 3)
        if not (upper > 0 and lower > 0):
            raise ValueError(f"arm segment lengths must be positive, got upper={upper}, lower={lower}")
        forward = np.tile(REACH, (2, 1))
        mirror = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 1.0]])
        hint = ELBOW_HINT * mirror
        hint = _unit(hint - (hint * forward).sum(axis=1, keepdims=True) * forward)

        def reach(flexion: float) -> float:
            return math.sqrt(upper**2 + lower**2 + 2.0 * upper * lower * math.cos(flexion))

        return cls(shoulder, float(upper), float(lower), forward, hint, reach(FLEXION_MAX), reach(FLEXION_MIN))

    def project(self, arm: int, p: list) -> list:
        """The allowed hand position closest along the shoulder ray to ``p`` (3 floats, plain Python).

        A direction more than :data:`FRONT_CONE` from :data:`FACING` is turned onto the cone's
        boundary, the distance to the shoulder clipped to [r_min, r_max].
        """
        shoulder, forward, hint = self._plain  # type: ignore[attr-defined]
        s, b = shoulder[arm], forward[arm]
        d = [p[0] - s[0], p[1] - s[1], p[2] - s[2]]
        r = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if r < 1e-9:
            u = b
        else:
            u = [d[0] / r, d[1] / r, d[2] / r]
        f = _FACING
        front = u[0] * f[0] + u[1] * f[1] + u[2] * f[2]  # cos of the angle to the facing direction
        cone = math.cos(FRONT_CONE)
        if front < cone:
            side = [u[i] - front * f[i] for i in range(3)]  # u's part ⊥ f
            norm = math.sqrt(side[0] ** 2 + side[1] ** 2 + side[2] ** 2)
            if norm < 1e-9:  # straight behind: towards the reach direction's side part
                side = [b[i] - (b[0] * f[0] + b[1] * f[1] + b[2] * f[2]) * f[i] for i in range(3)]
                norm = math.sqrt(side[0] ** 2 + side[1] ** 2 + side[2] ** 2)
            sin = math.sin(FRONT_CONE)
            u = [cone * f[i] + sin * side[i] / norm for i in range(3)]
        r = min(max(r, self.r_min), self.r_max)
        return [s[0] + r * u[0], s[1] + r * u[1], s[2] + r * u[2]]

    def elbows(self, hands: np.ndarray) -> np.ndarray:
        """Elbow centres ``(..., 2, 3)`` of hands ``(..., 2, 3)`` already in the allowed set."""
        return _elbow(hands, self.shoulder, self.forward, self.hint, self.upper, self.lower, self.r_min,
                      self.r_max)

    def elbow_state(self, hands: np.ndarray, hand_velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Elbow positions and velocities ``(2, 3)``: :meth:`elbows` and its derivative along ``hand_velocity``.

        The world's hot path, so plain Python per arm: the same formula as :meth:`elbows` and its
        directional derivative ė = J v by the chain rule (r held where a hand lies beyond the
        reach, which the hand dynamics prevents).
        """
        shoulder, forward, hint = self._plain  # type: ignore[attr-defined]
        l1, l2 = self.upper, self.lower
        pos, vel = [], []
        for arm, (h, v) in enumerate(zip(hands.tolist(), hand_velocity.tolist())):
            s, b, w0 = shoulder[arm], forward[arm], hint[arm]
            d = [h[0] - s[0], h[1] - s[1], h[2] - s[2]]
            r = max(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 1e-12)
            u = [d[0] / r, d[1] / r, d[2] / r]
            dr = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
            du = [(v[i] - dr * u[i]) / r for i in range(3)]  # (I − u uᵀ) v / r
            if not self.r_min <= r <= self.r_max:
                r, dr = min(max(r, self.r_min), self.r_max), 0.0
            cos_b = (l1 * l1 + r * r - l2 * l2) / (2.0 * l1 * r)
            sin_b = math.sqrt(max(1.0 - cos_b * cos_b, 0.0))
            d_cos = (1.0 - (l1 * l1 - l2 * l2) / (r * r)) / (2.0 * l1) * dr
            d_sin = -cos_b * d_cos / max(sin_b, 1e-12)
            c = max(1.0 + u[0] * b[0] + u[1] * b[1] + u[2] * b[2], 1e-12)
            uw = u[0] * w0[0] + u[1] * w0[1] + u[2] * w0[2]
            k = uw / c
            dk = ((du[0] * w0[0] + du[1] * w0[1] + du[2] * w0[2])
                  - k * (du[0] * b[0] + du[1] * b[1] + du[2] * b[2])) / c
            w = [w0[i] - k * (b[i] + u[i]) for i in range(3)]
            pos.append([s[i] + l1 * (cos_b * u[i] + sin_b * w[i]) for i in range(3)])
            vel.append([l1 * (d_cos * u[i] + cos_b * du[i] + d_sin * w[i] - sin_b * (dk * (b[i] + u[i]) + k * du[i]))
                        for i in range(3)])
        return np.array(pos), np.array(vel)


def _elbow(h, s, b, w0, upper, lower, r_min, r_max):
    """e(h) of the module doc, broadcast over leading axes; r clipped to [r_min, r_max]."""
    d = h - s
    r = np.sqrt((d * d).sum(axis=-1, keepdims=True))
    u = d / np.maximum(r, 1e-12)
    r = np.minimum(np.maximum(r, r_min), r_max)
    cos_b = (upper * upper + r * r - lower * lower) / (2.0 * upper * r)
    sin_b = np.sqrt(np.maximum(1.0 - cos_b * cos_b, 0.0))
    k = (u * w0).sum(axis=-1, keepdims=True) / np.maximum(1.0 + (u * b).sum(axis=-1, keepdims=True), 1e-12)
    w = w0 - k * (b + u)
    return s + upper * (cos_b * u + sin_b * w)


@functools.lru_cache(maxsize=16)
def arm_motion_bounds(shoulder: tuple, upper: float, lower: float, low: tuple[float, float, float],
                      high: tuple[float, float, float], samples: int = 1500, radii: int = 16) -> tuple[float, float]:
    """(sup ‖J‖, sup ‖D²e‖) of the elbows over the hands' allowed set, × :data:`BOUND_MARGIN`.

    Numerical (module doc): central differences at ``samples`` directions (a Fibonacci sphere,
    the directions outside :data:`FRONT_CONE` removed) × ``radii`` distances from each shoulder (``((x, y, z), (x, y,
    z))``, left and right), the points outside the workspace box ``low``–``high`` dropped (the
    hands never are there).
    """
    ik = ArmIK.build(np.array(shoulder), upper, lower)
    k = np.arange(samples) + 0.5
    z = 1.0 - 2.0 * k / samples
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    sphere = np.stack([np.sqrt(1.0 - z * z) * np.cos(phi), np.sqrt(1.0 - z * z) * np.sin(phi), z], axis=1)
    # Interior radii only: the clip at r_min / r_max would break the central differences.
    span = ik.r_max - ik.r_min
    r = np.linspace(ik.r_min + 1e-3 * span, ik.r_max - 1e-3 * span, radii)
    j_sup = h_sup = 0.0
    eye = np.eye(3)
    for arm in range(2):
        s, b, w0 = ik.shoulder[arm], ik.forward[arm], ik.hint[arm]
        u = sphere[sphere @ FACING >= math.cos(FRONT_CONE)]
        h = s + (r[:, None, None] * u[None, :, :]).reshape(-1, 3)
        h = h[np.all((h >= low) & (h <= high), axis=1)]
        if not len(h):
            continue

        def e(x, s=s, b=b, w0=w0):
            return _elbow(x, s, b, w0, ik.upper, ik.lower, 0.0, np.inf)

        eps = 1e-5
        jac = np.stack([(e(h + eps * eye[i]) - e(h - eps * eye[i])) / (2 * eps) for i in range(3)], axis=-1)
        j_sup = max(j_sup, float(np.linalg.norm(jac, ord=2, axis=(1, 2)).max()))
        eps = 1e-4
        hess = np.zeros((len(h), 3, 3, 3))  # [point, component, i, j]
        for i in range(3):
            for j in range(i, 3):
                di, dj = eps * eye[i], eps * eye[j]
                v = (e(h + di + dj) - e(h + di - dj) - e(h - di + dj) + e(h - di - dj)) / (4 * eps * eps)
                hess[:, :, i, j] = hess[:, :, j, i] = v
        per_component = np.abs(np.linalg.eigvalsh(hess)).max(axis=-1)  # ‖∂²e_k/∂h²‖₂
        h_sup = max(h_sup, float(np.sqrt((per_component**2).sum(axis=1)).max()))
    return BOUND_MARGIN * j_sup, BOUND_MARGIN * h_sup


@dataclass(frozen=True)
class BodyModel:
    """The body read from a compiled scene: the arms' IK, the fixed joints and the part radii.

    Attributes:
        ik: the arms' inverse kinematics.
        forearm: L_f, elbow → wrist [m] (the forearm capsule's length).
        fixed: ``(len(JOINTS), 3)`` positions of the fixed joints [m] (arm entries unused).
        part_radius: geom radius [m] of every limb and sphere part by geom name.
        chains: per limb of :data:`LIMBS`, the number of spheres of its covering chain.
        names: names of the estimate's entries (hands, head, then every chain's spheres).
        entry_part: the geom name (``human/...``) each entry belongs to.
    """

    ik: ArmIK
    forearm: float
    fixed: np.ndarray
    part_radius: dict
    chains: tuple[int, ...]
    names: tuple[str, ...]
    entry_part: tuple[str, ...]
    _index: dict = field(init=False, repr=False, compare=False)

    @classmethod
    def from_model(cls, m: mujoco.MjModel) -> BodyModel:
        """Read the body of a scene compiled with :data:`BODY_XML` (module doc)."""

        def segment(name: str) -> tuple[np.ndarray, np.ndarray]:
            g = m.geom(f"human/{name}")
            body = m.body(int(g.bodyid[0]))
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, body.quat)
            grot = np.zeros(9)
            mujoco.mju_quat2Mat(grot, g.quat)
            axis = rot.reshape(3, 3) @ grot.reshape(3, 3)[:, 2]
            centre = body.pos + rot.reshape(3, 3) @ g.pos
            half = float(g.size[1])
            return centre - half * axis, centre + half * axis

        radius = {name: float(m.geom(f"human/{name}").size[0]) for name, *_ in LIMBS + SPHERES}
        upper = float(2.0 * m.geom("human/left_upper_arm").size[1])
        forearm = float(2.0 * m.geom("human/left_forearm").size[1])
        lower = float(-m.site("human/left_forearm/hand").pos[2])
        shoulder = np.array([m.body(f"human/{arm}_upper_arm").pos for arm in _ARMS])
        fixed = np.zeros((len(JOINTS), 3))
        fixed[_J["spine_base"]], fixed[_J["spine_mid"]] = sorted(segment("torso"), key=lambda p: p[2])
        fixed[_J["neck"]], fixed[_J["head"]] = sorted(segment("neck"), key=lambda p: p[2])
        fixed[_J["left_shoulder"]], fixed[_J["right_shoulder"]] = shoulder
        length = {name: float(np.linalg.norm(fixed[_J[b]] - fixed[_J[a]])) for name, a, b in LIMBS[:3]}
        for arm in _ARMS:
            length |= {f"{arm}_upper_arm": upper, f"{arm}_forearm": forearm}
        # n + 1 spheres at spacing ≤ CHAIN_SPACING · r on the nominal length.
        chains = tuple(max(1, math.ceil(length[name] / (CHAIN_SPACING * radius[name]) - 1e-9)) + 1
                       for name, *_ in LIMBS)
        names = [f"human/{name}" for name, _ in SPHERES]
        parts = list(names)
        for (name, *_), n in zip(LIMBS, chains):
            names += [f"human/{name}/{i}" for i in range(n)]
            parts += [f"human/{name}"] * n
        return cls(ArmIK.build(shoulder, upper, lower), forearm, fixed, radius, chains, tuple(names), tuple(parts))

    # --- the skeleton --------------------------------------------------------------------------
    def skeleton(self, hands: np.ndarray, hand_velocity: np.ndarray,
                 elbows: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """True joint positions and velocities ``(len(JOINTS), 3)`` for hands ``(2, 3)`` in the allowed set.

        ``elbows``: :meth:`elbow_state` of these hands, if already computed.
        """
        e, de = self.ik.elbow_state(hands, hand_velocity) if elbows is None else elbows
        lam = self.forearm / self.ik.lower
        pos = self.fixed.copy()
        vel = np.zeros_like(pos)
        pos[0:2], vel[0:2] = hands, hand_velocity
        pos[8:10], vel[8:10] = e, de
        pos[10:12] = e + lam * (hands - e)
        vel[10:12] = de + lam * (hand_velocity - de)
        return pos, vel

    def joint_gains(self, bounds: HumanBounds) -> np.ndarray:
        """``(len(JOINTS),)`` gains kⱼ with ‖q̇ⱼ‖ ≤ kⱼ ‖ḣ‖ for the hand ḣ of joint j's arm (module doc)."""
        ik = self.ik
        j_sup, _ = arm_motion_bounds(tuple(map(tuple, ik.shoulder.tolist())), ik.upper, ik.lower,
                                     bounds.workspace_low, bounds.workspace_high)
        gain = np.zeros(len(JOINTS))
        gain[0:2], gain[8:10] = 1.0, j_sup
        lam = self.forearm / self.ik.lower
        gain[10:12] = (1 - lam) * j_sup + lam
        return gain

    def joint_bounds(self, bounds: HumanBounds) -> tuple[np.ndarray, np.ndarray]:
        """Speed bound kⱼ v and profile growth rate kⱼ a ``(len(JOINTS),)`` of every joint under the hand ``bounds``.

        The second is not a bound on the joint's acceleration (module doc: the speed profile).
        """
        gain = self.joint_gains(bounds)
        return gain * bounds.max_speed, gain * bounds.max_acceleration

    def joint_sides(self) -> np.ndarray:
        """``(len(JOINTS),)`` the hand (0 left, 1 right) driving each joint; −1 for the fixed ones."""
        side = np.full(len(JOINTS), -1)
        for arm, name in enumerate(_ARMS):
            for joint in ("hand", "elbow", "wrist"):
                side[_J[f"{name}_{joint}"]] = arm
        return side

    # --- skeleton → parts ------------------------------------------------------------------------
    def __post_init__(self):
        # Index arrays of parts(): entry k lies at a[k] + t[k] (b[k] − a[k]) (spheres: a = b, t = 0).
        a, b, t, limb, radius = [], [], [], [], []
        for name, joint in SPHERES:
            a.append(_J[joint])
            b.append(_J[joint])
            t.append(0.0)
            limb.append(-1)
            radius.append(self.part_radius[name])
        for k, ((name, ja, jb), n) in enumerate(zip(LIMBS, self.chains)):
            a += [_J[ja]] * n
            b += [_J[jb]] * n
            t += np.linspace(0.0, 1.0, n).tolist()
            limb += [k] * n
            radius += [self.part_radius[name]] * n
        limb_a = np.array([_J[ja] for _, ja, _ in LIMBS])
        limb_b = np.array([_J[jb] for _, _, jb in LIMBS])
        weights = np.zeros((len(a), len(JOINTS)))  # entry = weights @ joints
        rows = np.arange(len(a))
        np.add.at(weights, (rows, a), 1.0 - np.array(t))
        np.add.at(weights, (rows, b), np.array(t))
        index = {"a": np.array(a), "b": np.array(b), "weights": weights, "radius": np.array(radius),
                 "is_limb": np.array(limb) >= 0, "limb": np.array(limb)[np.array(limb) >= 0],
                 "limb_a": limb_a, "limb_b": limb_b, "gaps": np.array(self.chains, dtype=float) - 1.0}
        object.__setattr__(self, "_index", index)

    def interpolate(self, position: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres and velocities of the estimate's entries for a skeleton (the first half of :meth:`parts`)."""
        weights = self._index["weights"]
        return weights @ position, weights @ velocity

    def entry_bounds(self, per_joint: np.ndarray) -> np.ndarray:
        """Gains, speed bounds or profile rates ``(n_entries,)`` of the entries' centres from the joints'.

        An entry's centre is the affine combination c = (1 − t) a + t b of two joints (t = 0 for
        the hands and the head), so ċ = (1 − t) ȧ + t ḃ exactly, and ‖ċ‖ ≤ (1 − t) ‖ȧ‖ + t ‖ḃ‖:
        its gain is the same combination of theirs (both joints of a limb belong to one arm, or
        one is fixed). A sphere near the fixed shoulder moves little, one near the elbow nearly
        as fast as the elbow.
        """
        return self._index["weights"] @ np.asarray(per_joint, dtype=float)

    def parts(self, position: np.ndarray, velocity: np.ndarray, per_joint: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The estimate's entries from a skeleton: centres, velocities, radii, per-entry max of ``per_joint``.

        ``per_joint`` ``(len(JOINTS),)`` is any per-joint quantity that a point between two joints
        inherits as the larger of the two (uncertainty, speed bound). A chain's sphere radius
        √(r² + (s/2)²) uses its spacing s on the *given* skeleton (module doc: covering).
        """
        ix = self._index
        a, b = ix["a"], ix["b"]
        centre, vel = self.interpolate(position, velocity)
        gap = position[ix["limb_b"]] - position[ix["limb_a"]]
        half = 0.5 * np.sqrt((gap * gap).sum(axis=1)) / ix["gaps"]  # s/2 of each chain
        radius = ix["radius"].copy()
        r = radius[ix["is_limb"]]
        radius[ix["is_limb"]] = np.sqrt(r * r + half[ix["limb"]] ** 2)
        return centre, vel, radius, np.maximum(per_joint[a], per_joint[b])


#: Maps a direction d to (d_z, −d_y, d_x, 0) (:func:`arm_quaternions`).
_QUAT_MAP = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
_QUAT_W = np.array([1.0, 0.0, 0.0, 0.0])
#: Added before normalising: picks the half-turn about x where the quaternion vanishes.
_QUAT_TIE = np.array([0.0, 1e-12, 0.0, 0.0])


def arm_quaternions(segment: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` turning a body's local −z onto the segment direction (arm bodies' frames).

    ``segment`` ``(..., 3)``: proximal − distal joint, i.e. the direction t of the body's local +z.
    The shortest rotation taking +z to t is ∝ (1 + t_z, −t_y, t_x, 0) ∝ (‖d‖ + d_z, −d_y, d_x, 0).
    It vanishes at t = −z (a segment pointing straight up), where any half-turn about a horizontal
    axis serves: the 1e-12 added to x picks the one about x there and moves no other rotation.
    """
    norm = np.sqrt((segment * segment).sum(axis=-1, keepdims=True))
    q = segment @ _QUAT_MAP + norm * _QUAT_W + _QUAT_TIE
    return q / np.sqrt((q * q).sum(axis=-1, keepdims=True))
