"""Human agents for rsis-gym: scripted, replayed, interactive (teleop), learned and adversarial humans.

``make_human(name, **options)`` builds a registered agent; any object with ``reset(seed)`` and
``act(obs)`` works as a human too (``bind(spec)`` is optional).
"""

from __future__ import annotations

from agents.adversarial import ADVERSARIES, AdversarialHuman
from agents.adversarial import MODES as ADVERSARY_MODES
from agents.base import HumanAgent
from agents.learned import LearnedHuman, LearnedHumanError, LearnedHumanSpaceError
from agents.recording import (
    RecordHuman,
    Recording,
    RecordingError,
    RecordingFormatError,
    RecordingMismatchError,
    RecordingTooLargeError,
    data_path,
    load_recording,
)
from agents.replay import ReplayHuman
from agents.scripted import ApproachHuman, HandoverHuman, RandomHuman, ReachHuman, WaypointHuman
from agents.teleop import KeyboardTeleop, TeleopHuman

#: Registered human agents by name.
HUMANS: dict[str, type[HumanAgent]] = {
    "waypoints": WaypointHuman,
    "random": RandomHuman,
    "approach": ApproachHuman,
    "reach": ReachHuman,
    "handover": HandoverHuman,
    "replay": ReplayHuman,
    "learned": LearnedHuman,
    # The red team (scripts/red_team.py): "adversary" takes mode=..., "adversary-<mode>" fixes it.
    "adversary": AdversarialHuman,
    **{f"adversary-{mode}": cls for mode, cls in ADVERSARIES.items()},
}

#: Names of the adversarial humans, one per mode (see :mod:`agents.adversarial`).
ADVERSARY_NAMES = tuple(f"adversary-{mode}" for mode in ADVERSARY_MODES)


class UnknownHumanError(KeyError):
    """A human name that is not registered."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0])


def make_human(name: str, **options) -> HumanAgent:
    """The registered human agent ``name`` built with ``options``."""
    if name not in HUMANS:
        raise UnknownHumanError(f"unknown human {name!r}; expected one of {sorted(HUMANS)}")
    return HUMANS[name](**options)


def register_human(name: str, cls: type) -> None:
    """Register a human agent class under ``name`` (for ``gym.make(..., human=name)``)."""
    HUMANS[name] = cls


__all__ = ["ADVERSARIES", "ADVERSARY_MODES", "ADVERSARY_NAMES", "AdversarialHuman",
           "HUMANS", "ApproachHuman", "HandoverHuman", "HumanAgent", "RandomHuman", "ReachHuman", "UnknownHumanError",
           "WaypointHuman", "make_human", "register_human",
           "KeyboardTeleop", "LearnedHuman", "LearnedHumanError", "LearnedHumanSpaceError", "RecordHuman", "Recording",
           "RecordingError", "RecordingFormatError", "RecordingMismatchError", "RecordingTooLargeError",
           "ReplayHuman", "TeleopHuman", "data_path", "load_recording"]
