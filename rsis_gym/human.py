"""Human hand dynamics: bounded acceleration, bounded speed, workspace and keep-out zone.

The human of the paper's Fig. 3 is reduced to its two hands, each a point mass the human agent
drives by acceleration commands. The world enforces the assumptions the robot's safety rests on
(Section IV-D: "ṗ_r and p̈_r being bounded, p_r is also assumed to be bounded as the human hand is
not allowed to get close to the robot base"):

* ``‖p̈‖ ≤ max_acceleration`` (the command is clipped to the ball),
* ``‖ṗ‖ ≤ max_speed`` (the velocity is clipped to the ball),
* ``p`` stays in the workspace box and outside the keep-out cylinder around the base axis; at
  those boundaries the velocity component pointing out of the allowed region is removed.
"""

from __future__ import annotations

import numpy as np

from rsis_gym.state import HumanBounds


class HandDynamics:
    """Double-integrator hands under :class:`HumanBounds`.

    Args:
        bounds: the human-motion assumptions the world enforces.
        n_hands: number of hands.
        planar_z: if given, hands move in the plane ``z = planar_z`` (the planar arm's task).
    """

    def __init__(self, bounds: HumanBounds, n_hands: int = 2, planar_z: float | None = None):
        self.bounds = bounds
        self.n_hands = n_hands
        self.planar_z = planar_z
        self._low = np.asarray(bounds.workspace_low, dtype=float)
        self._high = np.asarray(bounds.workspace_high, dtype=float)
        self.position = np.zeros((n_hands, 3))
        self.velocity = np.zeros((n_hands, 3))

    def reset(self, position: np.ndarray) -> None:
        """Place the hands at rest at ``position`` (projected into the allowed region)."""
        self.position = self.project(np.array(position, dtype=float).reshape(self.n_hands, 3))
        self.velocity = np.zeros((self.n_hands, 3))

    def step(self, acceleration: np.ndarray, dt: float) -> None:
        """Advance the hands by ``dt`` [s] under the commanded accelerations ``(n_hands, 3)`` [m/s²]."""
        acc = _clip_norm(acceleration, self.bounds.max_acceleration)
        if self.planar_z is not None:
            acc[:, 2] = 0.0
        v0 = self.velocity
        v1 = _clip_norm(v0 + acc * dt, self.bounds.max_speed)
        p1 = self.position + 0.5 * (v0 + v1) * dt
        p_proj = self.project(p1)
        moved = np.any(p_proj != p1, axis=1)
        if moved.any():
            # Remove the velocity component along the boundary's outward normal.
            n = p1[moved] - p_proj[moved]
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            out = np.maximum(np.einsum("ij,ij->i", v1[moved], n), 0.0)
            v1[moved] -= out[:, None] * n
        self.position = p_proj
        self.velocity = v1

    def project(self, p: np.ndarray) -> np.ndarray:
        """Closest allowed positions: inside the workspace box, outside the keep-out cylinder."""
        p = np.clip(p, self._low, self._high)
        if self.planar_z is not None:
            p[:, 2] = self.planar_z
        r = np.hypot(p[:, 0], p[:, 1])
        below = p[:, 2] <= self.bounds.keep_out_height
        inside = (r < self.bounds.keep_out_radius) & below
        if inside.any():
            scale = self.bounds.keep_out_radius / np.maximum(r[inside], 1e-9)
            fallback = r[inside] < 1e-9  # on the axis: push out along +x
            p[inside, 0] = np.where(fallback, self.bounds.keep_out_radius, p[inside, 0] * scale)
            p[inside, 1] = np.where(fallback, 0.0, p[inside, 1] * scale)
        return p


def _clip_norm(v: np.ndarray, bound: float) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, bound / np.maximum(norm, 1e-12))
