"""Long-term, efficiency-oriented planning (paper Sections III-C, V, VII-B).

Modules, one idea each: :mod:`~planners.problem` (the trajectory problem of eq. 21/22),
:mod:`~planners.constraints` (its non-convex state constraints), :mod:`~planners.errors` and
:mod:`~planners.results` (what solvers raise and return), :mod:`~planners.prediction` (human
prediction, and the predicted spheres a problem takes), :mod:`~planners.cfs` (the Convex
Feasible Set algorithm, eq. 19–20) and :mod:`~planners.cfs_qp` (its QP, by DAQP or OSQP),
:mod:`~planners.baselines` (SQP and IPOPT on the same problem), :mod:`~planners.reference`
(pick-and-place phase references, Fig. 12), :mod:`~planners.tracking` (the tracking
controller), :mod:`~planners.rsis_policy` (the parallel planner, Fig. 4–5), :mod:`~planners.ik`
and :mod:`~planners.expert` (IK and the scripted reference policies).
"""

from planners.baselines import IPOPT, SLSQP
from planners.cfs import CFS, CFSOptions
from planners.constraints import (
    CapsuleAbovePlane,
    CapsuleSphereCollision,
    FrameCone,
    FrameHalfspace,
    StateConstraint,
)
from planners.errors import InfeasibleStartError, PlannerError, ProblemError, SolverError
from planners.prediction import HumanPrediction
from planners.problem import LinearConstraints, Linearization, QuadraticCost, TrajectoryProblem
from planners.reference import PhaseReference, linear_reference, pick_place_reference
from planners.results import PlanResult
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
