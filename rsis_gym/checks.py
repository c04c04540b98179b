"""Input checks shared by the envs and wrappers: a clear error naming what was expected, never a silent NaN."""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

import numpy as np

#: NumPy dtype kinds a numeric array may have (signed, unsigned integers, floats; not bools).
_NUMERIC_KINDS = "iuf"


def finite_array(x, shape: tuple[int, ...], name: str, error: type[Exception] = ValueError) -> np.ndarray:
    """``x`` as a float array of ``shape`` with finite entries, or ``error`` saying which of the three it is not.

    Strings, dicts, ``None``, bools and other non-numbers are refused, also inside a sequence
    (``np.asarray(["1", "2"], dtype=float)`` would parse them).
    """
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as err:  # e.g. a ragged sequence
        raise error(f"{name} must be a numeric array of shape {shape}, got {type(x).__name__}") from err
    if raw.dtype.kind not in _NUMERIC_KINDS:
        raise error(f"{name} must be a numeric array of shape {shape}, got {type(x).__name__} of dtype {raw.dtype}")
    a = raw.astype(float)
    if a.shape != shape:
        raise error(f"{name} must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise error(f"{name} of shape {shape} must be finite (no NaN or inf), got {a}")
    return a


def real_number(x: Any, name: str, error: type[Exception] = ValueError, *, minimum: float = -math.inf,
                strict: bool = False, unit: str = "") -> float:
    """``x`` as a finite float ≥ ``minimum`` (> if ``strict``), or ``error`` naming ``name``.

    Bools (``True`` is not 1 s), strings and other non-numbers are refused.
    """
    relation = ">" if strict else "≥"
    bound = f" {relation} {minimum}{unit}" if minimum > -math.inf else ""
    expected = f"{name} must be a finite real number{bound}"
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, Real):
        raise error(f"{expected}, got {x!r} ({type(x).__name__})")
    value = float(x)
    if not math.isfinite(value) or value < minimum or (strict and value == minimum):
        raise error(f"{expected}, got {x!r}")
    return value


def integer(x: Any, name: str, error: type[Exception] = ValueError, *, minimum: int = 0,
            maximum: int | None = None) -> int:
    """``x`` as an int in [``minimum``, ``maximum``], or ``error`` naming ``name`` (no bools, no floats such as 5.0)."""
    expected = f"{name} must be an integer ≥ {minimum}" + ("" if maximum is None else f" and ≤ {maximum}")
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, Integral):
        raise error(f"{expected}, got {x!r} ({type(x).__name__})")
    value = int(x)
    if value < minimum or (maximum is not None and value > maximum):
        raise error(f"{expected}, got {x!r}")
    return value


def flag(x: Any, name: str, error: type[Exception] = ValueError) -> bool:
    """``x`` as a bool if it is one (Python or NumPy), else ``error`` naming ``name`` (``"no"`` is not False)."""
    if not isinstance(x, (bool, np.bool_)):
        raise error(f"{name} must be a bool (True or False), got {x!r} ({type(x).__name__})")
    return bool(x)
