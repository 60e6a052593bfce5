"""Weightings: joint weights W_q of the weighted least-norm solve (Eq. 4.19-4.24)."""

from .joint_limits import JointLimitAvoidance

__all__ = ["JointLimitAvoidance"]
