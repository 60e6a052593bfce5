"""A robot's kinematic chain as flat arrays, for the fast path's compiled kinematics.

:class:`~wmra.solver.fast.FastSolver` computes forward kinematics and the two frame
Jacobians it needs (E and P, world-aligned) inside its compiled kernel
(:func:`wmra.solver._fk.fk`) rather than through four Pinocchio calls. The chain is
read from the robot's Pinocchio model: each joint's parent, placement, type and axis, and
the placements of frames E and P on their parent joints. Every joint a
:class:`~wmra.robot.MobileManipulator` admits is covered (the planar root; revolute,
continuous and prismatic arm joints, aligned or not). ``tests/test_fast.py`` checks the
result against Pinocchio on random configurations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ModelError
from ..robot import MobileManipulator
from . import _fk as K  # noqa: N812 - the kernels' namespace

__all__ = ["CompiledChain", "compile_chain"]

_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
_ALIGNED = {
    **{f"JointModelR{a}": (K.J_REVOLUTE, a) for a in "XYZ"},
    **{f"JointModelRUB{a}": (K.J_REVOLUTE, a) for a in "XYZ"},
    **{f"JointModelP{a}": (K.J_PRISMATIC, a) for a in "XYZ"},
}
_UNALIGNED = {
    "JointModelRevoluteUnaligned": K.J_REVOLUTE,
    "JointModelRevoluteUnboundedUnaligned": K.J_REVOLUTE,
    "JointModelPrismaticUnaligned": K.J_PRISMATIC,
}


@dataclass(frozen=True)
class CompiledChain:
    """The arrays :func:`wmra.solver._fk.fk` reads.

    Attributes:
        ci: Integers: header (joints, E's and P's parent joints, nv); per joint (parent,
            type, arm index); per velocity column (joint, rotational 1/0, E depends on it,
            P depends on it).
        cf: Floats [m]: per joint its placement in the parent (R row-major, p) and axis;
            E's and P's placements in their joints; per velocity column its axis in the
            joint's frame.
    """

    ci: np.ndarray
    cf: np.ndarray


def compile_chain(robot: MobileManipulator) -> CompiledChain:
    """Read ``robot``'s chain from its Pinocchio model.

    Raises:
        ModelError: A joint type the compiled kinematics does not know (the message lists
            the known ones).
    """
    model = robot.model
    nj = model.njoints
    arm_index = {jid: i for i, jid in enumerate(robot.joint_ids)}
    ci = [nj, 0, 0, robot.nv, 0, K.J_NONE, -1]
    cf = [0.0] * K.CF_JOINT
    axes: dict[int, tuple[float, float, float]] = {}
    q0 = pin.neutral(model)
    for j in range(1, nj):
        joint = model.joints[j]
        name = joint.shortname()
        if j == 1 and name == "JointModelPlanar":
            typ, axis, ai = K.J_PLANAR, (0.0, 0.0, 1.0), -1
        elif name in _ALIGNED:
            typ, letter = _ALIGNED[name]
            axis, ai = _AXES[letter], arm_index[j]
        elif name in _UNALIGNED:
            typ = _UNALIGNED[name]
            axis = _unaligned_axis(joint, typ, q0)
            ai = arm_index[j]
        else:
            known = sorted(["JointModelPlanar (root)", *_ALIGNED, *_UNALIGNED])
            raise ModelError(
                f"joint {model.names[j]!r} is a {name}, which the compiled kinematics does "
                f"not cover; covered: {', '.join(known)}"
            )
        axes[j] = axis
        M = model.jointPlacements[j]
        ci += [int(model.parents[j]), typ, ai]
        cf += [*M.rotation.reshape(-1), *M.translation, *axis]
    supports = {}
    for f, fid in enumerate((robot.ee_frame_id, robot.platform_frame_id)):
        frame = model.frames[fid]
        ci[1 + f] = int(frame.parentJoint)
        supports[f] = set(model.supports[frame.parentJoint])
        cf += [*frame.placement.rotation.reshape(-1), *frame.placement.translation]
    # velocity columns [θ̇_1..θ̇_n, Ṡ, φ̇]: Ṡ is the planar joint's local v_x, φ̇ its ω_z
    cols = [(jid, axes[jid], model.joints[jid].shortname()) for jid in robot.joint_ids]
    columns = [(jid, int(not _is_prismatic(name)), axis) for jid, axis, name in cols]
    columns += [(1, 0, (1.0, 0.0, 0.0)), (1, 1, (0.0, 0.0, 1.0))]
    for jid, rot, axis in columns:
        ci += [jid, rot, int(jid in supports[0]), int(jid in supports[1])]
        cf += list(axis)
    return CompiledChain(np.array(ci, dtype=np.int64), np.array(cf, dtype=float))


def _unaligned_axis(joint: pin.JointModel, typ: int, q0: np.ndarray) -> tuple[float, ...]:
    """A 1-DoF joint's axis from its motion subspace S (not every joint type exposes
    ``axis`` in Python): the angular part for a revolute joint, the linear part for a
    prismatic one.
    """
    jdata = joint.createData()
    joint.calc(jdata, q0)
    S = np.asarray(jdata.S).reshape(6)
    axis = S[3:] if typ == K.J_REVOLUTE else S[:3]
    return tuple(float(a) for a in axis)


def _is_prismatic(shortname: str) -> bool:
    return shortname.startswith("JointModelP") and shortname != "JointModelPlanar"
