"""PMM kinematics against the dissertation's closed forms (Eq. 5.19-5.21, 6.14)."""

from __future__ import annotations

import numpy as np

L_A, L1, L2, L3 = 0.4, 0.6, 0.6, 0.6


def pmm_closed_form(theta: np.ndarray, x: float, y: float, phi: float):
    """Eq. 5.19 (position), 5.20 (arm columns) and 5.21 (platform columns)."""
    a1 = phi + theta[0]
    a12 = a1 + theta[1]
    a123 = a12 + theta[2]
    S, C = np.sin, np.cos
    pos = np.array(
        [
            x + L_A * C(phi) + L1 * C(a1) + L2 * C(a12) + L3 * C(a123),
            y + L_A * S(phi) + L1 * S(a1) + L2 * S(a12) + L3 * S(a123),
        ]
    )
    J_arm = np.array(
        [
            [
                -L1 * S(a1) - L2 * S(a12) - L3 * S(a123),
                -L2 * S(a12) - L3 * S(a123),
                -L3 * S(a123),
            ],
            [L1 * C(a1) + L2 * C(a12) + L3 * C(a123), L2 * C(a12) + L3 * C(a123), L3 * C(a123)],
        ]
    )
    J_platform = np.array(
        [
            [C(phi), -L_A * S(phi) - L1 * S(a1) - L2 * S(a12) - L3 * S(a123)],
            [S(phi), L_A * C(phi) + L1 * C(a1) + L2 * C(a12) + L3 * C(a123)],
        ]
    )
    return pos, J_arm, J_platform


def test_pmm_geometry(pmm):
    assert pmm.n == 3 and pmm.nv == 5
    assert pmm.drive.wheel_radius == 0.2
    assert pmm.drive.wheel_separation == 0.8


def test_pmm_forward_kinematics_and_jacobian_match_eq_5_19_to_5_21(pmm, rng):
    for _ in range(50):
        state = pmm.random_state(rng, base_range=5.0)
        kin = pmm.forward(state)
        pos, J_arm, J_platform = pmm_closed_form(state.arm, *state.base)
        np.testing.assert_allclose(kin.T_world_ee.translation[:2], pos, atol=1e-12)
        J = kin.J_world_ee
        np.testing.assert_allclose(J[:2, :3], J_arm, atol=1e-12)
        np.testing.assert_allclose(J[:2, 3:], J_platform, atol=1e-12)
        # planar robot: no vertical motion, no roll/pitch, yaw rate = sum of all rotations
        np.testing.assert_allclose(J[2:5], 0.0, atol=1e-12)
        np.testing.assert_allclose(J[5], [1, 1, 1, 0, 1], atol=1e-12)


def test_pmm_track_column_matches_eq_6_14(pmm, rng):
    """J_S + κ J_φ (signed κ = 1/ρ) is Eq. 6.14's J_ES."""
    for _ in range(20):
        state = pmm.random_state(rng)
        kappa = rng.uniform(-3.0, 3.0)
        J = pmm.forward(state).J_world_ee
        column = J[:2, 3] + kappa * J[:2, 4]
        th, phi = state.arm, state.phi
        a1, a12, a123 = phi + th[0], phi + th[0] + th[1], phi + th.sum()
        S, C = np.sin, np.cos
        eq_6_14 = np.array(
            [
                C(phi) + kappa * (-L_A * S(phi) - L1 * S(a1) - L2 * S(a12) - L3 * S(a123)),
                S(phi) + kappa * (L_A * C(phi) + L1 * C(a1) + L2 * C(a12) + L3 * C(a123)),
            ]
        )
        np.testing.assert_allclose(column, eq_6_14, atol=1e-12)


def test_pmm_platform_frame_is_axle_middle(pmm, rng):
    state = pmm.random_state(rng)
    kin = pmm.forward(state)
    np.testing.assert_allclose(kin.T_world_platform.translation, [state.x, state.y, 0.2])
    np.testing.assert_allclose(
        kin.T_world_arm_base.translation[:2],
        [state.x + L_A * np.cos(state.phi), state.y + L_A * np.sin(state.phi)],
        atol=1e-12,
    )
    c, s = np.cos(state.phi), np.sin(state.phi)
    expected = np.zeros((3, 5))
    expected[:, 3] = [c, s, 0.0]
    np.testing.assert_allclose(kin.J_world_platform_pos, expected, atol=1e-12)
