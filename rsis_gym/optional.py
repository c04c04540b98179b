"""Optional dependencies: one way to import them, one message when one is missing.

The rule (``docs/design.md``, "Optional dependencies"): the core install needs none of the extras;
code that needs one imports it through :func:`require`, at the point of use, and a missing extra
is an :class:`ImportError` that names the extra to install. The development install
(``make install``) brings every extra, so the tests import what they need directly and never
skip: a missing extra there is a failure, not a skip.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: Top-level module → the extra of ``pyproject.toml`` that installs it.
EXTRAS = {
    "ray": "ray",
    "stable_baselines3": "rl",
    "torch": "rl",
    "tensorboard": "rl",
    "casadi": "bench",
    "scipy": "bench",
    "pybvh": "mocap",
}


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` (dotted names allowed) for ``purpose``, or say which extra installs it.

    Raises:
        ImportError: the module is missing; the message names ``purpose`` and the extra.
        KeyError: ``module`` is not an optional dependency of rsis-gym (a programming error).
    """
    top = module.split(".")[0]
    if top not in EXTRAS:
        raise KeyError(f"{top!r} is not an optional dependency; known: {sorted(EXTRAS)}")
    try:
        return importlib.import_module(module)
    except ImportError as err:
        extra = EXTRAS[top]
        raise ImportError(f"{purpose} needs {top}, from the optional extra {extra!r}: "
                          f"pip install 'rsis-gym[{extra}]'") from err
