"""WMRA forward kinematics against an independent modified D-H implementation.

The D-H table, the wheelchair offsets and the check point are taken from SPEC section 3,
not from the URDF.
"""

from __future__ import annotations

import numpy as np

# modified (Craig) D-H: alpha_{i-1} [deg], a_{i-1} = 0, d_i [m]
ALPHA_DEG = [-90, 90, -90, 90, -90, 90, -90]
D = [0.10972, 0.11866, 0.49967, 0.12178, 0.23567, 0.0, 0.27668]
L1, L2, L3, L4, L5 = 0.560, 0.440, 0.230, 0.182, 0.168


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def mdh_world_ee(theta, x, y, phi):
    """T_G_E: ground -> wheelchair W (on the axle, L5 up) -> arm base A -> D-H chain."""
    T = _trans(x, y, 0.0) @ _rot_z(phi) @ _trans(0, 0, L5) @ _trans(L2, L3, L4)
    for alpha, d, th in zip(np.deg2rad(ALPHA_DEG), D, theta, strict=True):
        # RotX(alpha_{i-1}) TransX(a_{i-1} = 0) RotZ(theta_i) TransZ(d_i)
        T = T @ _rot_x(alpha) @ _rot_z(th) @ _trans(0, 0, d)
    return T


def test_wmra_geometry(wmra_robot):
    r = wmra_robot
    assert (r.n, r.nv) == (7, 9)
    assert r.drive.wheel_radius == L5
    assert r.drive.wheel_separation == L1
    np.testing.assert_allclose(np.rad2deg(r.upper), [170] * 5 + [100, 200])
    np.testing.assert_allclose(np.rad2deg(r.lower), [-170] * 5 + [-100, -200])


def test_wmra_spec_check_point(wmra_robot):
    """SPEC section 3: arm [45, 90, 90, 90, 0, 0, 90] deg, wheelchair (0, 0, -14.1 deg)."""
    state = wmra_robot.state(np.deg2rad([45, 90, 90, 90, 0, 0, 90]), [0, 0, np.deg2rad(-14.1)])
    p = wmra_robot.forward(state).T_world_ee.translation
    np.testing.assert_allclose(p, [0.629, 0.318, 1.150], atol=1.5e-3)
    # the dissertation's d_y = 317.7 mm and d_z = 1150 mm (section 8.3.1.3)
    assert abs(p[1] - 0.3177) < 2e-4
    assert abs(p[2] - 1.150) < 1e-3


def test_wmra_forward_kinematics_matches_mdh(wmra_robot, rng):
    for _ in range(50):
        state = wmra_robot.random_state(rng, base_range=5.0)
        T = wmra_robot.forward(state).T_world_ee
        T_ref = mdh_world_ee(state.arm, *state.base)
        np.testing.assert_allclose(T.translation, T_ref[:3, 3], atol=1e-10)
        np.testing.assert_allclose(T.rotation, T_ref[:3, :3], atol=1e-10)


def test_wmra_frames(wmra_robot, rng):
    state = wmra_robot.random_state(rng)
    kin = wmra_robot.forward(state)
    c, s = np.cos(state.phi), np.sin(state.phi)
    np.testing.assert_allclose(kin.T_world_platform.translation, [state.x, state.y, L5], atol=1e-12)
    np.testing.assert_allclose(
        kin.T_world_arm_base.translation,
        [state.x + c * L2 - s * L3, state.y + s * L2 + c * L3, L5 + L4],
        atol=1e-12,
    )
    np.testing.assert_allclose(kin.T_world_arm_base.rotation, kin.T_world_platform.rotation)
