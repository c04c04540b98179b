"""The options of an rsis env, each checked once, here (``gym.make(id, **options)``, ``parallel_env``).

A wrong value raises :class:`RSISOptionError` naming the option and what it takes; nothing is
coerced (``True`` is not 1 s, ``"0.1"`` is not 0.1 m, ``"no"`` is not a flag) and nothing falsy
silently means "default": only an absent option or ``None`` (for ``human_bounds``,
``perception``, ``render_mode``) does.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

from rsis_gym import checks
from rsis_gym.perception import PerceptionConfig
from rsis_gym.state import HumanBounds

if TYPE_CHECKING:  # pragma: no cover
    from rsis_gym.tasks.base import TaskConfig

HUMAN_REWARDS = ("cooperative", "indifferent", "adversarial")
RENDER_MODES = ("rgb_array", "human")
#: Values of ``human_model``: the paper's two hand spheres, or the articulated body (rsis_gym.human_body).
HUMAN_MODELS = ("hands", "body")


class RSISOptionError(ValueError):
    """An unknown or invalid option of an rsis environment."""


@dataclass(frozen=True)
class EnvOptions:
    """The checked options of :class:`rsis_gym.core.RSISParallelEnv` (defaults in :func:`read_options`).

    Attributes:
        control_dt: control period t_s in [s], > 0 (a multiple of the physics timestep; the
            world checks that).
        d_min: minimum distance in [m], ≥ 0, for the ``violation`` info key.
        human_bounds: the human-motion bounds.
        perception: the perception model's settings.
        human_reward: one of :data:`HUMAN_REWARDS`.
        max_episode_steps: truncation length in control periods, ≥ 1.
        terminate_on_collision: end the episode on a robot–human contact.
        human_substeps: hand-pose refreshes per control period, ≥ 1.
        render_mode: ``None`` or one of :data:`RENDER_MODES`.
        render_width, render_height: frame size in pixels, ≥ 1.
        human_model: one of :data:`HUMAN_MODELS` (default ``"hands"``).
    """

    control_dt: float
    d_min: float
    human_bounds: HumanBounds
    perception: PerceptionConfig
    human_reward: str
    max_episode_steps: int
    terminate_on_collision: bool
    human_substeps: int
    render_mode: str | None
    render_width: int
    render_height: int
    human_model: str = "hands"


#: Every option name an rsis env accepts.
OPTIONS = tuple(f.name for f in fields(EnvOptions))


def check_options(options: dict[str, Any]) -> None:
    """Raise :class:`RSISOptionError` for an option name rsis envs do not accept."""
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise RSISOptionError(f"unknown option(s) {unknown}; expected any of {list(OPTIONS)}")


def read_options(options: dict[str, Any], config: TaskConfig) -> EnvOptions:
    """The checked :class:`EnvOptions` of ``options``; absent ones take the defaults of ``config``'s task.

    Raises:
        RSISOptionError: an unknown option, or a value of the wrong type or out of range.
    """
    check_options(options)
    err = RSISOptionError

    def get(name: str, default: Any) -> Any:
        return options.get(name, default)

    render_mode = get("render_mode", None)
    if render_mode is not None and (not isinstance(render_mode, str) or render_mode not in RENDER_MODES):
        raise err(f"unknown render_mode {render_mode!r}; expected None or one of {list(RENDER_MODES)}")
    human_model = get("human_model", "hands")
    if not isinstance(human_model, str) or human_model not in HUMAN_MODELS:
        raise err(f"unknown human_model {human_model!r}; expected one of {list(HUMAN_MODELS)}")
    if human_model == "body" and config.planar:
        raise err("human_model='body' needs a 3-D task; the planar arm's task moves the hands in its plane "
                  "(use human_model='hands')")
    human_reward = get("human_reward", "indifferent")
    if not isinstance(human_reward, str) or human_reward not in HUMAN_REWARDS:
        raise err(f"unknown human_reward {human_reward!r}; expected one of {HUMAN_REWARDS}")
    return EnvOptions(
        control_dt=checks.real_number(get("control_dt", 0.05), "control_dt", err, minimum=0.0, strict=True,
                                      unit=" s"),
        d_min=checks.real_number(get("d_min", config.d_min), "d_min", err, minimum=0.0, unit=" m"),
        human_bounds=_value_object("human_bounds", get("human_bounds", None), config.bounds),
        perception=_value_object("perception", get("perception", None), PerceptionConfig()),
        human_reward=human_reward,
        max_episode_steps=checks.integer(get("max_episode_steps", config.max_episode_steps), "max_episode_steps",
                                         err, minimum=1),
        terminate_on_collision=checks.flag(get("terminate_on_collision", False), "terminate_on_collision", err),
        human_substeps=checks.integer(get("human_substeps", 5), "human_substeps", err, minimum=1),
        render_mode=render_mode,
        render_width=checks.integer(get("render_width", 640), "render_width", err, minimum=1),
        render_height=checks.integer(get("render_height", 480), "render_height", err, minimum=1),
        human_model=human_model,
    )


def _value_object(name: str, value: Any, default: Any) -> Any:
    """``None`` → ``default``; an instance of its class as given; a dict overrides some of its fields."""
    cls = type(default)
    if value is None:
        return default
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise RSISOptionError(
            f"{name} must be None, a {cls.__name__} or a dict of its fields, got {value!r} ({type(value).__name__})"
        )
    known = [f.name for f in fields(cls)]
    unknown = sorted(set(value) - set(known), key=str)
    if unknown:
        raise RSISOptionError(f"{name}: unknown field(s) {unknown}; {cls.__name__} has {known}")
    try:
        return replace(default, **value)
    except ValueError as error:  # the class's own check names the field
        message = str(error)
        raise RSISOptionError(message if message.startswith(name) else f"{name}: {message}") from error
