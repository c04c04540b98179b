"""The robot's normalised action and the joint acceleration it commands, u = a · ū.

The robot action is ``[a_1 … a_n, (suction)]`` with the joint part in [−1, 1] scaled by the
acceleration bound ū (the Ω box, ``action_scale``). A filter of joint accelerations (a shield)
sees ``u``; :func:`filter_joint_action` is the one place that maps an action there and back, used
by :class:`shields.SafeSetShield` and by :class:`rsis_gym.envs.HumanEnv`'s ``robot_shield``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def joint_acceleration(action: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``u = clip(a, −1, 1) · ū`` of the joint part of ``action`` (the first ``len(scale)`` entries) [rad/s²]."""
    scale = np.asarray(scale, dtype=float)
    # np.minimum/np.maximum: np.clip's Python-level dispatch costs more than the arithmetic.
    return np.minimum(np.maximum(np.asarray(action, dtype=float)[: scale.size], -1.0), 1.0) * scale


def filter_joint_action(action: np.ndarray, scale: np.ndarray,
                        filter_u: Callable[[np.ndarray], tuple[np.ndarray, Any]]) -> tuple[np.ndarray, Any]:
    """``action`` with its joint part replaced by ``filter_u(u_ref)``'s joint acceleration, normalised back.

    Args:
        action: the robot action (joint part, then any extra entries such as suction, kept as they are).
        scale: ū per joint [rad/s²].
        filter_u: ``u_ref -> (u, diagnostics)``, e.g. ``lambda u: shield.filter(view, u)``.

    Returns:
        ``(safe action, diagnostics)``: a float64 copy of ``action`` with the joint part
        ``clip(u / ū, −1, 1)``, and what ``filter_u`` returned beside ``u``.
    """
    scale = np.asarray(scale, dtype=float)
    u, diagnostics = filter_u(joint_acceleration(action, scale))
    safe = np.array(action, dtype=float)
    safe[: scale.size] = np.minimum(np.maximum(np.asarray(u, dtype=float) / scale, -1.0), 1.0)
    return safe, diagnostics
