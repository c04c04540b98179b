"""Rendering set-up: MuJoCo's OpenGL backend (``MUJOCO_GL``), the frame renderer and the camera.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, and without it takes GLFW, which needs
a display. :func:`choose_gl_backend` runs at ``import rsis_gym``, before anything imports MuJoCo:
on Linux with no display (``DISPLAY`` and ``WAYLAND_DISPLAY`` unset) and ``MUJOCO_GL`` unset it sets
``MUJOCO_GL=egl`` if libEGL loads, else ``osmesa`` if libOSMesa does, and the first frame says so
once. A backend that still cannot render raises :class:`RSISRenderError` naming ``MUJOCO_GL``.

The camera options are those of Gymnasium v5's ``MujocoEnv`` (``camera_id``, ``camera_name``,
``default_camera_config``), checked against the model (:func:`view_camera`).
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover - mujoco must not be imported before choose_gl_backend runs
    import mujoco

_LOG = logging.getLogger(__name__)

#: Headless backends in the order they are tried, with the shared libraries each needs.
HEADLESS_BACKENDS = {"egl": ("libEGL.so.1", "libEGL.so"), "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6",
                                                                      "libOSMesa.so")}

_chosen: str | None = None  # the MUJOCO_GL value choose_gl_backend set, announced with the first frame
_too_late = False  # MuJoCo was imported before rsis_gym, with MUJOCO_GL unset and no display
_announced = False


class RSISRenderError(RuntimeError):
    """No OpenGL context for ``"rgb_array"`` frames; the message names ``MUJOCO_GL`` and what to set."""


def _loads(library: str) -> bool:
    try:
        ctypes.CDLL(library)
    except OSError:
        return False
    return True


def headless(environ: Mapping[str, str], platform: str) -> bool:
    """Linux without a display server to open a GLFW window on."""
    return platform.startswith("linux") and not (environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def headless_backend(environ: Mapping[str, str], platform: str, loads: Callable[[str], bool] = _loads) -> str | None:
    """The ``MUJOCO_GL`` to set for a machine without a display, or ``None`` if none should be set.

    ``egl`` if libEGL loads, else ``osmesa`` if libOSMesa does (only the one ``PYOPENGL_PLATFORM``
    names, if it is set: MuJoCo's backends require it to match). ``None`` where ``MUJOCO_GL`` is
    set, a display exists, or no library loads.
    """
    if environ.get("MUJOCO_GL") or not headless(environ, platform):
        return None
    preferred = environ.get("PYOPENGL_PLATFORM", "").lower()
    if preferred and preferred not in HEADLESS_BACKENDS:
        return None
    for name in [preferred] if preferred else list(HEADLESS_BACKENDS):
        if any(loads(lib) for lib in HEADLESS_BACKENDS[name]):
            return name
    return None


def choose_gl_backend() -> str | None:
    """Set this process's ``MUJOCO_GL`` to :func:`headless_backend`'s choice; returns the value set, or ``None``.

    Too late once MuJoCo is imported (it read the variable then): nothing is set, and
    :func:`frame_renderer`'s error says what to do instead.
    """
    global _chosen, _too_late
    name = headless_backend(os.environ, sys.platform)
    if name is None:
        return None
    if "mujoco" in sys.modules:
        _too_late = True
        return None
    os.environ["MUJOCO_GL"] = _chosen = name
    return name


def frame_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` of ``width`` × ``height`` pixels; the model's offscreen buffer grows to fit.

    Raises:
        RSISRenderError: no OpenGL context could be made; the message says which ``MUJOCO_GL`` to set.
    """
    import mujoco

    # As Gymnasium's MujocoEnv: grow the offscreen framebuffer to the frame, never shrink it.
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # GLFW without a display, a missing library, a failed EGL device, ...
        raise RSISRenderError(_failure_message(err)) from err
    global _announced
    if _chosen is not None and not _announced:
        _announced = True
        _LOG.warning("rsis-gym: no display and MUJOCO_GL unset, so rendering headless with MUJOCO_GL=%s "
                     "(set MUJOCO_GL to choose the backend)", _chosen)
    return renderer


def _failure_message(err: BaseException) -> str:
    value = os.environ.get("MUJOCO_GL")
    what = f"MuJoCo could not create an OpenGL context for rendering (MUJOCO_GL={value!r}): {err}."
    if _too_late:
        return (f"{what} There is no display and mujoco was imported before rsis_gym, with MUJOCO_GL unset, so it "
                "chose GLFW; set MUJOCO_GL=egl (or osmesa) in the environment before Python starts.")
    if value == "egl":
        return f"{what} Try MUJOCO_GL=osmesa (needs libOSMesa, e.g. apt install libosmesa6), or run with a display."
    if not value and headless(os.environ, sys.platform):
        return (f"{what} There is no display and neither libEGL nor libOSMesa loads: install one (e.g. apt install "
                "libegl1 or libosmesa6) and set MUJOCO_GL=egl or MUJOCO_GL=osmesa.")
    return f"{what} Set MUJOCO_GL to a backend this machine has: egl, osmesa, or glfw with a display."


#: ``mujoco.MjvCamera`` fields ``default_camera_config`` may set, with their kind (Gymnasium v5's argument).
CAMERA_FIELDS = {"distance": "positive", "azimuth": "real", "elevation": "real", "lookat": "vector",
                 "trackbodyid": "body"}


def view_camera(model: mujoco.MjModel, camera_id: int | None, camera_name: str | None,
                default_camera_config: Mapping[str, Any] | None, default: mujoco.MjvCamera,
                error: type[Exception]) -> int | mujoco.MjvCamera:
    """The camera frames are rendered from, as Gymnasium v5's ``MujocoEnv`` means its arguments.

    ``camera_name`` or ``camera_id`` ≥ 0 select a camera of the model (a fixed view); otherwise the
    free camera ``default``, with the fields of ``default_camera_config`` set on it (in place). The options'
    types are checked by :func:`rsis_gym.options.read_options`; here, against the model.

    Raises:
        error: an unknown camera name, a camera id out of range, or a ``trackbodyid`` that is no body.
    """
    names = [model.camera(i).name for i in range(model.ncam)]
    if camera_name is not None:
        if camera_name not in names:
            raise error(f"unknown camera_name {camera_name!r}; the model's cameras are {names}")
        return names.index(camera_name)
    if camera_id is not None and camera_id >= 0:
        if camera_id >= model.ncam:
            raise error(f"camera_id must be -1 (the free camera) or in [0, {model.ncam}) (cameras {names}), "
                        f"got {camera_id}")
        return camera_id
    for key, value in (default_camera_config or {}).items():
        if key == "trackbodyid" and not -1 <= value < model.nbody:
            raise error(f"default_camera_config['trackbodyid'] must be -1 or a body id in [0, {model.nbody}), "
                        f"got {value}")
        if key == "lookat":
            default.lookat[:] = value
        else:
            setattr(default, key, value)
    return default
