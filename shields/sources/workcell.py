"""Rows of ``U_S`` for the static workcell: the scene's ``cell/`` boxes (table, fixtures), read from the MJCF.

Each moving capsule × box pair gets the sampled row of :mod:`shields.safe_set` with a static
obstacle (``a_max = v_max = 0``): the closest points come from the exact segment–box distance
(:mod:`shields._box`), the normal ``n`` points from the box to the capsule, and the index
``φ = D_cell − d|d| − k_cell ḋ`` uses its own constants, since the arm works close to the table
(``D_cell = (d_cell + 0.005)²``, ``k_cell = 0.02`` s·m with ``d_cell`` = :data:`CELL_CLEARANCE`:
at rest 2.5 cm from a box; coming down towards it at ``(d² − D_cell)/k_cell``, 0.47 m/s at 10 cm,
0.09 m/s at 5 cm, where the tool meets a workpiece on the table; the certified stop checks the
braking against the table too;
``η_cell`` = :data:`CELL_ETA`). A carried payload is guarded only once it
is clear of the cell (it is picked up from the table it rests on); until then it may only be
lifted off: its closest point may not move towards the box at the next sample,
``−nᵀ(ċ + (J u + H) t_s) ≤ 0``, nor slide along it faster than :data:`PAYLOAD_SLIDE`,
``|τᵀ(ċ + (J u + H) t_s)| ≤ v_slide`` for two tangents ``τ``. A workpiece held by suction and
dragged over the table or pressed into it holds the arm back, and the arm then does not realise
its input (assumption A3 of ``docs/safety.md``): traced on PickPlace, a dodge right after the
grasp left the joint speeds 50–100 % off their commanded change.
"""

from __future__ import annotations

import numpy as np

from shields._box import segment_box
from shields._jit import kernel
from shields.safe_set import _sampled_rows
from shields.sources.base import SourceRows, Step

#: Clearance [m] the shield keeps between the robot's capsules and the static cell.
CELL_CLEARANCE = 0.02
#: Index constants for the cell (module doc).
CELL_D = (CELL_CLEARANCE + 0.005) ** 2
CELL_K_PHI = 0.02
#: Decrease rate ``η`` of the cell index while positive [m²/s]: small against ``D_cell`` (the
#: humans' ``η`` would hold the arm ``√(D_cell + η t_s)`` ≈ 7.5 cm off the table).
CELL_ETA = 0.002
#: Fastest slide [m/s] of a carried workpiece along the box it still rests on (module doc).
PAYLOAD_SLIDE = 0.05


class WorkcellSource:
    """The static workcell as a constraint source (module doc)."""

    name = "workcell"

    def bind(self, shield) -> None:
        """Guarded capsules: the moving ones (the payload's are added when it is carried)."""
        self.shield = shield
        robot = shield.robot
        self._moving = np.array(
            [i for i, n in enumerate(robot.capsule_names) if n not in robot.static_capsules], dtype=np.int64)
        self._payload = robot.n_capsules
        self._moving_payload = np.append(self._moving, self._payload)
        self._boxes = int(getattr(shield, "max_cell_boxes", 4))

    def max_rows(self) -> int:
        """One row per capsule × box (payload included), and four slide rows per box the payload rests on."""
        return (len(self._moving) + 1 + 4) * self._boxes

    def rows(self, step: Step) -> SourceRows | None:
        """The cell rows of this step (``None`` without a workcell)."""
        cell = step.view.workcell
        if cell is None or len(cell) == 0:
            return None
        if len(cell) > self._boxes:
            from shields.exceptions import ShieldInputError

            raise ShieldInputError(f"the shield was built for at most {self._boxes} workcell boxes, got {len(cell)}")
        capsules = self._moving if step.view.payload is None else self._moving_payload
        args = step.robot_args + (capsules, cell.centre, cell.rotation, cell.half_size, self._payload, step.u_lin,
                                  CELL_ETA, step.dt)
        G, h, phi, d = _cell_rows(*args)
        return SourceRows(G, h, phi, d) if len(h) else None


@kernel
def _cell_rows(a, b, radius, support, JdJ, dq, capsules, centres, rotations, halves, payload, u_lin, eta,
               dt):  # pragma: no cover - compiled
    """Rows, largest φ and smallest distance of every capsule × box pair (module doc), in one call."""
    C, B = capsules.shape[0], centres.shape[0]
    dist = np.empty((C, B))
    t = np.empty((C, B))
    normal = np.empty((C, B, 3))
    for ci in range(C):
        c = capsules[ci]
        for bx in range(B):
            gap, s, xs, xb = segment_box(a[c], b[c], centres[bx], rotations[bx], halves[bx])
            dist[ci, bx], t[ci, bx] = gap, s
            if gap > 1e-12:
                for k in range(3):
                    normal[ci, bx, k] = (xs[k] - xb[k]) / gap
            else:  # touching or inside: from the box's surface point outwards, along the face normal
                ax, best = 0, -1.0
                for k in range(3):  # the face x_box lies on: the axis where it is at ±half
                    coord = 0.0
                    for r in range(3):
                        coord += rotations[bx, r, k] * (xb[r] - centres[bx, r])
                    if abs(coord) / halves[bx, k] > best:
                        best, ax = abs(coord) / halves[bx, k], k
                        sign = 1.0 if coord >= 0.0 else -1.0
                for k in range(3):
                    normal[ci, bx, k] = sign * rotations[bx, k, ax]
    n_jac, n_drift, d, d_dot, resting, slide_jac, slide_drift, slide_v = _static_pairs(
        a, b, radius, support, JdJ, dq, capsules, dist, t, normal, payload, CELL_CLEARANCE)
    P = d.shape[0]
    still = np.zeros(P)  # a box neither moves nor accelerates
    G0, h0 = _sampled_rows(n_jac, n_drift, d, d_dot, still, still, u_lin, CELL_K_PHI, eta, still, still, dt, CELL_D,
                           np.full(P, np.inf), True)
    S = slide_v.shape[0]  # two tangents per resting pair, each bounded on both sides
    nv = G0.shape[1]
    G = np.empty((P + 2 * S, nv))
    h = np.empty(P + 2 * S)
    G[:P], h[:P] = G0, h0
    phi, dmin = -np.inf, np.inf
    for i in range(P):
        if resting[i]:  # the payload on its box: lifted off only (module doc)
            for j in range(nv):
                G[i, j] = -dt * n_jac[i, j]
            h[i] = d_dot[i] + dt * n_drift[i]
            continue
        phi = max(phi, CELL_D - d[i] * abs(d[i]) - CELL_K_PHI * d_dot[i])
        dmin = min(dmin, d[i])
    for r in range(S):  # |v_τ + (τᵀJ u + τᵀH) t_s| ≤ v_slide
        for j in range(nv):
            G[P + 2 * r, j] = dt * slide_jac[r, j]
            G[P + 2 * r + 1, j] = -dt * slide_jac[r, j]
        h[P + 2 * r] = PAYLOAD_SLIDE - slide_v[r] - dt * slide_drift[r]
        h[P + 2 * r + 1] = PAYLOAD_SLIDE + slide_v[r] + dt * slide_drift[r]
    return G, h, phi, dmin


@kernel
def _static_pairs(a, b, radius, support, JdJ, dq, capsules, dist, t, normal, payload,
                  clearance):  # pragma: no cover - compiled
    """``nᵀJ``, ``nᵀH``, surface distance and ``ḋ`` of the closest capsule point of every capsule × box pair.

    Pairs no joint can move along their normal are left out (their row would be ``0 ≤ h``);
    ``resting`` marks the payload's pairs with a box it is within ``clearance`` of, and for each
    of those ``slide_*`` hold ``τᵀJ``, ``τᵀH`` and the speed ``τᵀċ`` along two tangents ``τ``.
    """
    C, B = dist.shape
    nv = dq.shape[0]
    P = C * B
    n_jac = np.empty((P, nv))
    n_drift = np.empty(P)
    d = np.empty(P)
    d_dot = np.empty(P)
    resting = np.zeros(P, dtype=np.bool_)
    slide_jac = np.empty((2 * B, nv))
    slide_drift = np.empty(2 * B)
    slide_v = np.empty(2 * B)
    s_count = 0
    tw = np.empty(12)
    x = np.empty(3)
    n = np.empty(3)
    m = 0
    for ci in range(C):
        c = capsules[ci]
        for r in range(12):
            acc = 0.0
            for j in range(nv):
                acc += JdJ[r, j] * support[c, j] * dq[j]
            tw[r] = acc
        for bx in range(B):
            gap = dist[ci, bx] - radius[c]
            for k in range(3):
                x[k] = a[c, k] + t[ci, bx] * (b[c, k] - a[c, k])
                n[k] = normal[ci, bx, k]
            pxn0 = x[1] * n[2] - x[2] * n[1]
            pxn1 = x[2] * n[0] - x[0] * n[2]
            pxn2 = x[0] * n[1] - x[1] * n[0]
            norm = 0.0
            for j in range(nv):
                acc = n[0] * JdJ[0, j] + n[1] * JdJ[1, j] + n[2] * JdJ[2, j] \
                    + pxn0 * JdJ[3, j] + pxn1 * JdJ[4, j] + pxn2 * JdJ[5, j]
                n_jac[m, j] = acc * support[c, j]
                norm += n_jac[m, j] * n_jac[m, j]
            if norm < 1e-16:  # no joint moves this point towards or away from the box (link 1 over the table)
                continue
            v0 = tw[0] + tw[4] * x[2] - tw[5] * x[1]
            v1 = tw[1] + tw[5] * x[0] - tw[3] * x[2]
            v2 = tw[2] + tw[3] * x[1] - tw[4] * x[0]
            w_vn = (tw[3] * (v1 * n[2] - v2 * n[1]) + tw[4] * (v2 * n[0] - v0 * n[2])
                    + tw[5] * (v0 * n[1] - v1 * n[0]))
            n_drift[m] = n[0] * tw[6] + n[1] * tw[7] + n[2] * tw[8] + pxn0 * tw[9] + pxn1 * tw[10] \
                + pxn2 * tw[11] + w_vn
            d[m] = gap
            d_dot[m] = n[0] * v0 + n[1] * v1 + n[2] * v2
            resting[m] = c == payload and gap < clearance
            if resting[m] and s_count + 2 <= slide_v.shape[0]:
                _tangent_rows(n, x, JdJ, support[c], tw, slide_jac, slide_drift, slide_v, s_count)
                s_count += 2
            m += 1
    return (n_jac[:m], n_drift[:m], d[:m], d_dot[:m], resting[:m], slide_jac[:s_count], slide_drift[:s_count],
            slide_v[:s_count])


@kernel
def _tangent_rows(n, x, JdJ, support, tw, jac, drift, speed, row):  # pragma: no cover - compiled
    """``τᵀJ``, ``τᵀH`` and ``τᵀċ`` at point ``x`` for two unit tangents ``τ ⟂ n`` (rows ``row``, ``row + 1``)."""
    nv = jac.shape[1]
    # A first tangent: n × the axis least aligned with n; the second: n × the first.
    e = np.zeros(3)
    k = 0
    for i in range(1, 3):
        if abs(n[i]) < abs(n[k]):
            k = i
    e[k] = 1.0
    t1 = np.array([n[1] * e[2] - n[2] * e[1], n[2] * e[0] - n[0] * e[2], n[0] * e[1] - n[1] * e[0]])
    t1 /= np.sqrt(t1[0] ** 2 + t1[1] ** 2 + t1[2] ** 2)
    t2 = np.array([n[1] * t1[2] - n[2] * t1[1], n[2] * t1[0] - n[0] * t1[2], n[0] * t1[1] - n[1] * t1[0]])
    v0 = tw[0] + tw[4] * x[2] - tw[5] * x[1]
    v1 = tw[1] + tw[5] * x[0] - tw[3] * x[2]
    v2 = tw[2] + tw[3] * x[1] - tw[4] * x[0]
    for r in range(2):
        tau = t1 if r == 0 else t2
        pxt0 = x[1] * tau[2] - x[2] * tau[1]
        pxt1 = x[2] * tau[0] - x[0] * tau[2]
        pxt2 = x[0] * tau[1] - x[1] * tau[0]
        for j in range(nv):
            jac[row + r, j] = (tau[0] * JdJ[0, j] + tau[1] * JdJ[1, j] + tau[2] * JdJ[2, j] + pxt0 * JdJ[3, j]
                               + pxt1 * JdJ[4, j] + pxt2 * JdJ[5, j]) * support[j]
        w_vt = (tw[3] * (v1 * tau[2] - v2 * tau[1]) + tw[4] * (v2 * tau[0] - v0 * tau[2])
                + tw[5] * (v0 * tau[1] - v1 * tau[0]))
        drift[row + r] = (tau[0] * tw[6] + tau[1] * tw[7] + tau[2] * tw[8] + pxt0 * tw[9] + pxt1 * tw[10]
                          + pxt2 * tw[11] + w_vt)
        speed[row + r] = tau[0] * v0 + tau[1] * v1 + tau[2] * v2
