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
from rsis_gym import human_registry

#: Registered human agents by name (the registry of :mod:`rsis_gym.human_registry`, where
#: ``gym.make(..., human=name)`` looks names up): name → ``"module:Class"`` entry point or class.
HUMANS = human_registry.HUMANS

#: Names of the adversarial humans, one per mode (see :mod:`agents.adversarial`).
ADVERSARY_NAMES = tuple(f"adversary-{mode}" for mode in ADVERSARY_MODES)

UnknownHumanError = human_registry.UnknownHumanError
#: ``make_human(name, **options)``: the registered human agent ``name`` built with ``options``.
make_human = human_registry.make_human
#: ``register_human(name, entry_point)``: ``"module:Class"`` or the class, for ``gym.make(..., human=name)``.
register_human = human_registry.register_human

__all__ = ["ADVERSARIES", "ADVERSARY_MODES", "ADVERSARY_NAMES", "AdversarialHuman",
           "HUMANS", "ApproachHuman", "HandoverHuman", "HumanAgent", "RandomHuman", "ReachHuman", "UnknownHumanError",
           "WaypointHuman", "make_human", "register_human",
           "KeyboardTeleop", "LearnedHuman", "LearnedHumanError", "LearnedHumanSpaceError", "RecordHuman", "Recording",
           "RecordingError", "RecordingFormatError", "RecordingMismatchError", "RecordingTooLargeError",
           "ReplayHuman", "TeleopHuman", "data_path", "load_recording"]
