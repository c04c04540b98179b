"""Human agents by name, as string entry points (``"agents.scripted:WaypointHuman"``).

``gym.make(id, human="waypoints")`` resolves the name here. An entry names its class the way
``gym.register(entry_point="pkg.module:Class")`` does, so ``rsis_gym`` imports the module that
defines a human only when that human is built, and never imports the packages above it
(docs/design.md, "Layering"). :func:`register_human` adds a user's own human.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

#: The adversarial humans' modes (:data:`agents.adversarial.MODES`), one registered name
#: ``"adversary-<mode>"`` each, built by the class ``<Mode>Adversary`` of :mod:`agents.adversarial`.
ADVERSARY_MODES = ("nearest", "elbow", "tool", "fastest", "below", "lunge", "pin", "ram", "pincer")

#: Registered human agents: name → entry point (``"module:attribute"``) or a class / factory.
HUMANS: dict[str, str | Callable[..., Any]] = {
    "waypoints": "agents.scripted:WaypointHuman",
    "random": "agents.scripted:RandomHuman",
    "approach": "agents.scripted:ApproachHuman",
    "reach": "agents.scripted:ReachHuman",
    "handover": "agents.scripted:HandoverHuman",
    "replay": "agents.replay:ReplayHuman",
    "learned": "agents.learned:LearnedHuman",
    # The red team (scripts/red_team.py): "adversary" takes mode=..., "adversary-<mode>" fixes it.
    "adversary": "agents.adversarial:AdversarialHuman",
    **{f"adversary-{mode}": f"agents.adversarial:{mode.capitalize()}Adversary" for mode in ADVERSARY_MODES},
}


class UnknownHumanError(KeyError):
    """A human name that is not registered."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0])


class EntryPointError(ImportError):
    """An entry point that is not ``"module:attribute"`` or names nothing importable."""


def load_entry_point(entry_point: str) -> Any:
    """The object ``"package.module:attribute"`` names (imported on demand).

    Raises:
        EntryPointError: ``entry_point`` is not of that form, its module does not import, or the
            module has no such attribute.
    """
    module_name, sep, attribute = entry_point.partition(":")
    if not sep or not module_name or not attribute:
        raise EntryPointError(f"an entry point is 'package.module:attribute', got {entry_point!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise EntryPointError(f"entry point {entry_point!r}: cannot import {module_name!r}: {err}") from err
    try:
        return getattr(module, attribute)
    except AttributeError as err:
        raise EntryPointError(f"entry point {entry_point!r}: {module_name} has no attribute {attribute!r}") from err


def register_human(name: str, entry_point: str | Callable[..., Any]) -> None:
    """Register a human agent under ``name`` (for ``gym.make(..., human=name)`` and :func:`make_human`).

    Args:
        name: the registered name (an existing one is replaced).
        entry_point: ``"package.module:Class"`` (imported when the human is first built) or the
            class (or any factory) itself; ``entry_point(**options)`` must return an object with
            ``reset(seed)`` and ``act(obs)``.

    Raises:
        TypeError: ``name`` is not a non-empty string, or ``entry_point`` neither a string nor callable.
    """
    if not isinstance(name, str) or not name:
        raise TypeError(f"a human name is a non-empty string, got {name!r}")
    if not (isinstance(entry_point, str) or callable(entry_point)):
        raise TypeError(f"entry_point must be 'module:Class' or a class, got {type(entry_point).__name__}")
    HUMANS[name] = entry_point


def human_class(name: str) -> Callable[..., Any]:
    """The class (or factory) registered as ``name``.

    Raises:
        UnknownHumanError: ``name`` is not registered (the message lists the registered names).
    """
    if name not in HUMANS:
        raise UnknownHumanError(f"unknown human {name!r}; expected one of {sorted(HUMANS)}")
    entry = HUMANS[name]
    return load_entry_point(entry) if isinstance(entry, str) else entry


def make_human(name: str, **options: Any) -> Any:
    """The registered human agent ``name`` built with ``options``."""
    return human_class(name)(**options)
