"""Numba compilation for the shield's per-step kernels (one place for the options).

The shield runs every control step on arrays of a few dozen numbers, where each NumPy call costs
about a microsecond of overhead no matter how little it computes; the kernels are therefore
written as scalar loops and compiled once (``cache=True`` keeps the machine code beside the
module, so only the first import on a machine compiles). ``fastmath`` stays off: the shield's
inequalities must be evaluated exactly as written.
"""

from __future__ import annotations

import numba

#: Decorator for the shield's compiled kernels.
kernel = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
