"""Input checks shared by the planners' value objects; each raises :class:`planners.errors.ProblemError`."""

from __future__ import annotations

import numpy as np

from planners.errors import InfeasibleStartError, ProblemError
from rsis_gym.state import HumanEstimate


def as_float_array(x, name: str) -> np.ndarray:
    try:
        return np.array(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name} must be a numeric array, got {type(x).__name__}") from err


def check_horizon(h) -> int:
    if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 2:
        raise ProblemError(f"horizon must be an integer ≥ 2, got {h!r}")
    return int(h)


def check_positive(x, name: str) -> float:
    try:
        value = float(x)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name} must be a positive number, got {x!r}") from err
    if not np.isfinite(value) or value <= 0:
        raise ProblemError(f"{name} must be a positive finite number, got {x!r}")
    return value


def check_in_limits(q: np.ndarray, lo: np.ndarray, hi: np.ndarray, what: str, tol: float = 1e-9) -> None:
    bad = (q < lo - tol) | (q > hi + tol)
    if bad.any():
        j = np.flatnonzero(bad).tolist()
        raise InfeasibleStartError(
            f"{what} must lie within the joint limits; joints {j} are {q[bad].round(4).tolist()}, "
            f"limits [{lo[bad].round(4).tolist()}, {hi[bad].round(4).tolist()}]"
        )


def part_index(human: HumanEstimate, name: str) -> int:
    try:
        return human.names.index(name)
    except ValueError:
        raise ProblemError(f"unknown human part {name!r}; expected one of {list(human.names)}") from None
