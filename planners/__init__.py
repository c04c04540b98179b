"""Long-term, efficiency-oriented planning (paper Sections III-C, V, VII-B).

Modules, one idea each: :mod:`~planners.problem` (the trajectory problem of eq. 21/22, its
constraints and errors), :mod:`~planners.cfs` (the Convex Feasible Set algorithm, eq. 19–20)
and :mod:`~planners.cfs_qp` (its QP, by DAQP or OSQP), :mod:`~planners.baselines` (SQP and
IPOPT on the same problem),
:mod:`~planners.reference` (pick-and-place phase references, Fig. 12), :mod:`~planners.tracking`
(the tracking controller), :mod:`~planners.rsis_policy` (the parallel planner, Fig. 4–5),
:mod:`~planners.ik` and :mod:`~planners.expert` (IK and the scripted reference policies).
"""

from planners.baselines import IPOPT, SLSQP
from planners.cfs import CFS, CFSOptions
from planners.problem import (
    CapsuleAbovePlane,
    CapsuleSphereCollision,
    FrameCone,
    FrameHalfspace,
    HumanPrediction,
    InfeasibleStartError,
    LinearConstraints,
    Linearization,
    PlannerError,
    PlanResult,
    ProblemError,
    QuadraticCost,
    SolverError,
    StateConstraint,
    TrajectoryProblem,
)
from planners.reference import PhaseReference, linear_reference, pick_place_reference
from planners.rsis_policy import PlanRecord, RSISOptions, RSISPolicy
from planners.tracking import Plan, TrajectoryTracker

__all__ = [
    "CFS",
    "CFSOptions",
    "CapsuleAbovePlane",
    "CapsuleSphereCollision",
    "FrameCone",
    "FrameHalfspace",
    "HumanPrediction",
    "IPOPT",
    "InfeasibleStartError",
    "LinearConstraints",
    "Linearization",
    "Plan",
    "PlanRecord",
    "PlanResult",
    "PhaseReference",
    "PlannerError",
    "ProblemError",
    "QuadraticCost",
    "RSISOptions",
    "RSISPolicy",
    "SLSQP",
    "SolverError",
    "StateConstraint",
    "TrajectoryProblem",
    "TrajectoryTracker",
    "linear_reference",
    "pick_place_reference",
]
