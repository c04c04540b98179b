"""Compiled forward kinematics of a revolute chain: joint frames and capsule axes at any ``θ``.

The certified stop (:mod:`shields.stop`) places the robot's capsules at a dozen instants of a
braking trajectory every control step, and the look-ahead rows need them at the next sample.
Pinocchio through its Python bindings costs about 30 µs a pass; this module reads the same
kinematic tree once from the Pinocchio model (built from the MJCF, the single source of the
geometry) into flat arrays and evaluates it in a compiled loop (about a microsecond for the
6-DOF arm). ``tests/test_shield_stop.py`` checks it against Pinocchio.

Conventions: joint ``i`` (1-based, Pinocchio's order; 0 is the world) has parent ``parent[i]``,
placement ``(rot[i], trans[i])`` in its parent's frame and a unit axis ``axis[i]`` in its own
frame; ``oMi = oMparent · placement · Rot(axis, θ_i)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shields._jit import kernel


class Chain(NamedTuple):
    """Flat kinematic tree of a revolute arm (module doc); index 0 is the world."""

    parent: np.ndarray  # (nj,) int
    rot: np.ndarray  # (nj, 3, 3)
    trans: np.ndarray  # (nj, 3)
    axis: np.ndarray  # (nj, 3)
    dof: np.ndarray  # (nj,) int, velocity index of joint i (−1 for the world)


def chain_from_pinocchio(model) -> Chain:
    """The :class:`Chain` of a Pinocchio model whose joints are all revolute (``RX/RY/RZ`` or unaligned).

    Raises:
        ValueError: a joint is not a one-dof revolute joint.
    """
    nj = model.njoints
    parent = np.zeros(nj, dtype=np.int64)
    rot = np.zeros((nj, 3, 3))
    trans = np.zeros((nj, 3))
    axis = np.zeros((nj, 3))
    dof = np.full(nj, -1, dtype=np.int64)
    rot[0] = np.eye(3)
    for i in range(1, nj):
        joint = model.joints[i]
        name = joint.shortname()
        if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            axis[i, "XYZ".index(name[-1])] = 1.0
        elif name == "JointModelRevoluteUnaligned":
            axis[i] = np.asarray(joint.extract().axis, dtype=float)
        else:
            raise ValueError(f"joint {model.names[i]!r} is {name}; the compiled kinematics handle revolute joints only")
        if joint.nv != 1:
            raise ValueError(f"joint {model.names[i]!r} has {joint.nv} dofs, expected 1")
        parent[i] = model.parents[i]
        placement = model.jointPlacements[i]
        rot[i] = placement.rotation
        trans[i] = placement.translation
        dof[i] = model.idx_vs[i]
    return Chain(parent, rot, trans, axis, dof)


@kernel
def joint_frames(q, parent, rot, trans, axis, dof):  # pragma: no cover - compiled
    """World rotations ``(nj, 3, 3)``, origins ``(nj, 3)`` and axes ``(nj, 3)`` of every joint at ``q``."""
    nj = parent.shape[0]
    R = np.empty((nj, 3, 3))
    o = np.empty((nj, 3))
    z = np.zeros((nj, 3))
    R[0] = rot[0]
    o[0] = trans[0]
    local = np.empty((3, 3))
    turn = np.empty((3, 3))
    for i in range(1, nj):
        p = parent[i]
        # Rodrigues: Rot(k, θ) = I + sin θ [k]× + (1 − cos θ) [k]×².
        kx, ky, kz = axis[i, 0], axis[i, 1], axis[i, 2]
        s, c = np.sin(q[dof[i]]), np.cos(q[dof[i]])
        v = 1.0 - c
        turn[0, 0], turn[0, 1], turn[0, 2] = c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s
        turn[1, 0], turn[1, 1], turn[1, 2] = ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s
        turn[2, 0], turn[2, 1], turn[2, 2] = kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v
        for r in range(3):
            for k in range(3):
                local[r, k] = rot[i, r, 0] * turn[0, k] + rot[i, r, 1] * turn[1, k] + rot[i, r, 2] * turn[2, k]
        for r in range(3):
            o[i, r] = o[p, r] + R[p, r, 0] * trans[i, 0] + R[p, r, 1] * trans[i, 1] + R[p, r, 2] * trans[i, 2]
            for k in range(3):
                R[i, r, k] = R[p, r, 0] * local[0, k] + R[p, r, 1] * local[1, k] + R[p, r, 2] * local[2, k]
        for r in range(3):
            z[i, r] = R[i, r, 0] * kx + R[i, r, 1] * ky + R[i, r, 2] * kz
    return R, o, z


@kernel
def capsule_axes(R, o, cap_joint, cap_local):  # pragma: no cover - compiled
    """World axis ends ``a, b`` ``(k, 3)`` of capsules fixed to joints ``cap_joint`` (local ends ``(k, 2, 3)``)."""
    k = cap_joint.shape[0]
    a = np.empty((k, 3))
    b = np.empty((k, 3))
    for c in range(k):
        j = cap_joint[c]
        for r in range(3):
            a[c, r] = o[j, r] + R[j, r, 0] * cap_local[c, 0, 0] + R[j, r, 1] * cap_local[c, 0, 1] \
                + R[j, r, 2] * cap_local[c, 0, 2]
            b[c, r] = o[j, r] + R[j, r, 0] * cap_local[c, 1, 0] + R[j, r, 1] * cap_local[c, 1, 1] \
                + R[j, r, 2] * cap_local[c, 1, 2]
    return a, b


@kernel
def origin_jacobian(o, z, dof, nv):  # pragma: no cover - compiled
    """``(12, nv)``: each dof's unit twist at the world origin (rows 0–2 ``o_i × z_i``, 3–5 ``z_i``), rows 6–11 zero.

    The layout of :attr:`rsis_gym.robot.Kinematics.jacobians` with ``J̇ = 0`` (positions and
    first-order terms only, as the look-ahead rows need).
    """
    J = np.zeros((12, nv))
    for i in range(1, o.shape[0]):
        v = dof[i]
        J[0, v] = o[i, 1] * z[i, 2] - o[i, 2] * z[i, 1]
        J[1, v] = o[i, 2] * z[i, 0] - o[i, 0] * z[i, 2]
        J[2, v] = o[i, 0] * z[i, 1] - o[i, 1] * z[i, 0]
        J[3, v], J[4, v], J[5, v] = z[i, 0], z[i, 1], z[i, 2]
    return J


@kernel
def origin_jacobian_rate(o, z, parent, dof, dq, J):  # pragma: no cover - compiled
    """Fill rows 6–11 of ``J`` (:func:`origin_jacobian`'s layout) with ``J̇`` at joint velocities ``dq``.

    Joint ``i``'s axis ``z_i`` and origin ``o_i`` are fixed in its parent's body, which turns at
    ``ω_p`` (the sum of the ancestors' ``z_j θ̇_j``): ``ż_i = ω_p × z_i``, ``ȯ_i = ȯ_p + ω_p × (o_i −
    o_p)``, so the column ``(o_i × z_i, z_i)`` changes at ``(ȯ_i × z_i + o_i × ż_i, ż_i)``. The
    layout of :attr:`rsis_gym.robot.Kinematics.jacobians` (Pinocchio's ``data.dJ``, world frame).
    """
    nj = o.shape[0]
    w = np.zeros((nj, 3))  # angular velocity of each joint's body (after its own rotation)
    v = np.zeros((nj, 3))  # velocity of each joint's origin
    for i in range(1, nj):
        p = parent[i]
        wp0, wp1, wp2 = w[p, 0], w[p, 1], w[p, 2]
        r0, r1, r2 = o[i, 0] - o[p, 0], o[i, 1] - o[p, 1], o[i, 2] - o[p, 2]
        v0 = v[p, 0] + wp1 * r2 - wp2 * r1
        v1 = v[p, 1] + wp2 * r0 - wp0 * r2
        v2 = v[p, 2] + wp0 * r1 - wp1 * r0
        z0, z1, z2 = z[i, 0], z[i, 1], z[i, 2]
        dz0, dz1, dz2 = wp1 * z2 - wp2 * z1, wp2 * z0 - wp0 * z2, wp0 * z1 - wp1 * z0
        c = dof[i]
        J[6, c] = (v1 * z2 - v2 * z1) + (o[i, 1] * dz2 - o[i, 2] * dz1)
        J[7, c] = (v2 * z0 - v0 * z2) + (o[i, 2] * dz0 - o[i, 0] * dz2)
        J[8, c] = (v0 * z1 - v1 * z0) + (o[i, 0] * dz1 - o[i, 1] * dz0)
        J[9, c], J[10, c], J[11, c] = dz0, dz1, dz2
        rate = dq[c]
        v[i, 0], v[i, 1], v[i, 2] = v0, v1, v2
        w[i, 0], w[i, 1], w[i, 2] = wp0 + z0 * rate, wp1 + z1 * rate, wp2 + z2 * rate


@kernel
def robot_kinematics(q, dq, parent, rot, trans, axis, dof, cap_joint, cap_local, nv):  # pragma: no cover - compiled
    """Capsule axes ``a, b`` ``(k, 3)``, ``J`` on ``J̇`` ``(12, nv)`` at ``(q, dq)``: Pinocchio's kinematics in one."""
    R, o, z = joint_frames(q, parent, rot, trans, axis, dof)
    a, b = capsule_axes(R, o, cap_joint, cap_local)
    J = origin_jacobian(o, z, dof, nv)
    origin_jacobian_rate(o, z, parent, dof, dq, J)
    return a, b, J


def lever_arms(chain: Chain, cap_joint: np.ndarray, cap_local: np.ndarray, support: np.ndarray) -> np.ndarray:
    """``(k, nv)`` bounds ``ℓ`` with ``‖ẋ‖ ≤ Σ_i |θ̇_i| ℓ[c, i]`` for every point ``x`` of capsule ``c``'s axis.

    A point turned by joint ``i`` moves at ``|θ̇_i|`` times its distance from the axis, which is at
    most its distance from the joint's origin: the sum of the translations from joint ``i`` down to
    the capsule's joint plus the farther local end point (triangle inequality), at any ``θ``.
    """
    k, nv = support.shape
    lever = np.zeros((k, nv))
    for c in range(k):
        reach = float(max(np.linalg.norm(cap_local[c, 0]), np.linalg.norm(cap_local[c, 1])))
        j = int(cap_joint[c])
        while j > 0:
            lever[c, int(chain.dof[j])] = reach * support[c, int(chain.dof[j])]
            reach += float(np.linalg.norm(chain.trans[j]))
            j = int(chain.parent[j])
    return lever
