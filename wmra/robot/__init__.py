"""Mobile manipulator model: an n-joint arm on a differential-drive platform, on Pinocchio.

The platform is a Pinocchio ``JointModelPlanar`` root joint. Its velocity is expressed in
the joint's own frame as (v_x, v_y, ω); a differential drive cannot move sideways
(v_y = 0), so the velocity vector of the whole robot is (SPEC section 2, Eq. 3.2-3.3)

    q̇ = [θ̇_1 … θ̇_n, Ṡ, φ̇]    (n + 2 entries)

with Ṡ = v_x the forward speed [m/s] and φ̇ = ω the yaw rate [rad/s]. The world-aligned
end-effector Jacobian J_GE = [J_GE_A  J_GE_P] of Eq. 3.38 is therefore Pinocchio's
LOCAL_WORLD_ALIGNED frame Jacobian restricted to the arm columns and the planar joint's
v_x and ω columns.

Frames (SPEC section 2): G the world (ground, z = 0 on the floor), P the platform frame
(the middle of the driving axle), A the arm base, E the end-effector.

Modules: :mod:`~wmra.robot.state` (:class:`State`, the configuration),
:mod:`~wmra.robot.description` (URDF / xacro loading and model helpers),
:mod:`~wmra.robot.manipulator` (:class:`MobileManipulator`) and
:mod:`~wmra.robot.kinematics` (:class:`Kinematics` of one state, :func:`manipulability`).
"""

from .description import ROOT_JOINT_NAME, load_description
from .kinematics import Kinematics, manipulability
from .manipulator import MobileManipulator
from .state import State

__all__ = [
    "ROOT_JOINT_NAME",
    "Kinematics",
    "MobileManipulator",
    "State",
    "load_description",
    "manipulability",
]
