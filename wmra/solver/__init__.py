"""Solvers: generalised inverses, the priority stack and its report."""

from .inverses import damped_inverse, pinv, sr_damping, sr_inverse, weighted_least_norm
from .report import LevelReport, SolveReport
from .solve import solve, stack_jacobian
from .stack import Level, SRDamping, Stack

__all__ = [
    "Level",
    "LevelReport",
    "SRDamping",
    "SolveReport",
    "Stack",
    "damped_inverse",
    "pinv",
    "solve",
    "sr_damping",
    "sr_inverse",
    "stack_jacobian",
    "weighted_least_norm",
]
