"""Differential drive: wheel rates, encoder counts and encoder odometry (SPEC section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import wmra
from wmra.base import DiffDrive, EncoderOdometry, integrate_odometry, odometry_increment

DRIVE = DiffDrive(wheel_radius=0.168, wheel_separation=0.56, counts_per_rev=4096)

finite = st.floats(-50.0, 50.0, allow_nan=False)


@given(finite, finite)
def test_wheel_rates_round_trip(s_dot, phi_dot):
    left, right = DRIVE.wheel_rates(s_dot, phi_dot)
    s2, p2 = DRIVE.platform_rates(left, right)
    assert s2 == pytest.approx(s_dot, abs=1e-9)
    assert p2 == pytest.approx(phi_dot, abs=1e-9)


def test_wheel_rates_values_and_labels():
    # Eq. 3.24 by hand: w_r = 0.168, w_b = 0.56
    s_dot, phi_dot = DRIVE.platform_rates(2.0, 3.0)  # left 2 rad/s, right 3 rad/s
    assert s_dot == pytest.approx(0.168 * 2.5)
    assert phi_dot == pytest.approx(0.168 * 1.0 / 0.56)  # right faster -> turn left (+z)
    left, right = DRIVE.wheel_rates(0.0, 1.0)
    assert left == pytest.approx(-0.28 / 0.168) and right == pytest.approx(0.28 / 0.168)


@given(st.integers(-(10**9), 10**9))
def test_counts_round_trip(counts):
    assert DRIVE.counts(DRIVE.wheel_angle(counts)) == counts


def test_counts_of_one_revolution():
    assert DRIVE.counts(2 * math.pi) == 4096
    assert DRIVE.counts(-math.pi) == -2048
    np.testing.assert_array_equal(DRIVE.counts(np.array([0.0, math.pi / 2])), [0, 1024])
    assert DRIVE.arc_length(4096) == pytest.approx(2 * math.pi * 0.168)


def unicycle(pose, s_dot, phi_dot, duration, steps=200_000):
    """Fine explicit (midpoint) integration of ẋ = Ṡ cos φ, ẏ = Ṡ sin φ, φ̇."""
    x, y, phi = pose
    dt = duration / steps
    for _ in range(steps):
        mid = phi + 0.5 * phi_dot * dt
        x += s_dot * math.cos(mid) * dt
        y += s_dot * math.sin(mid) * dt
        phi += phi_dot * dt
    return np.array([x, y, phi])


@pytest.mark.parametrize(
    ("s_dot", "phi_dot"),
    [(0.5, 0.0), (-0.3, 0.0), (0.0, 0.7), (0.0, -1.2), (0.4, 0.3), (0.4, -0.9), (-0.2, 0.5)],
)
def test_odometry_matches_unicycle(s_dot, phi_dot):
    pose0 = (1.0, -2.0, 0.6)
    duration = 2.0
    left_rate, right_rate = DRIVE.wheel_rates(s_dot, phi_dot)
    L, R = left_rate * duration * DRIVE.wheel_radius, right_rate * duration * DRIVE.wheel_radius
    pose = integrate_odometry(pose0, L, R, DRIVE.wheel_separation)
    expected = unicycle(pose0, s_dot, phi_dot, duration, steps=20_000)
    np.testing.assert_allclose(pose, expected, atol=1e-8)


def test_odometry_has_no_division_by_zero_at_equal_arcs():
    dx, dy, dphi = odometry_increment(0.3, 0.3, 0.56, heading=0.4)
    assert (dx, dy, dphi) == pytest.approx((0.3 * math.cos(0.4), 0.3 * math.sin(0.4), 0.0))
    # arbitrarily close to straight: continuous, no blow-up
    dx2, dy2, _ = odometry_increment(0.3, 0.3 + 1e-13, 0.56, heading=0.4)
    assert math.isfinite(dx2) and abs(dx2 - dx) < 1e-12 and abs(dy2 - dy) < 1e-12
    assert odometry_increment(0.0, 0.0, 0.56) == (0.0, 0.0, 0.0)


def test_odometry_is_eq_3_19_with_corrected_labels():
    """Eq. 3.19 with L the left and R the right arc, r = (w_b/2)(L+R)/(R-L)."""
    L, R, wb, phi = 0.21, 0.35, 0.56, -0.7
    dphi = (R - L) / wb
    r = 0.5 * wb * (L + R) / (R - L)
    expected = (
        r * (math.sin(phi + dphi) - math.sin(phi)),
        r * (math.cos(phi) - math.cos(phi + dphi)),
    )
    dx, dy, d = odometry_increment(L, R, wb, heading=phi)
    assert (dx, dy) == pytest.approx(expected, abs=1e-14)
    assert d == pytest.approx(dphi)
    assert d > 0  # the right wheel rolled farther: a left (counter-clockwise) turn


def test_encoder_odometry_drives_a_square():
    drive = DRIVE
    odo = EncoderOdometry(drive)
    left = right = 0
    side = 2.0
    quarter = (math.pi / 2) * drive.wheel_separation / 2  # each wheel's arc for 90 deg
    for _ in range(4):
        for _ in range(100):  # straight in 100 readings
            step = side / 100 / drive.wheel_radius
            left += drive.counts(step)
            right += drive.counts(step)
            odo.update(left, right)
        turn = drive.counts(quarter / drive.wheel_radius)
        left -= turn
        right += turn
        odo.update(left, right)
    x, y, phi = odo.pose
    # quantisation to counts only: back home within a few millimetres, 360 deg turned
    assert math.hypot(x, y) < 5e-3
    assert phi == pytest.approx(2 * math.pi, abs=2e-3)


def test_encoder_odometry_reset_and_counts():
    odo = EncoderOdometry(DRIVE, pose=(1.0, 2.0, 0.0), counts=(100, 100))
    pose = odo.update(100 + 4096, 100 + 4096)
    np.testing.assert_allclose(pose, [1.0 + 2 * math.pi * 0.168, 2.0, 0.0], atol=1e-12)
    odo.reset((0.0, 0.0, 1.0))
    assert odo.counts == (4196, 4196)
    np.testing.assert_allclose(odo.pose, [0.0, 0.0, 1.0])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(wheel_radius=0.0, wheel_separation=0.5),
        dict(wheel_radius=0.1, wheel_separation=-1.0),
        dict(wheel_radius=float("nan"), wheel_separation=0.5),
        dict(wheel_radius=0.1, wheel_separation=0.5, counts_per_rev=0),
        dict(wheel_radius=0.1, wheel_separation=0.5, counts_per_rev=2.5),
    ],
)
def test_bad_drive_geometry_is_rejected(kwargs):
    with pytest.raises(wmra.InvalidValueError):
        DiffDrive(**kwargs)


def test_bad_pose_is_rejected():
    with pytest.raises(wmra.DimensionError, match=r"\(x, y, phi\)"):
        integrate_odometry([0.0, 0.0], 0.1, 0.1, 0.5)
    with pytest.raises(wmra.InvalidValueError):
        integrate_odometry([0.0, float("nan"), 0.0], 0.1, 0.1, 0.5)
