"""Objectives: measures w(q) whose gradient the solver projects into the remaining null
space (Eq. 6.6).
"""

from .manipulability import ManipulabilityObjective

__all__ = ["ManipulabilityObjective"]
