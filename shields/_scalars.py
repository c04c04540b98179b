"""Names of the entries of the build kernels' scalar array (``SafeSetAlgorithm._scalars``).

The per-step scalars travel to the compiled kernels as one float array: a named tuple would
cost a few microseconds per call at the Python/numba boundary, an array costs nothing. These
members name its entries; numba folds them to constants.
"""

from __future__ import annotations

from enum import IntEnum


class Scalar(IntEnum):
    """Index of each entry of the scalar array."""

    KEEP_OUT_RADIUS = 0  # R of the keep-out cylinder [m]
    KEEP_OUT_HEIGHT = 1  # H of the keep-out cylinder [m]
    MARGIN = 2  # d_min + clipping margin (least + the step's sweep) [m]
    D = 3  # index constant D [m²]
    K_PHI = 4  # index gain k_φ [s·m]
    ETA = 5  # η_R [m²/s]
    DT = 6  # control period t_s [s] (the human parts' bounds travel as per-part arrays)


#: Length of the scalar array.
N_SCALARS = len(Scalar)
