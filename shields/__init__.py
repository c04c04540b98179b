"""Short-term, safety-oriented control: the Safe Set Algorithm of Liu & Tomizuka (Section IV).

Modules, one idea each: :mod:`~shields.safety_index` (φ), :mod:`~shields.safe_set` (U_S,
eq. 12–13, and its sampled-time form), :mod:`~shields.keep_out` (parts no hand can reach),
:mod:`~shields.joint_limits` (Γ), :mod:`~shields.projection` (eq. 14, OSQP),
:mod:`~shields.feasibility` (Section IV-B condition), :mod:`~shields.core` (the pure algorithm),
:mod:`~shields.wrapper` (the Gymnasium wrapper, imported on first use of ``shields.SafeSetShield``:
``import shields`` loads no Gymnasium).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from shields.config import ShieldParams, default_params
from shields.core import SafeSetAlgorithm, ShieldDiagnostics
from shields.exceptions import ShieldConfigError, ShieldError, ShieldInputError
from shields.feasibility import check_feasibility
from shields.safe_set import Constraint

if TYPE_CHECKING:
    from shields.wrapper import SafeSetShield


def __getattr__(name: str) -> Any:
    # The Gymnasium wrapper loads on first use: the pure algorithm needs no Gymnasium.
    if name == "SafeSetShield":
        from shields.wrapper import SafeSetShield

        return SafeSetShield
    raise AttributeError(f"module 'shields' has no attribute {name!r}")


__all__ = [
    "Constraint",
    "SafeSetAlgorithm",
    "SafeSetShield",
    "ShieldConfigError",
    "ShieldDiagnostics",
    "ShieldError",
    "ShieldInputError",
    "ShieldParams",
    "check_feasibility",
    "default_params",
]
