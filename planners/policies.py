"""Robot policies by name: the one registry the scripts, the evaluation grid and the human trainer use.

Every policy answers SB3's ``predict(obs, state=None, episode_start=None, deterministic=True)
-> (action, state)`` on the robot's action (docs/design.md, "Policies"). A spec is a registered
name or a prefixed path:

=======================  ==========================================================================
spec                     policy
=======================  ==========================================================================
``zero`` (``hold``)      :class:`ZeroPolicy`: zero joint acceleration (the robot coasts), suction off
``random``               :class:`RandomPolicy`: uniform samples of the robot's action space
``expert``               the task's scripted reference: :class:`planners.expert.PickPlaceExpert` on
                         pick-and-place, :class:`planners.expert.NeutralPD` on neutral hold
``neutral-pd``           :class:`planners.expert.NeutralPD` (any task with a neutral pose)
``rsis``                 :class:`planners.RSISPolicy`, the CFS + SSA parallel planner (pick-and-place)
``sb3:PATH``             a saved stable-baselines3 model (:func:`load_sb3`)
``residual:BASE:PATH``   an SB3 residual policy over the base ``BASE``; the env must be a
                         :class:`planners.residual.ResidualAction` over ``BASE``
=======================  ==========================================================================

A policy is built for an env of either view (``rsis/*-v0`` or ``rsis/*Human-v0``): it acts on
``env.unwrapped.core.action_space("robot")``. :func:`register_robot_policy` adds a name.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: SB3 algorithms :func:`load_sb3` tries, in this order.
SB3_ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG")


class PolicySpecError(ValueError):
    """A policy spec that names no policy, or one that does not fit the env."""


def _robot_space(env: Any):
    return env.unwrapped.core.action_space("robot")


class ZeroPolicy:
    """Zero joint acceleration (the robot keeps its velocity; from rest it holds still), suction off."""

    def __init__(self, env: Any):
        core = env.unwrapped.core
        self.action = np.zeros(_robot_space(env).shape, dtype=np.float32)
        if core.has_suction:
            self.action[-1] = -1.0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """The zero action."""
        return self.action.copy(), state


class RandomPolicy:
    """Uniform samples of the robot's action space, from its own copy (seeded by :meth:`seed`)."""

    def __init__(self, env: Any):
        self.space = copy.deepcopy(_robot_space(env))

    def seed(self, seed: int | None) -> None:
        """Reseed the sampler (evaluations give every episode its own seed)."""
        self.space.seed(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """A uniform sample of the action space."""
        return self.space.sample(), state


def _expert(env: Any) -> Any:
    from planners.expert import NeutralPD, PickPlaceExpert

    experts = {"neutral_hold": NeutralPD, "pick_place": PickPlaceExpert}
    task = env.unwrapped.core.task_name
    if task not in experts:
        raise PolicySpecError(f"no expert policy for task {task!r}; experts exist for {sorted(experts)}")
    return experts[task](env)


def _neutral_pd(env: Any) -> Any:
    from planners.expert import NeutralPD

    return NeutralPD(env)


def _rsis(env: Any, **options: Any) -> Any:
    from planners.rsis_policy import RSISPolicy

    return RSISPolicy(env, **options)


#: Registered robot policies: name → ``factory(env, **options)``.
ROBOT_POLICIES: dict[str, Callable[..., Any]] = {
    "zero": ZeroPolicy,
    "hold": ZeroPolicy,
    "random": RandomPolicy,
    "expert": _expert,
    "neutral-pd": _neutral_pd,
    "rsis": _rsis,
}
#: Spec forms with a path (see the module docstring).
PATH_SPECS = ("sb3:PATH", "residual:BASE:PATH")
#: Base policies of a residual policy (:class:`planners.residual.ResidualAction`).
RESIDUAL_BASES = ("expert", "rsis", "zero")


def register_robot_policy(name: str, factory: Callable[..., Any]) -> None:
    """Register ``factory(env, **options) -> policy`` under ``name`` (an existing name is replaced)."""
    if not isinstance(name, str) or not name or ":" in name:
        raise TypeError(f"a policy name is a non-empty string without ':', got {name!r}")
    if not callable(factory):
        raise TypeError(f"factory must be callable, got {type(factory).__name__}")
    ROBOT_POLICIES[name] = factory


def policy_names() -> tuple[str, ...]:
    """Every accepted spec form: the registered names, then :data:`PATH_SPECS`."""
    return (*ROBOT_POLICIES, *PATH_SPECS)


def parse_residual(spec: str) -> tuple[str, str]:
    """``(base, path)`` of a ``residual:BASE:PATH`` spec.

    Raises:
        PolicySpecError: not of that form, or ``BASE`` not in :data:`RESIDUAL_BASES`.
    """
    _, _, rest = spec.partition(":")
    base, sep, path = rest.partition(":")
    if not sep or not path:
        raise PolicySpecError(f"a residual policy is residual:BASE:PATH, got {spec!r}")
    if base not in RESIDUAL_BASES:
        raise PolicySpecError(f"unknown residual base {base!r} in {spec!r}; expected one of {RESIDUAL_BASES}")
    return base, path


def check_spec(spec: str) -> None:
    """Raise :class:`PolicySpecError` unless ``spec`` has an accepted form (nothing is built or loaded)."""
    if spec.startswith("residual:"):
        parse_residual(spec)
    elif not (spec in ROBOT_POLICIES or (spec.startswith("sb3:") and len(spec) > 4)):
        raise PolicySpecError(f"unknown policy {spec!r}; expected one of {policy_names()}")


def load_sb3(path: str | Path, algorithms: tuple[str, ...] = SB3_ALGOS):
    """Load an SB3 model from ``path`` (``.zip`` optional), trying ``algorithms`` in turn.

    Only load model files you trust: SB3 zips are unpickled and can execute code (warned once,
    :func:`agents.learned.warn_model_trust`).

    Raises:
        FileNotFoundError: no file at ``path``.
        PolicySpecError: it loads as none of ``algorithms``.
    """
    import stable_baselines3

    from agents.learned import warn_model_trust

    path = Path(path)
    if not path.is_file() and path.with_suffix(".zip").is_file():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"no saved SB3 model at {path}")
    warn_model_trust(path)
    errors = []
    for name in algorithms:
        try:
            return getattr(stable_baselines3, name).load(str(path), device="cpu")
        except Exception as exc:  # noqa: BLE001 - the next algorithm may fit
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    raise PolicySpecError(f"{path} loads as none of {algorithms}:\n  " + "\n  ".join(errors))


def _sb3_policy(path: str, env: Any, models: dict | None) -> Any:
    models = {} if models is None else models
    if path not in models:
        models[path] = load_sb3(path)
    model = models[path]
    if model.observation_space.shape != env.observation_space.shape or \
            model.action_space.shape != env.action_space.shape:
        raise PolicySpecError(
            f"{path} observes {model.observation_space.shape} and acts {model.action_space.shape}; the env "
            f"observes {env.observation_space.shape} and acts {env.action_space.shape} "
            f"(task {env.unwrapped.core.task_name!r})"
        )
    return model


def make_robot_policy(spec: str, env: Any, models: dict | None = None, seed: int | None = None,
                      **options: Any) -> Any:
    """The robot policy ``spec`` (module docstring) bound to ``env``.

    Args:
        spec: a registered name, ``sb3:PATH`` or ``residual:BASE:PATH``.
        env: the env whose robot the policy drives (the outermost, possibly shielded env).
        models: SB3 models by path, filled as they load (a cache across calls).
        seed: seeds a policy that has randomness (a ``seed(seed)`` method, e.g. ``"random"``).
        **options: keyword arguments of the registered factory (e.g. ``RSISPolicy``'s options).

    Raises:
        PolicySpecError: an unknown spec, a policy the env's task has none of, a residual spec
            without its :class:`~planners.residual.ResidualAction`, or an SB3 model whose spaces
            differ from the env's.
        FileNotFoundError: no model file at the spec's path.
    """
    if spec.startswith("sb3:"):
        return _sb3_policy(spec[4:], env, models)
    if spec.startswith("residual:"):
        from planners.residual import ResidualAction

        base, path = parse_residual(spec)
        if not isinstance(env, ResidualAction) or env.base_name != base:
            raise PolicySpecError(f"{spec!r} needs the env wrapped in ResidualAction over {base!r} "
                                  f"(make_env(..., residual={base!r}))")
        return _sb3_policy(path, env, models)
    check_spec(spec)
    policy = ROBOT_POLICIES[spec](env, **options)
    if seed is not None and callable(getattr(policy, "seed", None)):
        policy.seed(seed)
    return policy
