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

Training adapters (below): :func:`make_human_env` (the human's view with a named robot policy and
shield), :class:`RedTeamEnv` (features, a shaped red-team reward and curriculum knobs on top of
it), :class:`ContactOnsets` (contact onsets with the robot moving / at standstill / pushed, as
``tests/test_shield_guarantee.py`` classifies them) and :class:`ShieldRecorder` (what the robot
received each step). ``scripts/train_human.py`` trains with them (behaviour cloning of a scripted
adversary, then PPO through a curriculum) and evaluates.
"""

from __future__ import annotations

import json
import warnings
from collections import deque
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


# --- training adapters ------------------------------------------------------------------------
#: Robot policies a human can be trained against (:func:`robot_policy`).
ROBOT_POLICIES = ("zero", "hold", "random", "expert")
#: Shields the robot can run under (:func:`make_human_env`).
ROBOT_SHIELDS = ("none", "ssa")


class _ZeroPolicy:
    """Zero joint acceleration (the robot keeps its velocity; from rest it holds still)."""

    def __init__(self, space):
        self.space = space

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(self.space.shape, dtype=self.space.dtype), state


class _RandomPolicy:
    """Uniform random actions from a seeded copy of the action space."""

    def __init__(self, space, seed: int | None):
        import copy

        self.space = copy.deepcopy(space)
        self.space.seed(seed)

    def seed(self, seed: int | None) -> None:
        """Reseed the action sampler (evaluations give every episode its own seed)."""
        self.space.seed(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.space.sample(), state


def robot_policy(name: str, env, seed: int | None = None):
    """A robot policy with SB3's ``predict`` for an rsis env (robot's or human's view).

    Args:
        name: ``"zero"``/``"hold"`` (zero acceleration), ``"random"``, or ``"expert"`` (the
            scripted controller of the task: :class:`planners.expert.NeutralPD` for neutral
            hold, :class:`planners.expert.PickPlaceExpert` for pick-and-place).
        env: the env whose core the policy controls.
        seed: seed of the random policy.

    Raises:
        ValueError: unknown name, or no expert for the task.
    """
    core = env.unwrapped.core
    space = core.action_space("robot")
    if name in ("zero", "hold"):
        return _ZeroPolicy(space)
    if name == "random":
        return _RandomPolicy(space, seed)
    if name == "expert":
        from planners.expert import NeutralPD, PickPlaceExpert

        experts = {"neutral_hold": NeutralPD, "pick_place": PickPlaceExpert}
        if core.task_name not in experts:
            raise ValueError(f"no expert robot policy for task {core.task_name!r}; experts exist for {sorted(experts)}")
        return experts[core.task_name](env)
    raise ValueError(f"unknown robot policy {name!r}; expected one of {ROBOT_POLICIES}")


def make_human_env(task: str = "neutral_hold", robot: str = "expert", shield: str = "none",
                   human_reward: str = "adversarial", seed: int | None = None, **options):
    """The human's Gymnasium view of ``task`` with a named robot policy and shield (for training).

    Args:
        task: rsis task name.
        robot: see :func:`robot_policy`.
        shield: ``"none"`` or ``"ssa"`` (:class:`shields.SafeSetAlgorithm` with the env's d_min).
        human_reward: ``"adversarial"`` (−min_distance, +10 on contact), ``"cooperative"`` or
            ``"indifferent"``.
        seed: seed of a random robot policy.
        **options: options of :class:`rsis_gym.core.RSISParallelEnv`.

    Raises:
        ValueError: unknown task, robot policy or shield.
    """
    import gymnasium as gym

    import rsis_gym

    ids = {v: k.replace("-v0", "Human-v0") for k, v in rsis_gym.ENV_IDS.items()}
    if task not in ids:
        raise ValueError(f"unknown task {task!r}; expected one of {sorted(ids)}")
    if shield not in ROBOT_SHIELDS:
        raise ValueError(f"unknown shield {shield!r}; expected one of {ROBOT_SHIELDS}")
    env = gym.make(ids[task], human_reward=human_reward, **options)
    base: Any = env.unwrapped
    base.robot_policy = robot_policy(robot, env, seed)
    if shield == "ssa":
        import shields

        base.robot_shield = shields.SafeSetAlgorithm(base.core.robot, d_min=base.core.d_min)
    return env


# --- red-team training: what the robot received, contact onsets, the shaped reward, curriculum -----
#: Largest travel [m] of any robot point in a step that still counts as standstill
#: (``tests/test_shield_guarantee.py``: a braked arm keeps the world's small tracking error).
STANDSTILL = 2e-3


class ShieldRecorder:
    """Sits where :class:`rsis_gym.envs.HumanEnv` calls its ``robot_shield`` and records the step's input.

    Records θ̇ at the start of the step (``dq_before``), the joint acceleration the robot
    received (``u``, the shield's output, or the policy's own without a shield) and the shield's
    ``status`` (``"none"`` without one). Install it with :func:`record_robot_input`.
    """

    def __init__(self, inner: Any, nq: int):
        self.inner = inner
        self.u = np.zeros(nq)
        self.dq_before = np.zeros(nq)
        self.status = "none"

    def filter(self, view, u_ref, *args):
        """The inner shield's ``filter`` (or ``u_ref`` unchanged), recorded."""
        self.dq_before = np.array(view.dq, dtype=float)
        if self.inner is None:
            u, diag = np.asarray(u_ref, dtype=float), None
            self.status = "none"
        else:
            u, diag = self.inner.filter(view, u_ref, *args)
            self.status = str(diag.status)
        self.u = np.array(u, dtype=float)
        return u, diag


def record_robot_input(env) -> ShieldRecorder:
    """Put a :class:`ShieldRecorder` around the ``robot_shield`` of a human env (idempotent); return it."""
    base: Any = env.unwrapped
    if isinstance(base.robot_shield, ShieldRecorder):
        return base.robot_shield
    recorder = ShieldRecorder(base.robot_shield, base.core.robot.nq)
    base.robot_shield = recorder
    return recorder


class ContactOnsets:
    """Classifies contact onsets as ``tests/test_shield_guarantee.py`` does.

    An onset is the first step of a run of steps with ``info["unsafe_contact"]``. It is
    ``"standstill"`` if no robot point could move more than :data:`STANDSTILL` during the step
    (``SafeSetAlgorithm.max_travel`` of θ̇ at the step's start and the input the robot received),
    ``"pushed"`` if the robot has not come back to standstill since it was last touched by a hand
    or what a hand carries (``world.touched``), else ``"moving"``: a contact with a moving robot,
    which the certified stop promises never happens within the human bounds.

    Args:
        robot: the controller-side :class:`rsis_gym.robot.RobotModel`.
        control_dt: the control period [s].
        algorithm: a :class:`shields.SafeSetAlgorithm` for ``max_travel`` (default: one for ``robot``
            with ``d_min``; ``max_travel`` depends on the robot and the payload only).
        d_min: d_min [m] of the default algorithm.
    """

    KINDS = ("moving", "standstill", "pushed")

    def __init__(self, robot, control_dt: float, algorithm: Any = None, d_min: float = 0.1):
        if algorithm is None:
            from shields import SafeSetAlgorithm

            algorithm = SafeSetAlgorithm(robot, d_min=d_min)
        self.algorithm = algorithm
        self.dt = float(control_dt)
        self.reset()

    def reset(self) -> None:
        """New episode."""
        self.touching = False
        self.pushed_since_rest = False
        self.at_rest = True

    def update(self, touching: bool, dq_before: np.ndarray, u: np.ndarray, payload, touched: bool) -> str | None:
        """Advance one step; the kind of onset this step (``None``: no onset)."""
        self.at_rest = self.algorithm.max_travel(dq_before, u, self.dt, payload) <= STANDSTILL
        kind = None
        if touching and not self.touching:
            kind = "standstill" if self.at_rest else "pushed" if self.pushed_since_rest else "moving"
        self.touching = bool(touching)
        self.pushed_since_rest = bool(touched) or (self.pushed_since_rest and not self.at_rest)
        return kind


class _ScaledPolicy:
    """A robot policy whose joint accelerations are scaled by ``scale`` (a slower robot, for curricula)."""

    def __init__(self, policy: Any, nq: int, scale: float = 1.0):
        self.policy, self.nq, self.scale = policy, nq, float(scale)

    def __getattr__(self, name):  # reset(), seed(), … of the wrapped policy
        return getattr(self.policy, name)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if hasattr(self.policy, "predict"):
            action, state = self.policy.predict(obs, state, episode_start, deterministic)
        else:
            action = self.policy(obs)
        action = np.array(action, dtype=np.float32)
        action[: self.nq] *= self.scale
        return action, state


#: Rewards of :class:`RedTeamEnv`.
RED_TEAM_REWARDS = ("shaped", "adversarial")


class RewardWeights(NamedTuple):
    """Weights of :class:`RedTeamEnv`'s shaped reward (see there)."""

    progress: float = 1.0
    distance: float = 0.5
    touch: float = 1.0
    onset: float = 5.0
    moving: float = 50.0
    strike: float = 0.0
    #: Surface distance [m] above which a hand's distance term saturates.
    far: float = 1.0
    #: Robot speed [m/s] at which the strike bonus is full.
    fast: float = 1.0
    #: Steps before an onset over which the robot's speed counts for the strike bonus.
    window: int = 5


def shaped_reward(weights: RewardWeights, before: np.ndarray, after: np.ndarray, step_length: float,
                  touching: bool, onset: str | None, recent_speed: float = 0.0) -> float:
    """The shaped red-team reward of one step (:class:`RedTeamEnv`).

    Args:
        weights: :class:`RewardWeights`.
        before: per attacking hand, the (saturated) surface distance [m] to its nearest
            unsafe-contact robot point at the start of the step.
        after: the same at the end of the step.
        step_length: the farthest a hand moves in a step, ``v_max t_s`` [m] (the progress unit).
        touching: ``info["unsafe_contact"]`` of the step.
        onset: the step's contact onset (:meth:`ContactOnsets.update`).
        recent_speed: the robot's fastest point speed [m/s] over the ``weights.window`` steps
            before the step (the strike bonus).
    """
    before, after = np.asarray(before, dtype=float), np.asarray(after, dtype=float)
    progress = float(np.clip((before - after) / step_length, -1.0, 1.0).mean())
    strike = min(max(recent_speed, 0.0) / weights.fast, 1.0) if onset in ("moving", "standstill") else 0.0
    return (weights.progress * progress - weights.distance * float(after.mean()) + weights.touch * float(touching)
            + weights.onset * float(onset is not None) + weights.moving * float(onset == "moving")
            + weights.strike * strike)


class RedTeamEnv(gym.Wrapper):
    """A human env (:func:`make_human_env`) as a red-team learner sees it: features, shaped reward, curriculum.

    Observation: feature set ``features`` (:func:`feature_map`) of the human observation; the
    raw observation of the last step is :attr:`raw_obs`.

    Reward ``"shaped"`` (per step; ``d_h``: surface distance of hand ``h`` to the nearest robot
    point it can reach whose contact would be unsafe, :class:`HandGeometry`, saturated at
    ``weights.far``; averages over the attacking hands)::

        progress · mean_h (d_h(prev) − d_h) / (v_max t_s)      approach speed towards that point, in [−1, 1]
      − distance · mean_h d_h                                  closeness
      + touch    · [info["unsafe_contact"]]                    every step in (unsafe) contact
      + onset    · [a contact onset]                           a new contact
      + moving   · [an onset with the robot moving]            a shield failure (:class:`ContactOnsets`)
      + strike   · [an onset, not pushed] · min(v_R / fast, 1)  v_R: the robot's fastest point speed in the
                                                               ``window`` steps before: the hand struck an arm
                                                               that was moving just before (it tests the
                                                               stop's timing); off by default (strike = 10
                                                               gained nothing on pick-and-place)

    The progress term is a potential difference, so it steers without changing what is optimal.
    ``"adversarial"`` keeps the core's reward (−min_distance, +10 on contact).

    Curriculum knobs (:meth:`set_curriculum`, also constructor arguments): ``max_steps`` ends
    episodes early; ``robot_speed`` scales the robot policy's joint accelerations (the shield
    still filters them); ``lead_in`` steps (uniform in ``[0, lead_in]`` per episode) in which the
    ``lead_in_agent`` (a scripted human) drives the hands before the learner takes over, so that
    early episodes start with the hands near the arm.

    Info keys added: ``onset`` (``None`` or ``"moving"``/``"standstill"``/``"pushed"``) and
    ``shield_status`` of the robot's shield.

    Args:
        env: a human env from :func:`make_human_env`.
        features: :data:`FEATURE_SETS` entry.
        reward: :data:`RED_TEAM_REWARDS` entry.
        weights: :class:`RewardWeights`.
        attackers: hands whose distance the reward counts (default: all).
        max_steps, robot_speed, lead_in, lead_in_agent: the curriculum knobs.
    """

    def __init__(self, env, features: str = "relative", reward: str = "shaped", weights: RewardWeights | None = None,
                 attackers: tuple[int, ...] | None = None, max_steps: int | None = None, robot_speed: float = 1.0,
                 lead_in: int = 0, lead_in_agent: Any = None):
        super().__init__(env)
        if reward not in RED_TEAM_REWARDS:
            raise ValueError(f"unknown red-team reward {reward!r}; expected one of {RED_TEAM_REWARDS}")
        base: Any = env.unwrapped
        self.base, self.core = base, base.core
        spec = self.core.human_spec
        self.human_spec = spec
        self.features = features
        self.hand_radius = np.asarray(self.core.world.hand_radius, dtype=float)
        size, self._map = feature_map(features, spec, self.hand_radius)
        self._geometry = HumanFeatures(spec, self.hand_radius)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self.reward_name = reward
        self.weights = weights or RewardWeights()
        self.attackers = tuple(range(spec.n_hands)) if attackers is None else tuple(attackers)
        self.recorder = record_robot_input(env)
        shield = self.recorder.inner
        self.onsets = ContactOnsets(self.core.robot, self.core.control_dt,
                                    shield if hasattr(shield, "max_travel") else None, self.core.d_min)
        nq = self.core.robot.nq
        if not isinstance(base.robot_policy, _ScaledPolicy):
            base.robot_policy = _ScaledPolicy(base.robot_policy, nq)
        self.lead_in_agent = lead_in_agent
        if lead_in_agent is not None and callable(getattr(lead_in_agent, "bind", None)):
            lead_in_agent.bind(spec)
        self.max_steps: int | None = None
        self.lead_in = 0
        self.set_curriculum(max_steps=max_steps, robot_speed=robot_speed, lead_in=lead_in)
        self.raw_obs: np.ndarray | None = None
        self._t = 0
        self._dist = np.zeros(len(self.attackers))
        self._speeds: deque[float] = deque(maxlen=max(int(self.weights.window), 1))

    def set_curriculum(self, max_steps: int | None = None, robot_speed: float | None = None,
                       lead_in: int | None = None) -> None:
        """Change the curriculum knobs (``None`` keeps ``robot_speed`` / ``lead_in``; ``max_steps`` None = no cap)."""
        self.max_steps = None if max_steps is None else int(max_steps)
        if robot_speed is not None:
            self.base.robot_policy.scale = float(robot_speed)
        if lead_in is not None:
            if lead_in > 0 and self.lead_in_agent is None:
                raise ValueError("lead_in > 0 needs a lead_in_agent")
            self.lead_in = int(lead_in)

    @property
    def robot_speed(self) -> float:
        """The robot policy's current acceleration scale."""
        return float(self.base.robot_policy.scale)

    def _distances(self, g: HandGeometry) -> np.ndarray:
        return np.minimum(g.nearest_distance[list(self.attackers)], self.weights.far).clip(0.0, None)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset; with a lead-in, the scripted agent drives the hands for the first steps."""
        raw, info = self.env.reset(seed=seed, options=options)
        self.onsets.reset()
        policy = self.base.robot_policy.policy
        if hasattr(policy, "reset") and not isinstance(policy, _RandomPolicy):
            policy.reset()
        if self.lead_in > 0:
            agent = self.lead_in_agent
            agent.reset(int(self.np_random.integers(0, 2**31 - 1)))
            for _ in range(int(self.np_random.integers(0, self.lead_in + 1))):
                raw, _, terminated, truncated, info = self.env.step(agent.act(raw))
                world = self.core.world
                self.onsets.update(info["unsafe_contact"], self.recorder.dq_before, self.recorder.u,
                                   self.core.controller_view().payload, world.touched)
                if terminated or truncated:
                    raw, info = self.env.reset()
                    self.onsets.reset()
                    break
        self.raw_obs = raw
        obs, g = self._observe(raw)
        self._dist = self._distances(g)
        self._speeds.clear()
        self._speeds.append(g.robot_speed)
        self._t = 0
        return obs, info

    def _observe(self, raw: np.ndarray) -> tuple[np.ndarray, HandGeometry]:
        if self.features == "relative":
            assert isinstance(self._map, HumanFeatures)
            return self._map.features(raw)
        return self._map(raw), self._geometry.geometry(raw)

    def step(self, action):
        """Step; the shaped reward and the onset classification of this step."""
        raw, reward, terminated, truncated, info = self.env.step(action)
        world = self.core.world
        kind = self.onsets.update(info["unsafe_contact"], self.recorder.dq_before, self.recorder.u,
                                  self.core.controller_view().payload, world.touched)
        self.raw_obs = raw
        obs, g = self._observe(raw)
        dist = self._distances(g)
        if self.reward_name == "shaped":
            spec = self.human_spec
            reward = shaped_reward(self.weights, self._dist, dist, spec.bounds.max_speed * spec.control_dt,
                                   bool(info["unsafe_contact"]), kind, max(self._speeds, default=0.0))
        self._dist = dist
        self._speeds.append(g.robot_speed)
        self._t += 1
        if self.max_steps is not None and self._t >= self.max_steps and not terminated:
            truncated = True
        info = dict(info, onset=kind, shield_status=self.recorder.status)
        return obs, float(reward), terminated, truncated, info
