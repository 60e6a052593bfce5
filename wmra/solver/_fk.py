"""Compiled forward kinematics of a serial chain on a planar base (the fast path's
``kinematics="compiled"``; :mod:`wmra.solver.chain` packs a robot into its arrays).

Each joint's placement is a fixed parent-to-joint transform times the joint's own motion
(a rotation about, or a translation along, its unit axis); the world-aligned Jacobian
columns are the joints' world twists (ω × (p_frame − p_joint), ω) — SPEC section 4.
Plain loops, compiled by numba when it is installed, plain Python otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = [
    "CF_JOINT",
    "CI_HEADER",
    "J_NONE",
    "J_PLANAR",
    "J_PRISMATIC",
    "J_REVOLUTE",
    "fk",
    "fk_kernel",
    "kin_size",
]


# -- ---------------------------------------------------------------
# joint types of a compiled chain
J_NONE, J_REVOLUTE, J_PRISMATIC, J_PLANAR = 0, 1, 2, 3
#: ``ci`` header: joints (universe included), E's parent joint, P's parent joint, nv
CI_HEADER = 4
#: floats per joint in ``cf``: placement R (row-major), p, axis
CF_JOINT = 15


def kin_size(nv: int) -> int:
    """Length of the ``kin`` buffer: T_ee, T_p (4 × 4 each), J_ee, J_p (6 × nv each)."""
    return 32 + 12 * nv


@njit(cache=True)
def fk(ci, cf, arm, base, kin):
    """Forward kinematics of a compiled chain into ``kin``: T_ee, T_p, J_ee, J_p.

    The same quantities as ``pin.computeJointJacobians`` + ``updateFramePlacement`` +
    ``getFrameJacobian(LOCAL_WORLD_ALIGNED)`` on the chain's Pinocchio model, with the
    Jacobians over ``[θ̇.., Ṡ, φ̇]`` (``tests/test_fast.py`` compares them).

    ``oMi = oMparent · placement · M(q)``: M is a rotation by θ about the joint's axis
    (revolute), a translation by its length along the axis (prismatic), or
    ``[R_z(φ), (x, y, 0)]`` (the planar base). A column of the world-aligned Jacobian at a
    frame's origin p_f for a joint frame (R_i, p_i) and local axis a: rotational
    ``[ω × (p_f − p_i); ω]`` with ω = R_i a; translational ``[R_i a; 0]``.
    """
    nj, f_ee, f_p, nv = ci[0], ci[1], ci[2], ci[3]
    R = np.empty((nj, 3, 3))
    p = np.empty((nj, 3))
    for a in range(3):
        p[0, a] = 0.0
        for b in range(3):
            R[0, a, b] = 1.0 if a == b else 0.0
    Rl = np.empty((3, 3))
    for j in range(1, nj):
        parent, typ, ai = (
            ci[CI_HEADER + 3 * j],
            ci[CI_HEADER + 3 * j + 1],
            ci[CI_HEADER + 3 * j + 2],
        )
        o = CF_JOINT * j
        # parent · placement
        for a in range(3):
            t = p[parent, a]
            for c in range(3):
                t += R[parent, a, c] * cf[o + 9 + c]
            p[j, a] = t
            for b in range(3):
                t = 0.0
                for c in range(3):
                    t += R[parent, a, c] * cf[o + 3 * c + b]
                R[j, a, b] = t
        if typ == J_REVOLUTE or typ == J_PLANAR:
            if typ == J_REVOLUTE:
                th = arm[ai]
                ux, uy, uz = cf[o + 12], cf[o + 13], cf[o + 14]
            else:
                th = base[2]
                ux, uy, uz = 0.0, 0.0, 1.0
                for a in range(3):  # the translation (x, y, 0) in the joint's parent frame
                    p[j, a] += R[j, a, 0] * base[0] + R[j, a, 1] * base[1]
            c_, s_ = math.cos(th), math.sin(th)
            v = 1.0 - c_
            # Rodrigues: R(u, θ) = c I + s [u]× + (1 − c) u uᵀ
            Rl[0, 0] = c_ + ux * ux * v
            Rl[0, 1] = ux * uy * v - uz * s_
            Rl[0, 2] = ux * uz * v + uy * s_
            Rl[1, 0] = uy * ux * v + uz * s_
            Rl[1, 1] = c_ + uy * uy * v
            Rl[1, 2] = uy * uz * v - ux * s_
            Rl[2, 0] = uz * ux * v - uy * s_
            Rl[2, 1] = uz * uy * v + ux * s_
            Rl[2, 2] = c_ + uz * uz * v
            for a in range(3):
                r0, r1, r2 = R[j, a, 0], R[j, a, 1], R[j, a, 2]
                for b in range(3):
                    R[j, a, b] = r0 * Rl[0, b] + r1 * Rl[1, b] + r2 * Rl[2, b]
        elif typ == J_PRISMATIC:
            d = arm[ai]
            for a in range(3):
                p[j, a] += d * (R[j, a, 0] * cf[o + 12] + R[j, a, 1] * cf[o + 13]
                                + R[j, a, 2] * cf[o + 14])  # fmt: skip
    # frames E and P
    o_f = CF_JOINT * nj
    for f in range(2):
        jf = f_ee if f == 0 else f_p
        of = o_f + 12 * f
        ok = 16 * f
        for a in range(3):
            t = p[jf, a]
            for c in range(3):
                t += R[jf, a, c] * cf[of + 9 + c]
            kin[ok + 4 * a + 3] = t
            for b in range(3):
                t = 0.0
                for c in range(3):
                    t += R[jf, a, c] * cf[of + 3 * c + b]
                kin[ok + 4 * a + b] = t
        kin[ok + 12], kin[ok + 13], kin[ok + 14], kin[ok + 15] = 0.0, 0.0, 0.0, 1.0
    # Jacobian columns
    o_c = CI_HEADER + 3 * nj
    o_ax = o_f + 24
    for f in range(2):
        ok = 32 + 6 * nv * f
        pfx, pfy, pfz = kin[16 * f + 3], kin[16 * f + 7], kin[16 * f + 11]
        for c in range(nv):
            jc, rot, sup = ci[o_c + 4 * c], ci[o_c + 4 * c + 1], ci[o_c + 4 * c + 2 + f]
            if sup == 0:
                for r in range(6):
                    kin[ok + r * nv + c] = 0.0
                continue
            ax, ay, az = cf[o_ax + 3 * c], cf[o_ax + 3 * c + 1], cf[o_ax + 3 * c + 2]
            wx = R[jc, 0, 0] * ax + R[jc, 0, 1] * ay + R[jc, 0, 2] * az
            wy = R[jc, 1, 0] * ax + R[jc, 1, 1] * ay + R[jc, 1, 2] * az
            wz = R[jc, 2, 0] * ax + R[jc, 2, 1] * ay + R[jc, 2, 2] * az
            if rot != 0:
                rx, ry, rz = pfx - p[jc, 0], pfy - p[jc, 1], pfz - p[jc, 2]
                kin[ok + c] = wy * rz - wz * ry
                kin[ok + nv + c] = wz * rx - wx * rz
                kin[ok + 2 * nv + c] = wx * ry - wy * rx
                kin[ok + 3 * nv + c] = wx
                kin[ok + 4 * nv + c] = wy
                kin[ok + 5 * nv + c] = wz
            else:
                kin[ok + c] = wx
                kin[ok + nv + c] = wy
                kin[ok + 2 * nv + c] = wz
                kin[ok + 3 * nv + c] = 0.0
                kin[ok + 4 * nv + c] = 0.0
                kin[ok + 5 * nv + c] = 0.0


@njit(cache=True)
def fk_kernel(ci, cf, arm, base, kin):
    """:func:`fk` alone (for tests and for a log's last row)."""
    fk(ci, cf, arm, base, kin)
