"""The options of an rsis env, each checked once, here (``gym.make(id, **options)``, ``parallel_env``).

A wrong value raises :class:`RSISOptionError` naming the option and what it takes; nothing is
coerced (``True`` is not 1 s, ``"0.1"`` is not 0.1 m, ``"no"`` is not a flag) and nothing falsy
silently means "default": only an absent option or ``None`` (for ``human_bounds``,
``perception``, ``render_mode`` and the camera options) does. The render options are Gymnasium
v5 ``MujocoEnv``'s (``width``, ``height``, ``camera_id``, ``camera_name``, ``default_camera_config``);
the camera's are checked against the model by :func:`rsis_gym.rendering.view_camera`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

from rsis_gym import checks, rendering
from rsis_gym.perception import PerceptionConfig
from rsis_gym.state import HumanBounds

if TYPE_CHECKING:  # pragma: no cover
    from rsis_gym.tasks.base import TaskConfig

HUMAN_REWARDS = ("cooperative", "indifferent", "adversarial")
RENDER_MODES = ("rgb_array", "human")
#: Values of ``human_model``: the paper's two hand spheres, or the articulated body (rsis_gym.human_body).
HUMAN_MODELS = ("hands", "body")
#: Largest frame side in pixels (OpenGL's usual bound on an offscreen framebuffer).
MAX_FRAME_SIZE = 16384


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
        width, height: ``"rgb_array"`` frame size in pixels, in [1, :data:`MAX_FRAME_SIZE`].
        camera_id: ``None``, -1 (the free camera) or the id of a camera of the model.
        camera_name: ``None`` or the name of a camera of the model (not with ``camera_id``).
        default_camera_config: ``None`` or fields of the free camera to set
            (:data:`rsis_gym.rendering.CAMERA_FIELDS`), not with a model camera.
        human_model: one of :data:`HUMAN_MODELS` (default ``"hands"``).
        body_stance: how much closer to the robot than across the table the body stands [m],
            ≥ 0 (``human_model="body"`` only; default 0: 0.18 m behind the table edge). A red-team
            setting: the arms then reach over the table into the arm's workspace (the drawn legs
            pass through the table top; they are no part). The world refuses a stance from which
            an arm could reach into the keep-out cylinder around the robot's base.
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
    width: int
    height: int
    camera_id: int | None
    camera_name: str | None
    default_camera_config: dict[str, Any] | None
    human_model: str = "hands"
    body_stance: float = 0.0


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
    body_stance = checks.real_number(get("body_stance", 0.0), "body_stance", err, minimum=0.0, unit=" m")
    if body_stance and human_model != "body":
        raise err(f"body_stance={body_stance} needs human_model='body'")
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
        width=checks.integer(get("width", 640), "width", err, minimum=1, maximum=MAX_FRAME_SIZE),
        height=checks.integer(get("height", 480), "height", err, minimum=1, maximum=MAX_FRAME_SIZE),
        **_camera_options(get("camera_id", None), get("camera_name", None), get("default_camera_config", None)),
        human_model=human_model,
        body_stance=body_stance,
    )


def _camera_options(camera_id: Any, camera_name: Any, config: Any) -> dict[str, Any]:
    """The checked camera options (their types; the model's cameras and bodies are checked on build)."""
    err = RSISOptionError
    if camera_id is not None:
        camera_id = checks.integer(camera_id, "camera_id", err, minimum=-1)
    if camera_name is not None and not isinstance(camera_name, str):
        raise err(f"camera_name must be None or a camera's name (str), got {camera_name!r} "
                  f"({type(camera_name).__name__})")
    if camera_name is not None and camera_id is not None:
        raise err(f"give camera_name or camera_id, not both (got {camera_name!r} and {camera_id})")
    if config is None:
        return {"camera_id": camera_id, "camera_name": camera_name, "default_camera_config": None}
    if not isinstance(config, dict):
        raise err(f"default_camera_config must be None or a dict, got {config!r} ({type(config).__name__})")
    fields_ = rendering.CAMERA_FIELDS
    unknown = sorted(set(config) - set(fields_), key=str)
    if unknown:
        raise err(f"default_camera_config: unknown field(s) {unknown}; expected any of {list(fields_)}")
    if camera_name is not None or (camera_id is not None and camera_id >= 0):
        raise err("default_camera_config sets the free camera; it has no effect with camera_name or a camera_id ≥ 0")
    checked: dict[str, Any] = {}
    for key, value in config.items():
        name, kind = f"default_camera_config[{key!r}]", fields_[key]
        if kind == "vector":
            checked[key] = tuple(checks.finite_array(value, (3,), name, err))
        elif kind == "body":
            checked[key] = checks.integer(value, name, err, minimum=-1)
        else:
            checked[key] = (checks.real_number(value, name, err, minimum=0.0, strict=True, unit=" m")
                            if kind == "positive" else checks.real_number(value, name, err))
    return {"camera_id": camera_id, "camera_name": camera_name, "default_camera_config": checked}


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
