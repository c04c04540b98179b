"""The certified stop: a braking manoeuvre verified against the hands' reachable sets (the shield's last line).

Industrial speed and separation monitoring (ISO/TS 15066) and reachability shields (SaRA) keep,
at every instant, a braking manoeuvre to standstill that provably touches nobody. This module
does the same for the sampled loop of the SSA shield:

* **Braking law.** Every joint brakes at its limit ``ū_i`` until it stops, with the input held
  over each period: ``u_i = −sign(θ̇_i) min(ū_i, |θ̇_i|/t_s)`` (:func:`braking_input`). Applied
  from a state on its own braking trajectory it continues that trajectory (time consistency).
* **Candidate.** The trajectory "``u`` for one period, then the braking law to standstill" from
  the current state ``(θ, θ̇)``: piecewise constant accelerations, so ``θ(t)`` is exact.
* **Hands' reachable sets.** A hand perceived at ``p`` with velocity ``v`` and radius ``r``
  (uncertainty included) whose speed and acceleration obey ``‖ṗ‖ ≤ v_max``, ``‖p̈‖ ≤ a_max``
  is at time ``t`` inside both balls ``B(p, R(t))`` with ``R(t) = ∫₀ᵗ min(‖v‖ + a_max τ,
  v_max) dτ`` and ``B(p + v t, a_max t²/2)``. Each family is nested along the true motion (the
  sets predicted from the hand's later state lie inside the earlier ones), so a trajectory
  verified against them stays verified when the hand is observed again within its bounds.
  The keep-out cylinder hand centres never enter (:mod:`shields.keep_out`) removes the capsule
  parts no hand can reach.
* **Verification.** The trajectory is sampled every ``Δ = t_s / substeps`` until standstill. A
  capsule point moves at most ``Σ_i |θ̇_i| ℓ_{c,i}`` (lever arms, :func:`shields._fk.lever_arms`),
  so the capsule within ``Δ/2`` of a sample lies within ``δ_c`` of its sampled axis; the pair is
  clear when the sampled axis is farther than ``r_c + r + δ_c + margin`` from one of the two
  balls (at the window's end time). Static workcell boxes are checked the same way, without
  growth: a capsule clear of a box by the cell clearance may not touch it.

The shield (:class:`shields.core.SafeSetAlgorithm`) executes SSA's input only when its
candidate trajectory is verified, else the braking law, which the previous step verified (its
candidate *was* this braking from the current state). By induction, within the human bounds and
with the commanded accelerations realised: **the robot is at standstill whenever a hand touches
it**, except that the tool may meet a hand it hands over to at a point speed of at most
``TOOL_SPEED`` (:mod:`shields.sources.humans`). The derivation and its assumptions are in
``docs/safety.md``.
"""

from __future__ import annotations

import numpy as np

from shields._box import segment_box
from shields._fk import capsule_axes, joint_frames
from shields._jit import kernel
from shields.keep_out import _clip

#: Longest braking the verifier follows [s]; a trajectory not at rest by then is not verified.
MAX_BRAKING_TIME = 5.0


@kernel
def braking_input(dq, u_bar, dt):  # pragma: no cover - compiled
    """The braking law ``u_i = −sign(θ̇_i) min(ū_i, |θ̇_i|/t_s)`` (module doc)."""
    u = np.empty(dq.shape[0])
    for i in range(dq.shape[0]):
        s = min(u_bar[i], abs(dq[i]) / dt)
        u[i] = -s if dq[i] > 0.0 else s if dq[i] < 0.0 else 0.0
    return u


@kernel
def _reach(speed, a_max, v_max, t):  # pragma: no cover - compiled
    """``∫₀ᵗ min(speed + a_max τ, v_max) dτ``: the farthest a hand moving at ``speed`` gets in ``t``."""
    speed = min(speed, v_max)
    if a_max <= 0.0 or speed >= v_max:  # no acceleration left (a fixed part: a_max = v_max = 0)
        return speed * t
    t_top = (v_max - speed) / a_max
    if t <= t_top:
        return speed * t + 0.5 * a_max * t * t
    return speed * t_top + 0.5 * a_max * t_top * t_top + v_max * (t - t_top)


@kernel
def _segment_point(a, b, p):  # pragma: no cover - compiled
    """Distance from point ``p`` to segment ``[a, b]``."""
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    den = max(ab0 * ab0 + ab1 * ab1 + ab2 * ab2, 1e-12)
    t = ((p[0] - a[0]) * ab0 + (p[1] - a[1]) * ab1 + (p[2] - a[2]) * ab2) / den
    t = min(max(t, 0.0), 1.0)
    e0, e1, e2 = a[0] + t * ab0 - p[0], a[1] + t * ab1 - p[1], a[2] + t * ab2 - p[2]
    return np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


@kernel
def _window_speed(a, b, vel, acc, tau, step, parent, o, z, dof, joint):  # pragma: no cover - compiled
    """Top speed of the points of segment ``[a, b]`` (fixed to ``joint``) at a window's two ends.

    ``ẋ = Σ_i θ̇_i z_i × (x − o_i)`` over the joints of the chain, largest at an end point of the
    segment (affine along it), with the joint rates at the window's start and end and the
    configuration at its start: exact at the start, first order in ``step`` at the end.
    """
    top = 0.0
    for k in range(2):
        t = tau if k == 0 else tau + step
        for end in range(2):
            p = a if end == 0 else b
            v0, v1, v2 = 0.0, 0.0, 0.0
            j = joint
            while j > 0:
                rate = vel[dof[j]] + acc[dof[j]] * t
                r0, r1, r2 = p[0] - o[j, 0], p[1] - o[j, 1], p[2] - o[j, 2]
                v0 += rate * (z[j, 1] * r2 - z[j, 2] * r1)
                v1 += rate * (z[j, 2] * r0 - z[j, 0] * r2)
                v2 += rate * (z[j, 0] * r1 - z[j, 1] * r0)
                j = parent[j]
            top = max(top, np.sqrt(v0 * v0 + v1 * v1 + v2 * v2))
    return top


@kernel
def verify_trajectory(q, dq, u, dt, u_bar, substeps, parent, rot, trans, axis, dof, cap_joint, cap_local,
                      cap_radius, lever, tool, hp, hv, hr, goal, a_max, v_max, hs, keep_out_radius, keep_out_height,
                      margin, box_centre, box_rot, box_half, cell_margin, tool_speed,
                      cell_guarded, creep=0.0):  # pragma: no cover - compiled
    """Verify "``u`` for one period, then brake to standstill" (module doc).

    The trajectory is cut into windows ``[s, s + Δ]``; a window in which no joint moves is at
    standstill and needs no check (a hand may touch a robot at rest). In a moving window every
    capsule point stays within ``δ_c = Δ Σ_i max|θ̇_i| ℓ_{c,i}`` of its axis at ``s``
    (``max|θ̇_i|`` over the window: the larger end, the velocity being linear in it).

    Args (arrays as in :class:`shields._fk.Chain`; capsules ``(k, …)``): ``lever`` ``(k, nv)``;
    ``tool`` ``(k,)`` bool, parts allowed to touch the ``goal`` hands in a window where no point of
    theirs moves faster than ``tool_speed`` [m/s] at the window's ends (:func:`_window_speed`:
    sampled every ``Δ``, not a bound over the window); hands ``hp, hv`` ``(H, 3)``,
    ``hr`` ``(H,)`` radii with uncertainty, ``goal`` ``(H,)`` bool, ``a_max``, ``v_max`` ``(H,)``
    each hand's (part's) acceleration and speed bounds, ``hs`` ``(H,)`` a part's current speed
    bound where it obeys a speed profile (``HumanEstimate.speed_bound``: ``a_max`` is then the
    profile's growth rate, so only the ball around its position applies), ``−inf`` for a part
    with an acceleration bound; boxes ``(B, …)``; the cell
    clearance ``cell_margin`` [m]: a capsule that starts at least that far from a box may not touch
    it; one that starts closer (the tool at a grasp) is not checked against that box;
    ``cell_guarded`` ``(k,)`` bool: the capsules checked against the cell at all (the links, not
    a carried workpiece, which comes from the table). ``creep`` (``ρ ≥ 0``): the realised braking
    may end with a residual joint speed of up to ``ρ`` times each joint's speed at the start of the
    last braking period (the tracking error of assumption A3, larger with a carried workpiece); the
    trajectory is then checked for one more period from that residual, braked to rest (``0``: no
    such period).

    Returns:
        ``(verified, clearance, time, capsule, other)``: the smallest clearance margin found [m]
        (``≥ 0`` where verified; ``inf`` when nothing moves), the trajectory time it occurred at
        [s], and its pair: the capsule's index in ``cap_joint`` and the hand's index, or
        ``−1 − box`` for a workcell box (``−1, 0`` when nothing was checked).
    """
    nv = q.shape[0]
    k = cap_joint.shape[0]
    H = hp.shape[0]
    B = box_centre.shape[0]
    step = dt / substeps
    theta, vel, acc = q.copy(), dq.copy(), u.copy()
    speed_h = np.empty(H)
    hr_max = 0.0
    for h in range(H):
        speed_h[h] = max(np.sqrt(hv[h, 0] ** 2 + hv[h, 1] ** 2 + hv[h, 2] ** 2), hs[h])
        hr_max = max(hr_max, hr[h])
    cell_floor = np.empty((k, B))
    worst, worst_t, worst_c, worst_o = np.inf, 0.0, -1, 0
    x, w, centre, delta = np.empty(nv), np.empty(nv), np.empty(3), np.empty(k)
    tool_fast = np.zeros(k, dtype=np.bool_)
    last_speed = np.zeros(nv)
    crept = creep <= 0.0
    first = True
    period = 0
    while True:
        if period > 0:
            acc = braking_input(vel, u_bar, dt)
        if not _moves(vel, acc):
            if crept:
                break  # at rest from here on
            crept = True  # the residual of an imperfect stop (A3), braked in one more period
            for i in range(nv):
                vel[i] = creep * last_speed[i]
            if not _moves(vel, np.zeros(nv)):
                break
            acc = braking_input(vel, u_bar, dt)
        for i in range(nv):
            last_speed[i] = vel[i]
        for m in range(substeps):
            tau = m * step
            t = period * dt + tau
            if t > MAX_BRAKING_TIME:
                return False, -np.inf, t, -1, 0
            moving = _window_state(theta, vel, acc, tau, step, x, w)
            R, o, z = joint_frames(x, parent, rot, trans, axis, dof)
            a, b = capsule_axes(R, o, cap_joint, cap_local)
            d_max = capsule_sweeps(w, lever, step, delta)
            for c in range(k):
                if tool[c]:  # the tool's true top speed over the window (for the hands it may meet)
                    tool_fast[c] = _window_speed(a[c], b[c], vel, acc, tau, step, parent, o, z, dof,
                                                 cap_joint[c]) > tool_speed
            clear, c, bx = _cell_clearance(a, b, cap_radius, delta, box_centre, box_rot, box_half, cell_margin,
                                           cell_guarded, cell_floor, first)
            if moving and clear < worst:  # the cell, from the first sample on
                worst, worst_t, worst_c, worst_o = clear, t, c, -1 - bx
            first = False
            if H == 0 or not moving:
                continue
            ac, bc, reachable = _clip(a, b, cap_radius, keep_out_radius, keep_out_height, hr_max + d_max + margin)
            clear, c, h = _hand_clearance(ac, bc, reachable, cap_radius, delta, margin, hp, hv, hr, speed_h, goal,
                                          tool, tool_fast, a_max, v_max, hs, t, step, centre, worst)
            if clear < worst:
                worst, worst_t, worst_c, worst_o = clear, t, c, h
        for i in range(nv):
            theta[i] += vel[i] * dt + 0.5 * acc[i] * dt * dt
            v_new = vel[i] + acc[i] * dt
            # The braking law ends exactly at rest (−θ̇/t_s over the last period).
            vel[i] = 0.0 if period > 0 and abs(v_new) <= 1e-9 * (1.0 + abs(vel[i])) else v_new
        period += 1
    return worst >= 0.0, worst, worst_t, worst_c, worst_o


@kernel
def _moves(vel, acc):  # pragma: no cover - compiled
    """Some joint has a non-zero velocity or acceleration."""
    for i in range(vel.shape[0]):
        if vel[i] != 0.0 or acc[i] != 0.0:
            return True
    return False


@kernel
def _window_state(theta, vel, acc, tau, step, x, w):  # pragma: no cover - compiled
    """Pose ``x`` at ``τ`` of the period and each joint's top speed ``w`` over ``[τ, τ + Δ]``; whether any moves."""
    moving = False
    for i in range(theta.shape[0]):
        x[i] = theta[i] + vel[i] * tau + 0.5 * acc[i] * tau * tau
        w[i] = max(abs(vel[i] + acc[i] * tau), abs(vel[i] + acc[i] * (tau + step)))
        if w[i] != 0.0:
            moving = True
    return moving


@kernel
def capsule_sweeps(w, lever, step, delta):  # pragma: no cover - compiled
    """``delta[c] = Δ Σ_i w_i ℓ_{c,i}``: how far capsule ``c`` moves in ``Δ`` at joint speeds ``≤ w``; the largest."""
    d_max = 0.0
    for c in range(lever.shape[0]):
        s = 0.0
        for i in range(w.shape[0]):
            s += w[i] * lever[c, i]
        delta[c] = step * s
        d_max = max(d_max, delta[c])
    return d_max


@kernel
def _cell_clearance(a, b, cap_radius, delta, box_centre, box_rot, box_half, cell_margin, cell_guarded, cell_floor,
                    first):  # pragma: no cover - compiled
    """Smallest clearance of the guarded capsules (grown by their sweep ``delta``) to the cell's boxes in one window.

    At the ``first`` window each pair's floor is set: ``0`` for a capsule at least ``cell_margin``
    from the box, ``−∞`` (exempt) for one already closer (a workpiece resting on the table).
    Returns ``(clearance, capsule, box)``; ``(inf, −1, 0)`` without a box or guarded capsule.
    """
    worst, worst_c, worst_b = np.inf, -1, 0
    for bx in range(box_centre.shape[0]):
        for c in range(a.shape[0]):
            if not cell_guarded[c]:
                continue
            dist, _, _, _ = segment_box(a[c], b[c], box_centre[bx], box_rot[bx], box_half[bx])
            gap = dist - cap_radius[c]
            if first:
                cell_floor[c, bx] = 0.0 if gap >= cell_margin else -np.inf
            clear = gap - delta[c] - cell_floor[c, bx]
            if clear < worst:
                worst, worst_c, worst_b = clear, c, bx
    return worst, worst_c, worst_b


@kernel
def _hand_clearance(ac, bc, reachable, cap_radius, delta, margin, hp, hv, hr, speed_h, goal, tool, tool_fast, a_max,
                    v_max, hs, t, step, centre, bound=np.inf):  # pragma: no cover - compiled
    """Smallest clearance of the (clipped) capsules to every hand's reachable set over ``[t, t + Δ]``.

    A hand is within ``r1`` (its bounded reach from where it is) of its position and within
    ``r2`` of its constant-velocity extrapolation (a part with a speed profile, ``hs > −inf``: only
    ``r1``); the clearance is the larger of the two bounds.
    Unreachable capsules, and the tool meeting a hand it hands over to slowly, are skipped, and
    so is a hand whose clearance to the sphere around every checked capsule point is at least
    ``bound`` (the caller's smallest clearance so far, which the hand then cannot lower).
    Returns ``(clearance, capsule, hand)``; ``(inf, −1, 0)`` when nothing is checked.
    """
    worst, worst_c, worst_h = np.inf, -1, 0
    t_hi = t + step
    # A sphere (centre s, radius rs) around every reachable axis, and the largest capsule growth.
    s0 = s1 = s2 = 0.0
    n = 0
    grow = 0.0
    for c in range(ac.shape[0]):
        if reachable[c]:
            s0 += ac[c, 0] + bc[c, 0]
            s1 += ac[c, 1] + bc[c, 1]
            s2 += ac[c, 2] + bc[c, 2]
            n += 2
            grow = max(grow, cap_radius[c] + delta[c])
    if n == 0:
        return worst, worst_c, worst_h
    s0, s1, s2 = s0 / n, s1 / n, s2 / n
    rs = 0.0
    for c in range(ac.shape[0]):
        if reachable[c]:
            rs = max(rs, np.sqrt((ac[c, 0] - s0) ** 2 + (ac[c, 1] - s1) ** 2 + (ac[c, 2] - s2) ** 2),
                     np.sqrt((bc[c, 0] - s0) ** 2 + (bc[c, 1] - s1) ** 2 + (bc[c, 2] - s2) ** 2))
    for h in range(hp.shape[0]):
        r1 = _reach(speed_h[h], a_max[h], v_max[h], t_hi)
        far = np.sqrt((hp[h, 0] - s0) ** 2 + (hp[h, 1] - s1) ** 2 + (hp[h, 2] - s2) ** 2) - rs
        if far - grow - hr[h] - margin - r1 >= min(bound, worst):  # ≤ every clear1 of this hand, ≤ clear
            continue
        r2 = 0.5 * a_max[h] * t_hi * t_hi + speed_h[h] * step
        for j in range(3):
            centre[j] = hp[h, j] + hv[h, j] * t
        for c in range(ac.shape[0]):
            if not reachable[c] or (goal[h] and tool[c] and not tool_fast[c]):
                continue
            base = cap_radius[c] + hr[h] + delta[c] + margin
            clear1 = _segment_point(ac[c], bc[c], hp[h]) - base - r1
            clear2 = _segment_point(ac[c], bc[c], centre) - base - r2
            clear = max(clear1, clear2) if hs[h] == -np.inf else clear1
            if clear < worst:
                worst, worst_c, worst_h = clear, c, h
    return worst, worst_c, worst_h
