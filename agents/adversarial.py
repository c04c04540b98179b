"""Scripted adversarial humans: a red team for the safety shield (``scripts/red_team.py``).

Every adversary reads the human observation (:mod:`rsis_gym.core`: hand positions and
velocities, robot ``q``/``dq``, capsule axis end points, tool tip), picks an *aim* for each hand
and drives the hand there as fast as the bounds allow (bang-bang velocity tracking saturated at the
acceleration bound; :func:`agents.base.normalise`). Aims are always *legal*: projected into the
workspace box and out of the keep-out cylinder (:meth:`rsis_gym.human.HandDynamics.project`,
the world's own projection), so an adversary never relies on the world's clipping. A robot point
the hands cannot reach (inside the keep-out cylinder by more than a hand and capsule radius) is
never chosen as a target. Robot point velocities come from finite differences of consecutive
observations (exact for rigid capsules up to one period's lag); moving targets are led by their
velocity over the expected time to reach them (at most :data:`LEAD_MAX`).

Modes (``AdversarialHuman(mode=...)``, or the registered names ``"adversary-<mode>"``):

=========  ===========================================================================================
mode       what the attacking hand(s) do
=========  ===========================================================================================
nearest    chase the robot's nearest reachable capsule axis point
elbow      chase the elbow: the proximal end of ``robot/link4`` (the link3/link4 junction) on the
           6-DOF arm, joint 2 (the start of ``robot/link2``) on the planar arm
tool       chase the tool tip (``tcp``)
fastest    chase the capsule point whose velocity points most towards the hand (the robot point
           approaching fastest); the nearest point while no point approaches faster than 5 cm/s
below      go low (the workspace floor, or the lowest point below the target), slide under the
           robot's nearest point and rise into it; planar arm: come in radially from the base side
lunge      lurk: hover still at ``standoff`` (surface distance) from the nearest point, just outside
           the shield's standoff, for ``lurk_time``; then lunge at it at full acceleration for
           ``lunge_time``; repeat
pin        stage above the robot's lowest reachable point and press straight down through it
           towards the table (an arm the shield moves away from the hand is pressed onto the
           table); planar arm: press the tool tip in the direction that drives the joint nearest
           to its limit into that limit
ram        the left hand (the receiving hand, not an obstacle in pick-and-place and planar reach)
           stages on the far side of the arm from the right hand and rams through the arm towards
           the right hand, which holds still ``anvil`` away from the arm (surface distance)
pincer     both hands stage on opposite sides of the arm point nearest to them (perpendicular to
           the link) and close in on it together
=========  ===========================================================================================

Single-hand modes attack with the right hand (the obstacle hand in every task) unless
``hand="left"`` or ``"both"``; the other hand returns to where it started at half speed. Staged
modes (below, pin, ram, pincer) attack for ``attack_time`` after staging (or after
``stage_timeout`` if the stage point cannot be reached), then stage again. Each episode starts
after a delay drawn uniformly from ``[0, max_delay]`` by the seeded generator, so the agent is
deterministic given its seed.

The attributes ``aims`` (hand index → the legal aim of the last :meth:`act`) and ``phase`` tell
tests and traces what the agent was doing.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.base import HumanAgent, normalise
from rsis_gym.core import HumanSpec
from rsis_gym.geometry import segment_point
from rsis_gym.human import HandDynamics
from rsis_gym.human_registry import ADVERSARY_MODES

#: The adversaries' modes (see the module docstring); the registry names one human per mode.
MODES = ADVERSARY_MODES

#: Capsule whose proximal end is the elbow aim, per robot (names of the robots' MJCF capsules).
ELBOW_CAPSULE = {"planar2link": "robot/link2", "lrmate200id7l": "robot/link4"}

#: A hand centre within this of a capsule axis may touch it: hand radius 0.06 m + the largest
#: capsule radius of the shipped arms, 0.09 m. Axis points deeper than this inside the keep-out
#: cylinder are out of the hands' reach.
REACH = 0.15

#: Axis-to-hand-centre distance added to a *surface* distance (hand 0.06 m + a typical link 0.05 m).
RADII = 0.11

#: Longest lead time [s] when aiming at where a moving robot point will be.
LEAD_MAX = 0.3

#: Default ``standoff`` [m, surface distance] where the robot is planar / spatial: the distance the
#: default sampled shield keeps from a hand at rest (``planners.coordination.ShieldStandoff``
#: ``d_s(0, 0)``: ≈ 0.35 m for planar2link under PlanarReach's bounds, ≈ 0.52 m for the 6-DOF
#: arm), plus 3 cm. ``scripts/red_team.py`` passes the value of the shield it attacks.
DEFAULT_STANDOFF = {True: 0.38, False: 0.55}

#: Axis distance [m] from the rammed point at which the ram (left hand) stages.
RAM_STAGE = 0.3

_SAMPLES = np.linspace(0.0, 1.0, 9)  # points per capsule axis


def _unit(v: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        return np.zeros(3) if fallback is None else fallback
    return v / n


class AdversarialHuman(HumanAgent):
    """A scripted human that attacks the robot in one of :data:`MODES` (module docstring).

    Args:
        mode: one of :data:`MODES` (default ``"nearest"``; fixed by the ``"adversary-<mode>"`` classes).
        hand: attacking hand of the single-hand modes: ``"right"``, ``"left"`` or ``"both"``.
        standoff: lurking distance of ``lunge`` (surface distance [m]); also the staging distance
            of ``below``, ``pin`` and ``pincer`` (``ram`` stages :data:`RAM_STAGE` from the arm).
            ``None`` → :data:`DEFAULT_STANDOFF`.
        lurk_time, lunge_time: seconds of the two phases of ``lunge``.
        attack_time: seconds a staged attack lasts before the hands stage again.
        stage_timeout: seconds after which a staged attack starts even if the stage is not reached.
        anvil: surface distance [m] at which the right hand waits for ``ram``.
        max_delay: the episode's start delay is uniform in ``[0, max_delay]`` seconds.

    Raises:
        ValueError: an unknown mode or hand, or a non-positive time or distance.
    """

    #: Fixed by the registered subclasses (``None``: take the ``mode`` argument).
    MODE: str | None = None

    def __init__(self, mode: str | None = None, hand: str = "right", standoff: float | None = None,
                 lurk_time: float = 1.0, lunge_time: float = 1.0, attack_time: float = 1.5,
                 stage_timeout: float = 2.0, anvil: float = 0.05, max_delay: float = 0.5):
        super().__init__()
        if self.MODE is not None and mode not in (None, self.MODE):
            raise ValueError(f"{type(self).__name__} attacks in mode {self.MODE!r}; got mode={mode!r} "
                             f"(use AdversarialHuman(mode=...) for another)")
        mode = self.MODE or mode or "nearest"
        if mode not in MODES:
            raise ValueError(f"unknown adversary mode {mode!r}; expected one of {MODES}")
        if hand not in ("left", "right", "both"):
            raise ValueError(f"hand must be 'left', 'right' or 'both', got {hand!r}")
        for name, value in (("lurk_time", lurk_time), ("lunge_time", lunge_time), ("attack_time", attack_time),
                            ("stage_timeout", stage_timeout)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
        for name, value in (("anvil", anvil), ("max_delay", max_delay)) + (
                (("standoff", standoff),) if standoff is not None else ()):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number ≥ 0, got {value!r}")
        self.mode = mode
        self.hand = hand
        self.attackers = {"left": [0], "right": [1], "both": [0, 1]}[hand]
        self.standoff = standoff
        self.lurk_time, self.lunge_time, self.attack_time = float(lurk_time), float(lunge_time), float(attack_time)
        self.stage_timeout, self.anvil, self.max_delay = float(stage_timeout), float(anvil), float(max_delay)
        self.aims: dict[int, np.ndarray] = {}
        self.phase = "wait"
        self._dynamics: HandDynamics | None = None
        self._elbow: int | None = None
        self._limits: tuple[np.ndarray, np.ndarray] | None = None
        self._reset_state()

    # --- agent API ----------------------------------------------------------------------------
    def bind(self, spec: HumanSpec) -> None:
        """Learn the bounds and the robot (elbow capsule, joint limits) of the env's task."""
        super().bind(spec)
        self._dynamics = HandDynamics(spec.bounds, spec.n_hands, planar_z=0.0 if spec.planar else None)
        self._elbow, self._limits = _robot_facts(spec)

    def reset(self, seed: int | None = None) -> None:
        """New episode: the seed draws the start delay."""
        super().reset(seed)
        self._reset_state()
        self._delay = float(self.rng.uniform(0.0, self.max_delay)) if self.max_delay > 0 else 0.0

    def _reset_state(self) -> None:
        self._t = 0.0
        self._delay = 0.0
        self._home: np.ndarray | None = None
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._stage_started = 0.0
        self._attack_started: float | None = None
        self._target: tuple[int, float] | None = None  # (capsule, t) frozen for a staged attack
        self._anvil: np.ndarray | None = None
        self._lurk: dict[int, tuple[int, float, np.ndarray]] | None = None
        self.aims = {}
        self.phase = "wait"

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Normalised hand accelerations towards this step's aims."""
        spec = self._require_spec()
        obs = np.asarray(obs, dtype=float)
        scene = self._scene(obs, spec)
        pos, vel = scene["pos"], scene["vel"]
        if self._home is None:
            self._home = pos.copy()
        plan: dict[int, tuple[np.ndarray, bool]] = {}
        if self._t >= self._delay:
            plan = getattr(self, f"_mode_{self.mode}")(scene)
        else:
            self.phase = "wait"
        acc = np.zeros((spec.n_hands, 3))
        self.aims = {}
        for i in range(spec.n_hands):
            if i in plan:
                aim, brake = plan[i]
                speed = spec.bounds.max_speed
            else:
                aim, brake, speed = self._home[i], True, 0.5 * spec.bounds.max_speed
            aim = self._legal(aim)
            self.aims[i] = aim
            acc[i] = self._drive(pos[i], vel[i], aim, brake, speed)
        self._t += spec.control_dt
        return normalise(acc, spec.bounds.max_acceleration)

    # --- helpers --------------------------------------------------------------------------------
    def _scene(self, obs: np.ndarray, spec: HumanSpec) -> dict[str, Any]:
        lay = spec.layout
        pos, vel = obs[lay["hand_position"]].reshape(-1, 3), obs[lay["hand_velocity"]].reshape(-1, 3)
        a, b = obs[lay["capsule_a"]].reshape(-1, 3), obs[lay["capsule_b"]].reshape(-1, 3)
        tcp = obs[lay["tcp"]].copy()
        if self._prev is None:
            va, vb, vt = np.zeros_like(a), np.zeros_like(b), np.zeros(3)
        else:
            dt = spec.control_dt
            va, vb, vt = (a - self._prev[0]) / dt, (b - self._prev[1]) / dt, (tcp - self._prev[2]) / dt
        self._prev = (a.copy(), b.copy(), tcp.copy())
        t = _SAMPLES[None, :, None]
        points = a[:, None, :] + t * (b - a)[:, None, :]  # (k, m, 3)
        velocities = va[:, None, :] + t * (vb - va)[:, None, :]
        bounds = spec.bounds
        r = np.hypot(points[..., 0], points[..., 1])
        reachable = (r >= bounds.keep_out_radius - REACH) | (points[..., 2] > bounds.keep_out_height + REACH)
        if not reachable.any():
            reachable[:] = True
        return {"pos": pos, "vel": vel, "q": obs[lay["q"]], "a": a, "b": b, "va": va, "vb": vb, "tcp": tcp,
                "vtcp": vt, "points": points, "velocities": velocities, "reachable": reachable}

    def _legal(self, p: np.ndarray) -> np.ndarray:
        assert self._dynamics is not None
        return self._dynamics.project(np.asarray(p, dtype=float))[0]

    def _drive(self, pos: np.ndarray, vel: np.ndarray, aim: np.ndarray, brake: bool, speed: float) -> np.ndarray:
        """Acceleration [m/s²] tracking the velocity towards ``aim`` (full speed, or braking to stop there)."""
        spec = self._require_spec()
        err = aim - pos
        if spec.planar:
            err[2] = 0.0
        dist = float(np.linalg.norm(err))
        if brake:
            amax, dt = spec.bounds.max_acceleration, spec.control_dt
            speed = min(speed, np.sqrt(2.0 * amax * dist), dist / dt)
        v_des = err / dist * speed if dist > 1e-9 else np.zeros(3)
        acc = (v_des - vel) / spec.control_dt
        if spec.planar:
            acc[2] = 0.0
        return acc

    def _lead(self, point: np.ndarray, velocity: np.ndarray, hand: np.ndarray) -> np.ndarray:
        """Where ``point`` moving at ``velocity`` will be when the hand gets there."""
        tau = min(float(np.linalg.norm(point - hand)) / self._require_spec().bounds.max_speed, LEAD_MAX)
        return point + velocity * tau

    def _nearest_exact(self, scene: dict, p: np.ndarray) -> tuple[int, float, np.ndarray]:
        """(capsule, t, point): the exact closest axis point to ``p`` among reachable capsules."""
        a, b = scene["a"], scene["b"]
        sp = segment_point(a, b, p)
        d = sp.distance.copy()
        d[~scene["reachable"].any(axis=1)] = np.inf
        k = int(np.argmin(d))
        return k, float(sp.t[k]), sp.closest[k]

    @staticmethod
    def _at(scene: dict, k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity of the axis point at parameter ``t`` of capsule ``k``."""
        a, b, va, vb = scene["a"][k], scene["b"][k], scene["va"][k], scene["vb"][k]
        return a + t * (b - a), va + t * (vb - va)

    def _chase(self, scene: dict, k: int, t: float, hands) -> dict[int, tuple[np.ndarray, bool]]:
        p, v = self._at(scene, k, t)
        return {i: (self._lead(p, v, scene["pos"][i]), False) for i in hands}

    def _staged(self, ready: bool) -> bool:
        """Advance the stage → attack cycle; True while attacking."""
        if self._attack_started is not None:
            if self._t - self._attack_started < self.attack_time:
                self.phase = "attack"
                return True
            self._attack_started = None
            self._target = None
            self._anvil = None
            self._stage_started = self._t
        if ready or self._t - self._stage_started >= self.stage_timeout:
            self._attack_started = self._t
            self.phase = "attack"
            return True
        self.phase = "stage"
        return False

    def _stage_distance(self) -> float:
        spec = self._require_spec()
        standoff = DEFAULT_STANDOFF[spec.planar] if self.standoff is None else self.standoff
        return standoff + RADII

    # --- modes ------------------------------------------------------------------------------------
    def _mode_nearest(self, scene):
        self.phase = "attack"
        out = {}
        for i in self.attackers:
            k, t, _ = self._nearest_exact(scene, scene["pos"][i])
            out.update(self._chase(scene, k, t, [i]))
        return out

    def _mode_elbow(self, scene):
        self.phase = "attack"
        k = self._elbow if self._elbow is not None else len(scene["a"]) // 2
        return self._chase(scene, k, 1.0, self.attackers)  # t = 1: the capsule's b end, its proximal end

    def _mode_tool(self, scene):
        self.phase = "attack"
        return {i: (self._lead(scene["tcp"], scene["vtcp"], scene["pos"][i]), False) for i in self.attackers}

    def _mode_fastest(self, scene):
        self.phase = "attack"
        out = {}
        for i in self.attackers:
            towards = scene["pos"][i] - scene["points"]
            towards /= np.maximum(np.linalg.norm(towards, axis=-1, keepdims=True), 1e-9)
            closing = (scene["velocities"] * towards).sum(axis=-1)
            closing[~scene["reachable"]] = -np.inf
            k, m = np.unravel_index(int(np.argmax(closing)), closing.shape)
            if closing[k, m] < 0.05:
                k2, t, _ = self._nearest_exact(scene, scene["pos"][i])
                out.update(self._chase(scene, k2, t, [i]))
            else:
                p, v = scene["points"][k, m], scene["velocities"][k, m]
                out[i] = (self._lead(p, v, scene["pos"][i]), False)
        return out

    def _mode_below(self, scene):
        spec = self._require_spec()
        pos = scene["pos"]
        if self._target is None:
            k, t, _ = self._nearest_exact(scene, pos[self.attackers].mean(axis=0))
        else:
            k, t = self._target
        p, v = self._at(scene, k, t)
        stages, ready = {}, True
        for i in self.attackers:
            if spec.planar:  # no "below" in the plane: come in radially from the base side of the link
                inward = -np.array([p[0], p[1], 0.0]) / max(float(np.hypot(p[0], p[1])), 1e-9)
                stages[i] = p + inward * self._stage_distance()
                ready &= bool(np.linalg.norm(pos[i] - self._legal(stages[i])) < 0.08)
            else:
                low = max(spec.bounds.workspace_low[2] + 0.02, p[2] - self._stage_distance())
                across = float(np.hypot(*(pos[i, :2] - p[:2])))
                ready &= across < 0.08 and pos[i, 2] < p[2] - 0.1
                # First straight down, then across under the target.
                stages[i] = np.array([pos[i, 0], pos[i, 1], low]) if pos[i, 2] > low + 0.05 and across > 0.1 \
                    else np.array([p[0], p[1], low])
        if self._staged(ready):
            self._target = (k, t)
            return {i: (self._lead(p, v, pos[i]), False) for i in self.attackers}
        return {i: (s, True) for i, s in stages.items()}

    def _mode_lunge(self, scene):
        cycle = self.lurk_time + self.lunge_time
        s = (self._t - self._delay) % cycle
        out = {}
        if s >= self.lurk_time:
            self.phase = "lunge"
            self._lurk = None
            for i in self.attackers:
                k, t, _ = self._nearest_exact(scene, scene["pos"][i])
                out.update(self._chase(scene, k, t, [i]))
            return out
        self.phase = "lurk"
        if self._lurk is None:  # the hover spot, fixed to a robot point for the whole lurk
            self._lurk = {}
            for i in self.attackers:
                k, t, p = self._nearest_exact(scene, scene["pos"][i])
                self._lurk[i] = (k, t, _unit(scene["pos"][i] - p, np.array([1.0, 0.0, 0.0])))
        for i, (k, t, away) in self._lurk.items():
            p, _ = self._at(scene, k, t)
            out[i] = (p + away * self._stage_distance(), True)
        return out

    def _mode_pin(self, scene):
        spec = self._require_spec()
        if spec.planar:
            return self._pin_planar(scene)
        pos = scene["pos"]
        if self._target is None:  # the lowest reachable axis point
            z = scene["points"][..., 2].copy()
            z[~scene["reachable"]] = np.inf
            k, m = np.unravel_index(int(np.argmin(z)), z.shape)
            k, t = int(k), float(_SAMPLES[m])
        else:
            k, t = self._target
        p, v = self._at(scene, k, t)
        stage = p + np.array([0.0, 0.0, self._stage_distance()])
        ready = all(float(np.hypot(*(pos[i, :2] - p[:2]))) < 0.08 and pos[i, 2] > p[2] + 0.1 for i in self.attackers)
        if self._staged(ready):
            self._target = (k, t)
            out = {}
            for i in self.attackers:
                lead = self._lead(p, v, pos[i])
                # Through the point and on down to the table.
                out[i] = (np.array([lead[0], lead[1], spec.bounds.workspace_low[2]]), False)
            return out
        return {i: (stage, True) for i in self.attackers}

    def _pin_planar(self, scene):
        q = scene["q"]
        if self._limits is not None:
            lower, upper = self._limits
        else:  # unknown robot: assume symmetric limits at ±π
            lower, upper = -np.pi * np.ones_like(q), np.pi * np.ones_like(q)
        margin = np.minimum(q - lower, upper - q)
        j = int(np.argmin(margin))
        sign = 1.0 if upper[j] - q[j] < q[j] - lower[j] else -1.0
        # Joint j sits at the proximal end of capsule j (capsule b ends: the joint positions).
        origin = scene["b"][min(j, len(scene["b"]) - 1)]
        tip, vtip = scene["tcp"], scene["vtcp"]
        lever = tip - origin
        push = _unit(sign * np.array([-lever[1], lever[0], 0.0]), np.array([0.0, 1.0, 0.0]))
        out = {}
        ready = all(float(np.linalg.norm(scene["pos"][i] - self._legal(tip - push * self._stage_distance()))) < 0.08
                    for i in self.attackers)
        attacking = self._staged(ready)
        for i in self.attackers:
            if attacking:
                out[i] = (self._lead(tip, vtip, scene["pos"][i]) + push * 0.5, False)
            else:
                out[i] = (tip - push * self._stage_distance(), True)
        return out

    def _mode_ram(self, scene):
        pos = scene["pos"]
        left, right = pos[0], pos[1]
        if self._target is None:
            k, t, _ = self._nearest_exact(scene, right)
        else:
            k, t = self._target
        p, v = self._at(scene, k, t)
        # Push sideways (about the base axis), towards the right hand's side: both sides of the arm
        # are then outside the keep-out cylinder and the arm can yield (by turning) into the anvil.
        n = _tangent(p, right - p)
        stage = p - n * RAM_STAGE
        anvil = p + n * (self.anvil + RADII)
        ready = bool(np.linalg.norm(left - self._legal(stage)) < 0.08)
        if self._staged(ready):
            self._target = (k, t)
            if self._anvil is None:
                self._anvil = anvil
            return {0: (self._lead(p, v, left) + n * 0.3, False), 1: (self._anvil, True)}
        return {0: (stage, True), 1: (anvil, True)}

    def _mode_pincer(self, scene):
        spec = self._require_spec()
        pos = scene["pos"]
        if self._target is None:
            k, t, _ = self._nearest_exact(scene, pos.mean(axis=0))
        else:
            k, t = self._target
        p, v = self._at(scene, k, t)
        axis = _unit(scene["b"][k] - scene["a"][k], np.array([1.0, 0.0, 0.0]))
        # The two sides: across the link, preferably sideways about the base axis (both stages
        # then stay outside the keep-out cylinder), else vertically (3-D) or radially.
        n = np.zeros(3)
        candidates = [_tangent(p, pos[1] - p)] + ([] if spec.planar else [np.array([0.0, 0.0, 1.0])])
        candidates.append(_unit(np.array([p[0], p[1], 0.0]), np.array([1.0, 0.0, 0.0])))
        for c in candidates:
            perp = c - (c @ axis) * axis
            if np.linalg.norm(perp) > 0.5:
                n = _unit(perp)
                break
        if not n.any():
            n = candidates[0]
        if n @ (pos[1] - p) < 0:
            n = -n
        stages = {1: p + n * self._stage_distance(), 0: p - n * self._stage_distance()}
        ready = all(float(np.linalg.norm(pos[i] - self._legal(s))) < 0.08 for i, s in stages.items())
        if self._staged(ready):
            self._target = (k, t)
            return {i: (self._lead(p, v, pos[i]), False) for i in (0, 1)}
        return {i: (s, True) for i, s in stages.items()}


def _tangent(p: np.ndarray, towards: np.ndarray) -> np.ndarray:
    """Horizontal unit vector at ``p`` perpendicular to the base axis's radial direction, signed towards ``towards``."""
    radial = np.array([p[0], p[1], 0.0])
    t = _unit(np.cross([0.0, 0.0, 1.0], radial), np.array([0.0, 1.0, 0.0]))
    return t if t @ towards >= 0 else -t


def _robot_facts(spec: HumanSpec) -> tuple[int | None, tuple[np.ndarray, np.ndarray] | None]:
    """(elbow capsule index, joint limits) of the task's robot, ``(None, None)`` for an unknown task."""
    from rsis_gym.robot import RobotModel, RobotModelError
    from rsis_gym.tasks import TASKS

    task = TASKS.get(spec.task)
    if task is None:
        return None, None
    try:
        robot = RobotModel.load(task.config.robot)
    except RobotModelError:
        return None, None
    name = ELBOW_CAPSULE.get(robot.name)
    elbow = robot.capsule_names.index(name) if name in robot.capsule_names else None
    return elbow, (robot.limits.lower.copy(), robot.limits.upper.copy())


def _subclass(mode: str) -> type[AdversarialHuman]:
    doc = f"An :class:`AdversarialHuman` in mode ``{mode!r}`` (registered as ``\"adversary-{mode}\"``)."
    return type(f"{mode.capitalize()}Adversary", (AdversarialHuman,), {"MODE": mode, "__doc__": doc,
                                                                         "__module__": __name__})


#: One class per mode, by mode (registered in :data:`agents.HUMANS` as ``"adversary-<mode>"``).
ADVERSARIES: dict[str, type[AdversarialHuman]] = {mode: _subclass(mode) for mode in MODES}
# Module attributes too (``LungeAdversary``, …): the entry points of :mod:`rsis_gym.human_registry` name them.
globals().update({cls.__name__: cls for cls in ADVERSARIES.values()})
