"""Human hand dynamics: bounded acceleration, bounded speed, workspace and keep-out zone.

The human of the paper's Fig. 3 is reduced to its two hands, each a point mass the human agent
drives by acceleration commands. The world enforces the assumptions the robot's safety rests on
(Section IV-D: "ṗ_r and p̈_r being bounded, p_r is also assumed to be bounded as the human hand is
not allowed to get close to the robot base"):

* ``‖p̈‖ ≤ max_acceleration`` (the command is clipped to the ball),
* ``‖ṗ‖ ≤ max_speed`` (the velocity is clipped to the ball),
* ``p`` stays in the workspace box and outside the keep-out cylinder around the base axis. The
  hands brake for these boundaries *within the acceleration bound*: per boundary, the outward
  normal speed after the step, x = v_n + a_n·dt, is capped at the speed from which a full brake
  (|a| = a_max) still stops before the boundary, x ≤ √(2 a_max s') with s' the remaining
  distance. Solving that for x gives the cap x* used below; from any state with
  v_n ≤ √(2 a_max s), full braking satisfies the cap, so the rule is invariant (exact for the
  planar faces of the box, first-order for the curved cylinder). A last projection onto the
  allowed region catches the remainder.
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
        self._axes = [0, 1] if planar_z is not None else [0, 1, 2]
        eye = np.eye(3)[self._axes]
        self._box_normals = np.concatenate([eye, -eye])  # upper faces, then lower faces

    def reset(self, position: np.ndarray) -> None:
        """Place the hands at rest at ``position`` (projected into the allowed region)."""
        self.position = self.project(np.array(position, dtype=float).reshape(self.n_hands, 3))
        self.velocity = np.zeros((self.n_hands, 3))

    def step(self, acceleration: np.ndarray, dt: float) -> None:
        """Advance the hands by ``dt`` [s] under the commanded accelerations ``(n_hands, 3)`` [m/s²]."""
        amax = self.bounds.max_acceleration
        acc = _clip_norm(np.array(acceleration, dtype=float).reshape(self.n_hands, 3), amax)
        if self.planar_z is not None:
            acc[:, 2] = 0.0
        v0 = self.velocity
        normals, dist = self._boundaries()  # (h, b, 3), (h, b)
        a_cap = _brake_cap(np.einsum("hbk,hk->hb", normals, v0), dist, amax, dt)
        if np.any(np.einsum("hbk,hk->hb", normals, acc) > a_cap):
            # Rare: enforce the binding boundaries one after the other.
            for h, b in zip(*np.nonzero(np.einsum("hbk,hk->hb", normals, acc) > a_cap)):
                n = normals[h, b]
                a_n = acc[h] @ n
                if a_n <= a_cap[h, b]:
                    continue
                tangential = acc[h] - a_n * n
                room = np.sqrt(max(amax**2 - a_cap[h, b] ** 2, 0.0))
                tangential *= min(1.0, room / max(np.linalg.norm(tangential), 1e-12))
                acc[h] = tangential + a_cap[h, b] * n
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

    def _boundaries(self) -> tuple[np.ndarray, np.ndarray]:
        """Outward normals ``(n_hands, n_boundaries, 3)`` and distances of every boundary."""
        p = self.position
        axes = self._axes
        box_dist = np.concatenate([self._high[axes] - p[:, axes], p[:, axes] - self._low[axes]], axis=1)
        r = np.hypot(p[:, 0], p[:, 1])
        inward = np.zeros((self.n_hands, 1, 3))
        inward[:, 0, :2] = -p[:, :2] / np.maximum(r, 1e-9)[:, None]
        below = p[:, 2] <= self.bounds.keep_out_height
        cyl = np.where(below, r - self.bounds.keep_out_radius, np.inf)
        normals = np.concatenate([np.broadcast_to(self._box_normals, (self.n_hands, *self._box_normals.shape)),
                                  inward], axis=1)
        return normals, np.concatenate([box_dist, cyl[:, None]], axis=1)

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


def _brake_cap(v_n: np.ndarray, dist: np.ndarray, amax: float, dt: float) -> np.ndarray:
    """Largest outward acceleration that keeps x = v_n + a dt ≤ √(2 a_max s') (see module doc).

    With s' = s − (v_n + x) dt / 2, the condition is x² + a_max dt x − 2 a_max s + a_max v_n dt ≤ 0,
    so x ≤ x* = (−a_max dt + √(a_max² dt² + 8 a_max s − 4 a_max v_n dt)) / 2. Never below −a_max.
    """
    disc = (amax * dt) ** 2 + 8.0 * amax * np.maximum(dist, 0.0) - 4.0 * amax * v_n * dt
    with np.errstate(invalid="ignore"):
        x_cap = 0.5 * (-amax * dt + np.sqrt(np.maximum(disc, 0.0)))
    return np.where(disc >= 0, np.maximum((x_cap - v_n) / dt, -amax), -amax)


def _clip_norm(v: np.ndarray, bound: float) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, bound / np.maximum(norm, 1e-12))
