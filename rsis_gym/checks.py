"""Input checks shared by the wrappers: a clear error naming what was expected, never a silent NaN."""

from __future__ import annotations

import numpy as np


def finite_array(x, shape: tuple[int, ...], name: str, error: type[Exception] = ValueError) -> np.ndarray:
    """``x`` as a float array of ``shape`` with finite entries, or ``error`` saying which of the three it is not."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise error(f"{name} must be a numeric array of shape {shape}, got {type(x).__name__}") from err
    if a.shape != shape:
        raise error(f"{name} must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise error(f"{name} of shape {shape} must be finite, got {a}")
    return a
