"""Vectorised distances between capsules and spheres, with witness points.

Capsules are segments ``[a, b]`` swept by a radius; spheres are points swept by a radius. All
functions broadcast over leading axes, so one call handles every robot-capsule / human-part
pair of a control step (the paper's ``d = ‖c − p_r‖``, Section IV-D, with ``c`` the closest point
on the robot). ``scripts/bench_distance.py`` times them against per-pair ``coal`` and MuJoCo
``mj_geomDistance`` calls for the pair counts of this project (7 capsules × 2 hands, 7 × 7
capsules). Needs NumPy ≥ 2.0 (``np.vecdot``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

_EPS = 1e-12


class SegmentPoint(NamedTuple):
    """Closest point ``c`` on segment ``[a, b]`` to point ``p``.

    Attributes:
        distance: ``‖c − p‖`` in [m] (centre-line distance, radii not subtracted).
        t: position of ``c`` along the segment, ``c = a + t (b − a)``, ``t ∈ [0, 1]``.
        closest: ``c`` in [m].
    """

    distance: np.ndarray
    t: np.ndarray
    closest: np.ndarray


class SegmentSegment(NamedTuple):
    """Closest points ``c1 = a1 + s (b1 − a1)`` and ``c2 = a2 + t (b2 − a2)`` of two segments."""

    distance: np.ndarray
    s: np.ndarray
    t: np.ndarray
    closest1: np.ndarray
    closest2: np.ndarray


def _clip01(x: np.ndarray) -> np.ndarray:
    # np.minimum/np.maximum: ~2× faster than np.clip on small arrays.
    return np.minimum(np.maximum(x, 0.0), 1.0)


def segment_point(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> SegmentPoint:
    """Closest point on segment ``[a, b]`` to ``p`` (arrays ``(..., 3)``, broadcast).

    A zero-length segment (``a = b``) gives ``t = 0`` and ``c = a``.
    """
    ab = b - a
    t = _clip01(np.vecdot(p - a, ab) / np.maximum(np.vecdot(ab, ab), _EPS))
    c = a + t[..., None] * ab
    d = c - p
    return SegmentPoint(np.sqrt(np.vecdot(d, d)), t, c)


def segment_segment(a1: np.ndarray, b1: np.ndarray, a2: np.ndarray, b2: np.ndarray) -> SegmentSegment:
    """Closest points between segments ``[a1, b1]`` and ``[a2, b2]`` (arrays ``(..., 3)``, broadcast).

    Handles degenerate (zero-length) and parallel segments (Ericson, *Real-Time Collision
    Detection*, 5.1.9). For parallel segments the witness pair is one of the (non-unique) closest
    pairs; a zero-length segment gets ``s = 0`` (or ``t = 0``).
    """
    d1 = b1 - a1
    d2 = b2 - a2
    r = a1 - a2
    aa = np.vecdot(d1, d1)
    ee = np.vecdot(d2, d2)
    ff = np.vecdot(d2, r)
    cc = np.vecdot(d1, r)
    bb = np.vecdot(d1, d2)
    denom = aa * ee - bb * bb
    point1 = aa <= _EPS
    point2 = ee <= _EPS
    # Unconstrained s on the infinite lines; parallel (or degenerate) lines pick s = 0.
    general = denom > _EPS * np.maximum(aa * ee, _EPS)
    s = _clip01(np.where(general, bb * ff - cc * ee, 0.0) / np.where(general, denom, 1.0))
    t = np.where(point2, 0.0, (bb * s + ff) / np.maximum(ee, _EPS))
    # Where t leaves [0, 1] (or segment 2 is a point), clamp t and re-minimise over s.
    t_clamped = _clip01(t)
    redo = (t != t_clamped) | point2
    s = np.where(redo, _clip01((bb * t_clamped - cc) / np.maximum(aa, _EPS)), s)
    s = np.where(point1, 0.0, s)
    c1 = a1 + s[..., None] * d1
    c2 = a2 + t_clamped[..., None] * d2
    d = c1 - c2
    return SegmentSegment(np.sqrt(np.vecdot(d, d)), s, t_clamped, c1, c2)


def capsule_sphere_distance(
    a: np.ndarray, b: np.ndarray, capsule_radius: np.ndarray, center: np.ndarray, sphere_radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed surface distance between capsules and spheres, and the witness point on the axis.

    Returns:
        ``(distance, closest)``: ``distance = ‖c − p‖ − r_capsule − r_sphere`` in [m] (negative
        when they overlap) and ``c``, the closest point on each capsule's axis.
    """
    sp = segment_point(a, b, center)
    return sp.distance - capsule_radius - sphere_radius, sp.closest
