"""What the shield keeps the robot away from: constraint sources, each turning the state into rows of ``U_S``.

A source is an object with a ``name``, ``max_rows`` (rows it may add at one step, for the QP's
fixed sparsity) and ``rows(step) -> SourceRows | None`` (``G u ≤ h`` for the step, linear in the
joint acceleration ``u``, plus the safety index and distance it saw). The shield stacks the rows
of its sources (:class:`shields.core.SafeSetAlgorithm`, argument ``sources``) and projects onto
them and the joint-limit interval Γ ∩ Ω (:mod:`shields.joint_limits`), as mink stacks its
limits. A new kind of constraint is one new module here:

* :mod:`~shields.sources.humans` — the obstacle hands (eq. 12–13, sampled) and the other hands
  (every part but the tool keeps ``d_min``; the tool approaches them at a bounded speed);
* :mod:`~shields.sources.workcell` — the static cell (table, fixtures) read from the scene's
  ``cell/`` geoms.
"""

from __future__ import annotations

from shields.sources.base import ConstraintSource, SourceRows, Step
from shields.sources.humans import HumanSource
from shields.sources.workcell import WorkcellSource

__all__ = ["ConstraintSource", "HumanSource", "SourceRows", "Step", "WorkcellSource", "default_sources"]


def default_sources() -> list[ConstraintSource]:
    """The shield's default sources: the humans and the static workcell."""
    return [HumanSource(), WorkcellSource()]
