"""Vectorised distances between capsules and spheres, with witness points.

Capsules are segments ``[a, b]`` swept by a radius; spheres are points swept by a radius. All
functions broadcast over leading axes, so one call handles every robot-capsule / human-part
pair of a control step (the paper's ``d = ‖c − p_r‖``, Section IV-D, with ``c`` the closest point
on the robot). Measured against ``coal`` for the pair counts of this project (≤ 7 capsules ×
2 hands) a single NumPy call is faster than per-pair library calls: see ``scripts/bench_env.py``.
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


def segment_point(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> SegmentPoint:
    """Closest point on segment ``[a, b]`` to ``p`` (arrays ``(..., 3)``, broadcast)."""
    ab = b - a
    denom = np.einsum("...i,...i->...", ab, ab)
    t = np.einsum("...i,...i->...", p - a, ab) / np.maximum(denom, _EPS)
    t = np.clip(t, 0.0, 1.0)
    c = a + t[..., None] * ab
    return SegmentPoint(np.linalg.norm(c - p, axis=-1), t, c)


def segment_segment(
    a1: np.ndarray, b1: np.ndarray, a2: np.ndarray, b2: np.ndarray
) -> SegmentSegment:
    """Closest points between segments ``[a1, b1]`` and ``[a2, b2]`` (arrays ``(..., 3)``).

    Handles degenerate (zero-length) and parallel segments. For parallel segments the witness
    pair is one of the (non-unique) closest pairs.
    """
    d1 = b1 - a1
    d2 = b2 - a2
    r = a1 - a2
    aa = np.einsum("...i,...i->...", d1, d1)
    ee = np.einsum("...i,...i->...", d2, d2)
    ff = np.einsum("...i,...i->...", d2, r)
    cc = np.einsum("...i,...i->...", d1, r)
    bb = np.einsum("...i,...i->...", d1, d2)
    denom = aa * ee - bb * bb
    safe_aa = np.maximum(aa, _EPS)
    safe_ee = np.maximum(ee, _EPS)
    # Unconstrained s on the infinite lines; parallel (or degenerate) lines pick s = 0.
    general = denom > _EPS * np.maximum(aa * ee, _EPS)
    s = np.where(general, (bb * ff - cc * ee) / np.where(general, denom, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = np.where(ee <= _EPS, 0.0, (bb * s + ff) / safe_ee)
    # Where t leaves [0, 1] (or segment 2 is a point), clamp t and re-minimise over s.
    t_clamped = np.clip(t, 0.0, 1.0)
    redo = (t != t_clamped) | (ee <= _EPS)
    s = np.where(redo, np.clip((bb * t_clamped - cc) / safe_aa, 0.0, 1.0), s)
    s = np.where(aa <= _EPS, 0.0, s)
    t = t_clamped
    c1 = a1 + s[..., None] * d1
    c2 = a2 + t[..., None] * d2
    return SegmentSegment(np.linalg.norm(c1 - c2, axis=-1), s, t, c1, c2)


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
