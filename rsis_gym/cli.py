"""Command-line helpers shared by the scripts: argument types that refuse bad numbers, one help format.

A type below raises :class:`argparse.ArgumentTypeError`, so argparse exits with status 2 and a
message naming the option (``argument --episodes: expected a positive integer (≥ 1), got 0``) before a
script does any work.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Keeps the description's layout and appends each option's default to its help.

    Nothing is appended where the help already says its default, or where the default is ``None``
    or ``False`` (an unset option, a flag).
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or action.default is False or "default" in text:
            return text
        return super()._get_help_string(action)


def _integer(text: str, lowest: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if value < lowest:
        raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer ≥ 1 (episodes, steps, repeats)."""
    return _integer(text, 1, "a positive integer (≥ 1)")


def nonnegative_int(text: str) -> int:
    """An integer ≥ 0 (seeds; counts where 0 means "none")."""
    return _integer(text, 0, "a non-negative integer (≥ 0)")


def _real(text: str, positive: bool) -> float:
    what = "a positive finite number (> 0)" if positive else "a non-negative finite number (≥ 0)"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (periods [s], rates, scales)."""
    return _real(text, positive=True)


def nonnegative_float(text: str) -> float:
    """A finite number ≥ 0 (offsets, tolerances, coefficients)."""
    return _real(text, positive=False)


def finite_float(text: str) -> float:
    """Any finite number (offsets that may be negative, log standard deviations)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def json_file(text: str) -> Any:
    """A readable JSON file, parsed (``--report`` of the scripts)."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"expected a saved --json file, got {text!r}: no such file")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise argparse.ArgumentTypeError(f"expected a saved --json file, {text!r} is not JSON: {err}") from None


def add_report_option(parser: argparse.ArgumentParser, what: str = "a saved --json result",
                      many: bool = False) -> None:
    """``--report JSON`` (``many``: ``JSON...``): print the table of saved results instead of running.

    ``args.report`` is the parsed document (a list of them with ``many``), or ``None``.
    """
    parser.add_argument("--report", type=json_file, nargs="+" if many else None, default=None, metavar="JSON",
                        help=f"print the table of {what} instead of running")
