"""A human driven by a trained stable-baselines3 policy (``make_human("learned", path=...)``).

Policies are trained through the human's Gymnasium view (``rsis/*Human-v0``, fixed robot
policy; see ``scripts/train_human.py``), so their observation is the human observation of
:mod:`rsis_gym.core` and their action the normalised hand accelerations. ``train_human.py``
writes a sidecar ``<model>.json`` next to ``<model>.zip`` (algorithm, task, robot policy, shield,
timesteps, seed, evaluation); :class:`LearnedHuman` reads the algorithm and task from it when
present.

At ``bind`` the policy's spaces are checked against the env's: the observation must be a Box of
the human observation's shape and the action a ``Box(−1, 1, (3·n_hands,))``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import HumanAgent

#: SB3 algorithms a learned human may be saved with.
ALGORITHMS = ("PPO", "A2C", "SAC", "TD3", "DDPG")


class LearnedHumanError(ValueError):
    """A learned-human model that cannot drive the env's human."""


class LearnedHumanSpaceError(LearnedHumanError):
    """The policy's observation or action space does not match the env's human spaces."""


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


class LearnedHuman(HumanAgent):
    """A human agent that acts with a saved SB3 policy.

    Args:
        path: the model file (``.zip``, the suffix may be omitted).
        model: an SB3 model object instead of ``path`` (anything with ``predict`` and
            ``observation_space`` / ``action_space``).
        algorithm: SB3 algorithm class name; default: from the sidecar, else ``"PPO"``.
        deterministic: act with the policy's mode instead of sampling.
        strict: require the sidecar's task (if any) to be the env's task.
        device: torch device to load on.

    Raises:
        ValueError: neither or both of ``path`` and ``model``; an unknown ``algorithm``.
        FileNotFoundError: no model at ``path``.
        LearnedHumanError: the file is not a loadable SB3 model.
        LearnedHumanSpaceError: (at ``bind``) the spaces do not match the env's.
    """

    def __init__(self, path: str | Path | None = None, model: Any = None, algorithm: str | None = None,
                 deterministic: bool = True, strict: bool = True, device: str = "cpu"):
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

    def bind(self, spec) -> None:
        """Check the policy's spaces (and the sidecar's task) against the env's human."""
        import gymnasium as gym

        obs_shape = (max(s.stop for s in spec.layout.values()),)
        act_shape = (3 * spec.n_hands,)
        where = f"the policy{'' if self.path is None else f' at {self.path}'}"
        obs_space, act_space = self.model.observation_space, self.model.action_space
        if not isinstance(obs_space, gym.spaces.Box) or obs_space.shape != obs_shape:
            raise LearnedHumanSpaceError(
                f"{where} observes {_describe(obs_space)}, the env's human observation is Box{obs_shape} "
                f"(task {spec.task!r}); train it on rsis/...Human-v0 of the same task"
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

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action for ``obs``, clipped to [−1, 1]."""
        self._require_spec()
        action, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=self.deterministic)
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
