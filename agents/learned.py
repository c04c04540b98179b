"""A human driven by a trained stable-baselines3 policy (``make_human("learned", path=...)``).

Policies are trained through the human's Gymnasium view (``rsis/*Human-v0``, fixed robot
policy; see ``scripts/train_human.py``), so their action is the normalised hand accelerations and
their observation the human observation of :mod:`rsis_gym.core` (feature set ``"raw"``) or that
observation mapped through :class:`HumanFeatures` (feature set ``"relative"``: the robot's capsules
seen from each hand, with their velocities; computed from the human observation alone, so the
learned human needs nothing an env does not give every human). ``train_human.py`` writes a sidecar
``<model>.json`` next to ``<model>.zip`` (algorithm, task, robot policy, shield, feature set,
timesteps, seed, evaluation); :class:`LearnedHuman` reads the algorithm, task and feature set from
it when present (a model without a sidecar observes ``"raw"``).

At ``bind`` the policy's spaces are checked against the env's: the observation must be a Box of
the feature set's shape and the action a ``Box(−1, 1, (3·n_hands,))``.

Training a learned human needs a robot policy and a shield, so its adapters live above this
package: :mod:`planners.human_training` (``make_human_env``, ``RedTeamEnv``, …); this module
needs only ``rsis_gym`` (and stable-baselines3 to load a model).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from agents.base import HumanAgent

#: SB3 algorithms a learned human may be saved with.
ALGORITHMS = ("PPO", "A2C", "SAC", "TD3", "DDPG")


class LearnedHumanError(ValueError):
    """A learned-human model that cannot drive the env's human."""


class LearnedHumanSpaceError(LearnedHumanError):
    """The policy's observation or action space does not match the env's human spaces."""


class UntrustedModelWarning(UserWarning):
    """A model file is being loaded: SB3 zips are unpickled, so loading one can run code from it."""


_warned_model_trust = False


def warn_model_trust(path: str | Path) -> None:
    """Warn, once per process, that loading the model file ``path`` can execute code from it.

    Every loader of SB3 models in rsis-gym calls this (``make_human("learned", path=...)``,
    ``scripts/evaluate.py --policies sb3:...``, ``scripts/red_team.py --ppo``): SB3 restores a
    model with cloudpickle, which runs whatever the file says.
    """
    global _warned_model_trust
    if not _warned_model_trust:
        _warned_model_trust = True
        warnings.warn(f"loading the SB3 model {path}: only load model files you trust: SB3 zips can execute "
                      "code when loaded (they are unpickled)", UntrustedModelWarning, stacklevel=3)


def sidecar_path(path: str | Path) -> Path:
    """The metadata file ``<model>.json`` next to a model ``<model>.zip``."""
    path = Path(path)
    return path.with_suffix(".json") if path.suffix == ".zip" else path.with_name(path.name + ".json")


def model_path(path: str | Path) -> Path:
    """``path`` with SB3's ``.zip`` suffix."""
    path = Path(path)
    return path if path.suffix == ".zip" else path.with_name(path.name + ".zip")


def read_sidecar(path: str | Path) -> dict[str, Any]:
    """The sidecar metadata of a saved model (``{}`` if there is none)."""
    side = sidecar_path(model_path(path))
    if not side.is_file():
        return {}
    try:
        return json.loads(side.read_text())
    except json.JSONDecodeError as err:
        raise LearnedHumanError(f"{side} is not valid JSON: {err}") from err


#: Observation feature sets of a learned human (:func:`feature_map`).
FEATURE_SETS = ("raw", "relative")

#: Hand radius [m] the features assume when the sidecar does not say (the shipped scenes' hands).
HAND_RADIUS = 0.06

#: Axis samples per capsule among which the reachable point nearest to a hand is sought.
_SAMPLES = np.linspace(0.0, 1.0, 9)

#: Distances [m] and speeds [m/s] are clipped to these in the features (keeps inputs O(1)).
_DIST_CLIP = (-0.3, 2.0)
_SPEED_CLIP = 5.0


class HandGeometry(NamedTuple):
    """The robot seen from each hand, for one human observation (computed by :class:`HumanFeatures`).

    Attributes (``H`` hands, ``K`` capsules):
        point: (H, K, 3) per hand and capsule the capsule axis point the hand can reach that is
            nearest to it (the exact closest axis point if it is reachable, else the nearest
            reachable one of 9 axis samples, else the exact closest one).
        velocity: (H, K, 3) that point's velocity [m/s] (from θ̇ through the robot's Jacobians).
        distance: (H, K) surface distance hand–capsule at that point [m] (radii subtracted).
        reachable: (H, K) the point is outside the keep-out cylinder by less than hand + capsule
            radius (a hand can touch it).
        target: (H, K) a contact there is an *unsafe* contact (``info["unsafe_contact"]``): any
            moving capsule for an obstacle hand, the moving capsules but the tool for a receiving
            hand; static capsules (the base, inside the keep-out zone) are never targets.
        nearest: (H,) index of the nearest reachable target capsule (−1: none).
        nearest_distance: (H,) its surface distance (``inf``: none).
        closing: (H,) the speed [m/s] at which the hand and that point approach (−ḋ).
        tcp_velocity: (3,) tool-tip velocity [m/s].
        robot_speed: the fastest capsule end point's speed [m/s].
        hand_position, hand_velocity: (H, 3).
    """

    point: np.ndarray
    velocity: np.ndarray
    distance: np.ndarray
    reachable: np.ndarray
    target: np.ndarray
    nearest: np.ndarray
    nearest_distance: np.ndarray
    closing: np.ndarray
    tcp_velocity: np.ndarray
    robot_speed: float
    hand_position: np.ndarray
    hand_velocity: np.ndarray


class HumanFeatures:
    """Feature set ``"relative"``: the human observation plus the robot seen from each hand.

    From one human observation (no memory: velocities come from θ̇ and the robot's Jacobians,
    not from differences of consecutive observations) it builds, in this order (``H`` hands,
    ``K`` capsules, ``n`` joints):

    ============================  ======  ==================================================================
    entry                         size    what
    ============================  ======  ==================================================================
    hand positions, velocities    6H      as observed
    θ, θ̇ / θ̇_max                  2n      joint state, speeds as fractions of the joint speed limits
    tool tip, its velocity        6       [m], [m/s]
    task part                     m       as observed
    per hand, per capsule         8HK     vector hand → :attr:`HandGeometry.point` (3), surface distance
                                          (1), relative velocity point − hand (3), 1 if the point is a
                                          reachable target (1)
    per hand, nearest target      8H      vector to it (3), surface distance (1), relative velocity (3),
                                          closing speed −ḋ (1) (zeros / distance 2 m if there is none)
    per hand, tool tip            3H      vector hand → tool tip
    per hand, keep-out margin     H       radial distance to the base axis − keep-out radius [m]
    robot speed                   1       fastest capsule end point [m/s]
    ============================  ======  ==================================================================

    Distances are clipped to [−0.3, 2] m, speeds to ±5 m/s.

    Args:
        spec: the env's :class:`rsis_gym.core.HumanSpec` (task, bounds, layout).
        hand_radius: per-hand radius [m] (default :data:`HAND_RADIUS`).

    Raises:
        ValueError: an unknown task.
    """

    def __init__(self, spec, hand_radius: Any = None):
        from rsis_gym.robot import RobotModel
        from rsis_gym.tasks import TASKS

        if spec.task not in TASKS:
            raise ValueError(f"HumanFeatures: unknown task {spec.task!r}; expected one of {sorted(TASKS)}")
        cfg = TASKS[spec.task].config
        self.spec = spec
        self.robot = RobotModel.load(cfg.robot)
        n_hands, k = spec.n_hands, self.robot.n_capsules
        radius = HAND_RADIUS if hand_radius is None else hand_radius
        self.hand_radius = np.broadcast_to(np.asarray(radius, dtype=float), (n_hands,)).copy()
        self.capsule_radius = np.asarray(self.robot.capsule_radius, dtype=float)
        self.reach = self.hand_radius[:, None] + self.capsule_radius[None, :]  # (H, K)
        support = self.robot.kinematics(self.robot.neutral, np.zeros(self.robot.nq)).support
        sup = np.asarray(support, dtype=float)
        moving: np.ndarray = sup.sum(axis=1) > 0
        tool: np.ndarray = sup[:, -1] > 0  # moved by the last joint: the tool (the world's "tool" geoms)
        target = np.repeat(moving.reshape(1, -1), n_hands, axis=0)
        for h in range(n_hands):
            if h not in cfg.obstacles:
                target[h, tool] = False
        self.target = target
        self.obstacles = tuple(int(i) for i in cfg.obstacles)
        self.tool_capsule = int(np.flatnonzero(tool)[-1]) if tool.any() else k - 1
        self.velocity_limit = np.asarray(self.robot.limits.velocity, dtype=float)
        self._capsules = np.arange(k)
        self._tool = np.array(self.tool_capsule)
        self._hh, self._kk = np.indices((n_hands, k))
        self._rows = np.arange(n_hands)
        self._no_nearest = np.zeros(8)
        self._no_nearest[3] = _DIST_CLIP[1]  # no target: zeros, distance "far"
        lay = spec.layout
        self._task_size = lay["task"].stop - lay["task"].start
        self.size = 6 * n_hands + 2 * self.robot.nq + 6 + self._task_size + 8 * n_hands * k + 12 * n_hands + 1
        self.n_hands, self.n_capsules = n_hands, k

    def geometry(self, obs: np.ndarray) -> HandGeometry:
        """The robot seen from each hand (:class:`HandGeometry`) for human observation ``obs``."""
        lay, bounds = self.spec.layout, self.spec.bounds
        obs = np.asarray(obs, dtype=float)
        n_hands, k = self.n_hands, self.n_capsules
        hh, kk = self._hh, self._kk
        pos = obs[lay["hand_position"]].reshape(n_hands, 3)
        vel = obs[lay["hand_velocity"]].reshape(n_hands, 3)
        a, b = obs[lay["capsule_a"]].reshape(k, 3), obs[lay["capsule_b"]].reshape(k, 3)
        tcp = obs[lay["tcp"]]
        kin = self.robot.kinematics(obs[lay["q"]], obs[lay["dq"]])
        va = kin.point_velocity(self._capsules, a)
        vb = kin.point_velocity(self._capsules, b)
        vtcp = kin.point_velocity(self._tool, tcp)
        ab = b - a
        # Exact closest axis parameter per (hand, capsule), then 9 samples: (H, K, 10) candidates.
        rel0 = pos[:, None, :] - a[None, :, :]
        ts = np.empty((n_hands, k, 1 + len(_SAMPLES)))
        ts[..., 0] = np.minimum(np.maximum((rel0 * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0), 1.0)
        ts[..., 1:] = _SAMPLES
        pts = a[None, :, None, :] + ts[..., None] * ab[None, :, None, :]  # (H, K, 10, 3)
        reach = self.reach[:, :, None]
        ok = (np.hypot(pts[..., 0], pts[..., 1]) >= bounds.keep_out_radius - reach) | (
            pts[..., 2] > bounds.keep_out_height + reach)
        gap = pts - pos[:, None, None, :]
        dist = np.sqrt((gap * gap).sum(-1)) - reach
        masked = np.where(ok, dist, np.inf)
        j = masked.argmin(axis=-1)  # (H, K): exact point if reachable and nearest, else a sample
        reachable = np.isfinite(masked[hh, kk, j])
        j = np.where(reachable, j, 0)
        t = ts[hh, kk, j]
        point = a[None] + t[..., None] * ab[None]
        velocity = va[None] + t[..., None] * (vb - va)[None]
        distance = dist[hh, kk, j]
        usable = reachable & self.target
        cand = np.where(usable, distance, np.inf)
        rows = self._rows
        nearest = cand.argmin(axis=1)
        nearest_distance = cand[rows, nearest]
        found = np.isfinite(nearest_distance)
        nearest = np.where(found, nearest, -1)
        idx = np.maximum(nearest, 0)
        to = point[rows, idx] - pos
        unit = to / np.maximum(np.sqrt((to * to).sum(-1)), 1e-9)[:, None]
        closing = np.where(found, -(unit * (velocity[rows, idx] - vel)).sum(-1), 0.0)
        return HandGeometry(point=point, velocity=velocity, distance=distance, reachable=reachable, target=usable,
                            nearest=nearest, nearest_distance=nearest_distance, closing=closing, tcp_velocity=vtcp,
                            robot_speed=float(np.sqrt(max((va * va).sum(-1).max(), (vb * vb).sum(-1).max()))),
                            hand_position=pos, hand_velocity=vel)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The feature vector (float32, :attr:`size` entries) of human observation ``obs``."""
        return self.features(obs)[0]

    def features(self, obs: np.ndarray) -> tuple[np.ndarray, HandGeometry]:
        """The feature vector and the :class:`HandGeometry` it was built from."""
        lay = self.spec.layout
        obs = np.asarray(obs, dtype=float)
        g = self.geometry(obs)
        pos, vel = g.hand_position, g.hand_velocity
        lo, hi = _DIST_CLIP
        v = _SPEED_CLIP
        rel = g.point - pos[:, None, :]
        relvel = np.minimum(np.maximum(g.velocity - vel[:, None, :], -v), v)
        per_capsule = np.concatenate([rel, np.minimum(np.maximum(g.distance, lo), hi)[..., None], relvel,
                                      g.target[..., None]], axis=-1)
        rows, idx = self._rows, np.maximum(g.nearest, 0)
        found = (g.nearest >= 0)[:, None]
        nearest = np.concatenate([rel[rows, idx], np.minimum(np.maximum(g.nearest_distance, lo), hi)[:, None],
                                  relvel[rows, idx], np.minimum(np.maximum(g.closing, -v), v)[:, None]], axis=-1)
        nearest = np.where(found, nearest, self._no_nearest)
        tcp = obs[lay["tcp"]]
        margin = np.hypot(pos[:, 0], pos[:, 1]) - self.spec.bounds.keep_out_radius
        out = np.concatenate([
            pos.ravel(), vel.ravel(), obs[lay["q"]], obs[lay["dq"]] / self.velocity_limit, tcp,
            np.minimum(np.maximum(g.tcp_velocity, -v), v), obs[lay["task"]], per_capsule.ravel(), nearest.ravel(),
            (tcp[None, :] - pos).ravel(), np.minimum(np.maximum(margin, lo), hi), [min(g.robot_speed, v)],
        ])
        return out.astype(np.float32), g


def feature_map(name: str, spec, hand_radius: Any = None):
    """``(size, f)``: the observation size of feature set ``name`` and ``f(obs) -> features``.

    Raises:
        ValueError: an unknown feature set.
    """
    if name == "raw":
        size = max(s.stop for s in spec.layout.values())
        return size, lambda obs: np.asarray(obs, dtype=np.float32)
    if name == "relative":
        features = HumanFeatures(spec, hand_radius)
        return features.size, features
    raise ValueError(f"unknown feature set {name!r}; expected one of {FEATURE_SETS}")


class LearnedHuman(HumanAgent):
    """A human agent that acts with a saved SB3 policy.

    Only load model files you trust: SB3 zips are unpickled, so a file can execute code when it is
    loaded (the first load warns with :class:`UntrustedModelWarning`).

    Args:
        path: the model file (``.zip``, the suffix may be omitted).
        model: an SB3 model object instead of ``path`` (anything with ``predict`` and
            ``observation_space`` / ``action_space``).
        algorithm: SB3 algorithm class name; default: from the sidecar, else ``"PPO"``.
        deterministic: act with the policy's mode instead of sampling.
        strict: require the sidecar's task (if any) to be the env's task.
        device: torch device to load on.
        features: the observation feature set the policy was trained on (:data:`FEATURE_SETS`);
            default: from the sidecar, else ``"raw"``.

    Raises:
        ValueError: neither or both of ``path`` and ``model``; an unknown ``algorithm``.
        FileNotFoundError: no model at ``path``.
        LearnedHumanError: the file is not a loadable SB3 model.
        LearnedHumanSpaceError: (at ``bind``) the spaces do not match the env's.
    """

    def __init__(self, path: str | Path | None = None, model: Any = None, algorithm: str | None = None,
                 deterministic: bool = True, strict: bool = True, device: str = "cpu", features: str | None = None):
        super().__init__()
        if (path is None) == (model is None):
            raise ValueError(
                "LearnedHuman needs exactly one of path= (a saved SB3 model) or model= (an SB3 model); "
                f"got path={path!r}, model={type(model).__name__ if model is not None else None}"
            )
        self.metadata: dict[str, Any] = {}
        if path is not None:
            file = model_path(path)
            if not file.is_file():
                raise FileNotFoundError(f"no saved model at {file}")
            self.metadata = read_sidecar(file)
            algorithm = algorithm or self.metadata.get("algorithm", "PPO")
            model = _load(file, algorithm, device)
        for attr in ("predict", "observation_space", "action_space"):
            if not hasattr(model, attr):
                raise TypeError(f"model must be an SB3 model with predict/observation_space/action_space; "
                                f"{type(model).__name__} lacks {attr!r}")
        self.model = model
        self.path = None if path is None else model_path(path)
        self.deterministic, self.strict = deterministic, strict
        side = self.metadata.get("features") or {}
        self.features = features or (side.get("name") if isinstance(side, dict) else side) or "raw"
        if self.features not in FEATURE_SETS:
            raise ValueError(f"unknown feature set {self.features!r}; expected one of {FEATURE_SETS}")
        self._hand_radius = side.get("hand_radius") if isinstance(side, dict) else None
        self._map: Any = None

    def bind(self, spec) -> None:
        """Check the policy's spaces (and the sidecar's task) against the env's human."""
        size, feature_map_ = feature_map(self.features, spec, self._hand_radius)
        obs_shape = (size,)
        act_shape = (3 * spec.n_hands,)
        where = f"the policy{'' if self.path is None else f' at {self.path}'}"
        obs_space, act_space = self.model.observation_space, self.model.action_space
        if not isinstance(obs_space, gym.spaces.Box) or obs_space.shape != obs_shape:
            raise LearnedHumanSpaceError(
                f"{where} observes {_describe(obs_space)}, the env's human observation is Box{obs_shape} "
                f"(task {spec.task!r}) with feature set {self.features!r}; train it on rsis/...Human-v0 of the "
                "same task"
            )
        if not isinstance(act_space, gym.spaces.Box) or act_space.shape != act_shape:
            raise LearnedHumanSpaceError(
                f"{where} outputs {_describe(act_space)}, the env's human action is Box(-1, 1, {act_shape})"
            )
        if not (np.allclose(act_space.low, -1.0) and np.allclose(act_space.high, 1.0)):
            raise LearnedHumanSpaceError(
                f"{where} outputs actions in [{act_space.low.min()}, {act_space.high.max()}], the env's human "
                "action is normalised to [-1, 1]"
            )
        task = self.metadata.get("task")
        if self.strict and task is not None and task != spec.task:
            raise LearnedHumanSpaceError(
                f"{where} was trained on task {task!r}, the env runs task {spec.task!r} (pass strict=False to use it)"
            )
        super().bind(spec)
        self._map = feature_map_

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action for ``obs``, clipped to [−1, 1]."""
        self._require_spec()
        action, _ = self.model.predict(self._map(obs), deterministic=self.deterministic)
        action = np.asarray(action, dtype=np.float32).reshape(-1)
        if not np.all(np.isfinite(action)):
            raise LearnedHumanError(f"the policy returned a non-finite action {action}")
        return np.clip(action, -1.0, 1.0)


def _describe(space) -> str:
    shape = getattr(space, "shape", None)
    return f"{type(space).__name__}{tuple(shape) if shape is not None else ''}"


def _load(file: Path, algorithm: str, device: str):
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")
    try:
        import stable_baselines3 as sb3
    except ImportError as err:  # pragma: no cover - optional dependency
        raise ImportError("learned humans need stable-baselines3: pip install 'rsis-gym[rl]'") from err
    warn_model_trust(file)
    try:
        return getattr(sb3, algorithm).load(str(file), device=device)
    except Exception as err:  # SB3 raises zipfile/pickle/key errors for foreign files
        raise LearnedHumanError(f"{file} is not a loadable {algorithm} model: {type(err).__name__}: {err}") from err
