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
  planar faces of the box, first-order for the curved cylinder). A last projection of the
  position onto the allowed region catches the remainder; the velocity is never changed by more
  than the acceleration bound allows, so any residual outward velocity is braked away.

With an articulated body (``reach``, :class:`rsis_gym.human_body.ArmIK`) each hand also stays
where its arm reaches: between the spheres r_min and r_max around its shoulder, braked for like
the cylinder (first order), and out of the cone behind the shoulder (projection only).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rsis_gym.state import HumanBounds

if TYPE_CHECKING:  # pragma: no cover
    from rsis_gym.human_body import ArmIK


class HandDynamics:
    """Double-integrator hands under :class:`HumanBounds`.

    The per-hand arithmetic is plain Python on floats: with two hands and three axes, NumPy's
    per-call overhead would cost more than the arithmetic itself.

    Args:
        bounds: the human-motion assumptions the world enforces.
        n_hands: number of hands.
        planar_z: if given, hands move in the plane ``z = planar_z`` (the planar arm's task).
        reach: if given, hand i also stays where arm i of this IK reaches (module doc).
    """

    def __init__(self, bounds: HumanBounds, n_hands: int = 2, planar_z: float | None = None,
                 reach: ArmIK | None = None):
        self.bounds = bounds
        self.n_hands = n_hands
        self.planar_z = planar_z
        if reach is not None and (n_hands != 2 or planar_z is not None):
            raise ValueError(f"an arm reach needs two hands in 3-D, got n_hands={n_hands}, planar_z={planar_z}")
        self.reach = reach
        self._shoulder = [] if reach is None else reach.shoulder.tolist()
        self._low = tuple(float(x) for x in bounds.workspace_low)
        self._high = tuple(float(x) for x in bounds.workspace_high)
        self._axes = (0, 1) if planar_z is not None else (0, 1, 2)
        self.position = np.zeros((n_hands, 3))
        self.velocity = np.zeros((n_hands, 3))

    def reset(self, position: np.ndarray) -> None:
        """Place the hands at rest at ``position`` (projected into the allowed region)."""
        p = np.array(position, dtype=float).reshape(self.n_hands, 3)
        self.position = np.array([self._project(list(row), i) for i, row in enumerate(p)])
        self.velocity = np.zeros((self.n_hands, 3))

    def step(self, acceleration: np.ndarray, dt: float) -> None:
        """Advance the hands by ``dt`` [s] under the commanded accelerations ``(n_hands, 3)`` [m/s²]."""
        acc = np.asarray(acceleration, dtype=float).reshape(self.n_hands, 3).tolist()
        pos, vel = self.position.tolist(), self.velocity.tolist()
        new_p, new_v = [], []
        for i, (a, p, v) in enumerate(zip(acc, pos, vel)):
            p1, v1 = self._step_hand(a, p, v, dt, i)
            new_p.append(p1)
            new_v.append(v1)
        self.position = np.array(new_p)
        self.velocity = np.array(new_v)

    def _step_hand(self, a: list, p: list, v: list, dt: float, hand: int) -> tuple[list, list]:
        b = self.bounds
        amax = b.max_acceleration
        if self.planar_z is not None:
            a[2] = 0.0
        a = _clip_norm(a, amax)
        fixed = [False, False, False]
        # Workspace box: orthogonal faces, each axis capped on its own.
        for i in self._axes:
            up = _brake_cap(v[i], self._high[i] - p[i], amax, dt)
            lo = _brake_cap(-v[i], p[i] - self._low[i], amax, dt)
            if a[i] > up:
                a[i], fixed[i] = up, True
            elif a[i] < -lo:
                a[i], fixed[i] = -lo, True
        # Keep-out cylinder around the base axis: cap the acceleration toward the axis.
        r = math.hypot(p[0], p[1])
        if p[2] <= b.keep_out_height and r > 1e-9:
            nx, ny = -p[0] / r, -p[1] / r
            cap = _brake_cap(v[0] * nx + v[1] * ny, r - b.keep_out_radius, amax, dt)
            a_n = a[0] * nx + a[1] * ny
            if a_n > cap:
                a[0] += (cap - a_n) * nx
                a[1] += (cap - a_n) * ny
                fixed[0] = fixed[1] = True
        if self.reach is not None:
            self._brake_reach(self.reach, a, p, v, dt, hand, fixed)
        if any(fixed):
            a = _fit_norm(a, fixed, amax)
        v1 = _clip_norm([v[i] + a[i] * dt for i in range(3)], b.max_speed)
        p1 = [p[i] + 0.5 * (v[i] + v1[i]) * dt for i in range(3)]
        # Position stays in the allowed region; the velocity keeps obeying the acceleration bound
        # (a residual outward velocity is braked away at a_max over the next steps, not zeroed).
        return self._project(list(p1), hand), v1

    def _brake_reach(self, reach: ArmIK, a: list, p: list, v: list, dt: float, hand: int, fixed: list) -> None:
        """Cap the acceleration out of the arm's reach shell [r_min, r_max] (as the cylinder's, in place)."""
        s = self._shoulder[hand]
        d = [p[0] - s[0], p[1] - s[1], p[2] - s[2]]
        r = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if r < 1e-9:
            return
        amax = self.bounds.max_acceleration
        # A boundary farther than one step's travel plus the braking distance from the fastest
        # next speed cannot bind the cap (x ≤ √(2 a_max s') holds for every allowed x).
        x = self.bounds.max_speed + amax * dt
        far = x * dt + x * x / (2.0 * amax)
        for sign, dist in ((1.0, reach.r_max - r), (-1.0, r - reach.r_min)):
            if dist > far:
                continue
            n = [sign * d[0] / r, sign * d[1] / r, sign * d[2] / r]
            cap = _brake_cap(v[0] * n[0] + v[1] * n[1] + v[2] * n[2], dist, amax, dt)
            a_n = a[0] * n[0] + a[1] * n[1] + a[2] * n[2]
            if a_n > cap:
                for i in range(3):
                    a[i] += (cap - a_n) * n[i]
                    fixed[i] = True

    def project(self, p: np.ndarray) -> np.ndarray:
        """Closest allowed positions ``(n, 3)``: inside the workspace box, outside the keep-out cylinder.

        With an arm reach, row i is also projected onto the reach of hand i mod ``n_hands`` (rows
        as ``positions.reshape(-1, 3)`` of ``(..., n_hands, 3)`` hand positions).
        """
        rows = np.asarray(p, dtype=float).reshape(-1, 3)
        return np.array([self._project(list(row), i % self.n_hands) for i, row in enumerate(rows)])

    def _project(self, p: list, hand: int = 0) -> list:
        lo, hi = self._low, self._high
        p = [min(max(p[i], lo[i]), hi[i]) for i in range(3)]
        if self.planar_z is not None:
            p[2] = self.planar_z
        b = self.bounds
        R = b.keep_out_radius
        r = math.hypot(p[0], p[1])
        if p[2] <= b.keep_out_height and r < R:
            if r < 1e-9:  # on the axis: push out along +x
                p[0], p[1] = R, 0.0
            else:
                p[0] *= R / r
                p[1] *= R / r
            # Where a box face cuts the cylinder, slide along the face onto the circle.
            for i, j in ((0, 1), (1, 0)):
                if p[i] < lo[i] or p[i] > hi[i]:
                    p[i] = min(max(p[i], lo[i]), hi[i])
                    along = math.sqrt(max(R * R - p[i] * p[i], 0.0))
                    p[j] = math.copysign(along, p[j] if p[j] != 0 else 1.0)
                    if not lo[j] <= p[j] <= hi[j]:  # the face's arc lies outside the box
                        p[j] = min(max(p[j], lo[j]), hi[j])
        if self.reach is not None:
            # Onto the arm's reach, then the box once more (the shell's clip runs along the
            # shoulder ray, which the box contains nearly always; the keep-out cylinder is far
            # from a person across the table).
            p = self.reach.project(hand, p)
            p = [min(max(p[i], lo[i]), hi[i]) for i in range(3)]
        return p


def _brake_cap(v_n: float, dist: float, amax: float, dt: float) -> float:
    """Largest outward acceleration keeping x = v_n + a dt ≤ √(2 a_max s') (see the module doc).

    With s' = s − (v_n + x) dt / 2 the condition is x² + a_max dt x − 2 a_max s + a_max v_n dt ≤ 0,
    so x ≤ x* = (−a_max dt + √(a_max² dt² + 8 a_max s − 4 a_max v_n dt)) / 2. Never below −a_max.
    """
    disc = (amax * dt) ** 2 + 8.0 * amax * max(dist, 0.0) - 4.0 * amax * v_n * dt
    if disc < 0:
        return -amax
    return max((0.5 * (-amax * dt + math.sqrt(disc)) - v_n) / dt, -amax)


def _fit_norm(a: list, fixed: list, amax: float) -> list:
    """Shrink the free components so ‖a‖ ≤ a_max while the braking (fixed) ones keep their value."""
    total = a[0] ** 2 + a[1] ** 2 + a[2] ** 2
    if total <= amax**2:
        return a
    held = sum(a[i] ** 2 for i in range(3) if fixed[i])
    free = total - held
    if free > 0:
        scale = math.sqrt(max(amax**2 - held, 0.0) / free)
        a = [a[i] if fixed[i] else a[i] * min(scale, 1.0) for i in range(3)]
    return _clip_norm(a, amax)


def _clip_norm(v: list, bound: float) -> list:
    norm = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if norm <= bound:
        return list(v)
    return [x * bound / norm for x in v]
