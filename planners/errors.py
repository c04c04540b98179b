"""The planners' exceptions (a small tree, as qpsolvers': ``PlannerError`` → problem, solver)."""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error the planners raise."""


class ProblemError(PlannerError, ValueError):
    """Bad input to a planning problem: wrong shape, NaN/inf, horizon too short, bad option."""


class InfeasibleStartError(ProblemError):
    """The fixed boundary conditions (θ^0 = r^0, θ^h = r^h) violate the joint limits Γ."""


class SolverError(PlannerError, RuntimeError):
    """A solver failed in a way that leaves no usable trajectory."""
