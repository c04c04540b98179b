"""A person moves the hands with the keyboard: the human-in-the-loop platform (paper Section VI-A).

The paper's platform captures a subject with a Kinect while the robot runs in simulation; here
the subject drives the two hands from MuJoCo's interactive viewer (``scripts/teleop.py`` passes
:meth:`TeleopHuman.press` as ``mujoco.viewer.launch_passive(..., key_callback=...)``). The
viewer reports key *presses* only (GLFW key codes, repeated while a key is held), so each press
moves the active hand's **target** by ``step`` metres and the hand follows the target with the
scripted PD law (:meth:`agents.base.HumanAgent.toward`) at the selected speed, within the
world's bounds. The key handling is a plain state machine (:class:`KeyboardTeleop`) that can be
driven without a display.

Default keys (chosen to avoid the viewer's own shortcuts; numpad keys mirror them):

==========================  ============================================================
key                         command
==========================  ============================================================
↑ / ↓  (numpad 8 / 2)       target +x / −x (world frame)
← / →  (numpad 4 / 6)       target +y / −y
Page Up / Page Down (9/3)   target +z / −z (ignored on planar tasks)
Home (numpad 5)             switch the active hand (left ↔ right)
Insert / Delete (+ / −)     faster / slower (cycles through ``speed_levels``)
End (numpad 0)              hold: the active hand's target becomes its current position
numpad 7                    home: the active hand's target returns to its start
==========================  ============================================================
"""

from __future__ import annotations

import queue
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.base import HumanAgent
from rsis_gym.human import HandDynamics

#: GLFW key codes (what ``mujoco.viewer``'s ``key_callback`` receives) by name.
KEY_CODES: dict[str, int] = {
    "SPACE": 32, "ENTER": 257, "TAB": 258, "BACKSPACE": 259, "INSERT": 260, "DELETE": 261,
    "RIGHT": 262, "LEFT": 263, "DOWN": 264, "UP": 265, "PAGE_UP": 266, "PAGE_DOWN": 267,
    "HOME": 268, "END": 269,
    **{f"KP_{i}": 320 + i for i in range(10)},
    "KP_DECIMAL": 330, "KP_DIVIDE": 331, "KP_MULTIPLY": 332, "KP_SUBTRACT": 333, "KP_ADD": 334,
    "KP_ENTER": 335,
    **{chr(c): c for c in range(ord("A"), ord("Z") + 1)},
    **{str(i): 48 + i for i in range(10)},
}

#: Commands a key can be bound to.
COMMANDS = ("+x", "-x", "+y", "-y", "+z", "-z", "switch", "faster", "slower", "hold", "home")

DEFAULT_KEYMAP: dict[str, str] = {
    "UP": "+x", "DOWN": "-x", "LEFT": "+y", "RIGHT": "-y", "PAGE_UP": "+z", "PAGE_DOWN": "-z",
    "KP_8": "+x", "KP_2": "-x", "KP_4": "+y", "KP_6": "-y", "KP_9": "+z", "KP_3": "-z",
    "HOME": "switch", "KP_5": "switch",
    "INSERT": "faster", "KP_ADD": "faster", "DELETE": "slower", "KP_SUBTRACT": "slower",
    "END": "hold", "KP_0": "hold", "KP_7": "home",
}

_DIRECTIONS = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0), "-z": (2, -1.0)}
_HANDS = {"left": 0, "right": 1}


class TeleopKeyError(ValueError):
    """A key map with an unknown key name or command."""


def key_code(key: int | str) -> int:
    """GLFW key code of ``key``: an int code, or a name of :data:`KEY_CODES` (case-insensitive)."""
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        return int(key)
    if isinstance(key, str):
        name = key.upper()
        if name in KEY_CODES:
            return KEY_CODES[name]
    raise TeleopKeyError(f"unknown key {key!r}; expected a GLFW key code (int) or one of {sorted(KEY_CODES)}")


def parse_keymap(keymap: Mapping[Any, str]) -> dict[int, str]:
    """Key code → command, validating every entry."""
    out: dict[int, str] = {}
    for key, command in keymap.items():
        if command not in COMMANDS:
            raise TeleopKeyError(f"key {key!r} is bound to unknown command {command!r}; expected one of {COMMANDS}")
        out[key_code(key)] = command
    return out


class KeyboardTeleop:
    """Key presses → hand targets, active hand and speed level (no display, no env needed).

    Args:
        n_hands: number of hands.
        keymap: key (code or name) → command of :data:`COMMANDS`; default :data:`DEFAULT_KEYMAP`.
        step: target displacement per key press [m].
        speed_levels: selectable cruise speeds as fractions of the speed bound.
        level: index of the initial speed level.
        hand: initially active hand, ``"left"`` or ``"right"``.
        planar: ignore ±z (hands move in the plane z = 0).
        project: maps targets ``(n, 3)`` onto the allowed region (workspace, keep-out zone).
    """

    def __init__(self, n_hands: int = 2, keymap: Mapping[int | str, str] | None = None, step: float = 0.05,
                 speed_levels: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0), level: int = 1, hand: str = "right",
                 planar: bool = False, project=None):
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"step must be a positive distance in metres, got {step!r}")
        levels = tuple(float(x) for x in speed_levels)
        if not levels or any(not 0 < x <= 1 for x in levels):
            raise ValueError(f"speed_levels must be fractions in (0, 1] of the speed bound, got {speed_levels!r}")
        if not 0 <= level < len(levels):
            raise ValueError(f"level must index speed_levels (0..{len(levels) - 1}), got {level!r}")
        if hand not in _HANDS:
            raise ValueError(f"hand must be 'left' or 'right', got {hand!r}")
        self.n_hands = n_hands
        self.keymap = parse_keymap(keymap if keymap is not None else dict(DEFAULT_KEYMAP))
        self.step, self.speed_levels, self.planar = float(step), levels, planar
        self._initial = (min(_HANDS[hand], n_hands - 1), level)
        self._project = project
        self.active, self.level = self._initial
        self.targets: np.ndarray | None = None
        self.home: np.ndarray | None = None
        self.ignored = 0

    @property
    def speed(self) -> float:
        """Selected cruise speed as a fraction of the speed bound."""
        return self.speed_levels[self.level]

    def reset(self, positions: np.ndarray | None = None) -> None:
        """Initial hand and speed; targets at ``positions`` (or unset until :meth:`start`)."""
        self.active, self.level = self._initial
        self.targets = self.home = None
        if positions is not None:
            self.start(positions)

    def start(self, positions: np.ndarray) -> None:
        """Targets (and home) at the current hand positions ``(n_hands, 3)``."""
        p = np.array(positions, dtype=float).reshape(self.n_hands, 3)
        self.targets, self.home = p.copy(), p.copy()

    def handle(self, key: int | str, positions: np.ndarray | None = None) -> str | None:
        """Apply one key press; returns the command, or ``None`` for an unbound key.

        Args:
            key: GLFW key code or key name.
            positions: current hand positions (needed by ``"hold"``; targets start there if unset).
        """
        command = self.keymap.get(key_code(key))
        if command is None:
            self.ignored += 1
            return None
        if self.targets is None:
            if positions is None:
                raise RuntimeError("KeyboardTeleop has no targets yet: call start(positions) or pass positions=")
            self.start(positions)
        assert self.targets is not None and self.home is not None
        i = self.active
        if command in _DIRECTIONS:
            axis, sign = _DIRECTIONS[command]
            if not (self.planar and axis == 2):
                self.targets[i, axis] += sign * self.step
        elif command == "switch":
            self.active = (self.active + 1) % self.n_hands
        elif command == "faster":
            self.level = min(self.level + 1, len(self.speed_levels) - 1)
        elif command == "slower":
            self.level = max(self.level - 1, 0)
        elif command == "hold":
            if positions is not None:
                self.targets[i] = np.asarray(positions, dtype=float).reshape(self.n_hands, 3)[i]
        elif command == "home":
            self.targets[i] = self.home[i]
        self.targets = self.clip(self.targets)
        return command

    def clip(self, targets: np.ndarray) -> np.ndarray:
        """``targets`` mapped onto the allowed region (identity without a ``project`` map)."""
        if self._project is None:
            return targets
        return np.asarray(self._project(targets), dtype=float).reshape(self.n_hands, 3)

    def help(self) -> str:
        """The key bindings as text."""
        names = {v: k for k, v in KEY_CODES.items()}
        by_command: dict[str, list[str]] = {}
        for code, command in self.keymap.items():
            by_command.setdefault(command, []).append(names.get(code, str(code)))
        return "\n".join(f"  {command:7s} {', '.join(keys)}" for command, keys in by_command.items())


class TeleopHuman(HumanAgent):
    """A keyboard-driven human agent (``scripts/teleop.py``).

    Key presses arrive on any thread (the viewer's) through :meth:`press`; :meth:`act` applies
    them in order at the next control step, then drives each hand toward its target with the PD
    law of :meth:`~agents.base.HumanAgent.toward` at the selected speed. Targets stay in the
    world's allowed region and at most ``max_lead`` ahead of their hand, so a hand stops soon
    after its key is released.

    Args:
        keymap, step, speed_levels, level, hand: see :class:`KeyboardTeleop`.
        max_lead: largest distance of a target from its hand [m].
    """

    def __init__(self, keymap: Mapping[int | str, str] | None = None, step: float = 0.05,
                 speed_levels: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0), level: int = 1, hand: str = "right",
                 max_lead: float = 0.3):
        super().__init__()
        if not (np.isfinite(max_lead) and max_lead > 0):
            raise ValueError(f"max_lead must be a positive distance in metres, got {max_lead!r}")
        self._options: dict[str, Any] = dict(keymap=keymap, step=step, speed_levels=speed_levels, level=level,
                                             hand=hand)
        self.keys = KeyboardTeleop(**self._options)  # validates the options before any env exists
        self.max_lead = float(max_lead)
        self._queue: queue.SimpleQueue[int] = queue.SimpleQueue()
        self.pressed = 0

    def bind(self, spec) -> None:
        """Build the key state machine for the env's hands and allowed region."""
        super().bind(spec)
        region = HandDynamics(spec.bounds, spec.n_hands, planar_z=0.0 if spec.planar else None)
        self.keys = KeyboardTeleop(spec.n_hands, planar=spec.planar, project=region.project, **self._options)

    def press(self, key: int | str) -> None:
        """Queue a key press (thread-safe; use as the viewer's ``key_callback``)."""
        self._queue.put(key_code(key))
        self.pressed += 1

    def reset(self, seed: int | None = None) -> None:
        """Forget targets (they restart at the hands); pending key presses are kept."""
        super().reset(seed)
        self.keys.reset()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Apply queued key presses, then PD toward the targets (normalised accelerations)."""
        spec = self._require_spec()
        pos, vel = self.hands(obs)
        pos = pos.astype(float)
        keys = self.keys
        if keys.targets is None:
            keys.start(pos)
        while True:
            try:
                key = self._queue.get_nowait()
            except queue.Empty:
                break
            keys.handle(key, pos)
        lead = keys.targets - pos
        dist = np.linalg.norm(lead, axis=1, keepdims=True)
        keys.targets = keys.clip(pos + lead * np.minimum(1.0, self.max_lead / np.maximum(dist, 1e-12)))
        return self.toward(pos, vel.astype(float), keys.targets, keys.speed * spec.bounds.max_speed)
