"""Paths, lines and arcs, segment tracks, orientation profiles, dual sampling, D/α/β."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from wmra.errors import DimensionError, InvalidValueError
from wmra.trajectories import (
    Arc,
    Line,
    OrientationProfile,
    SegmentPath,
    SegmentTrack,
    SinePath,
    SineTrack,
    ramp_parameters,
    sample_dual,
    spherical_targets,
)

UP = (0.0, -1.0, 0.0)


def test_sine_path_starts_at_d_and_matches_its_derivative():
    p = SinePath(0.63, 6.0, y=(0.3177, 0.7, 5.0), z=(1.15, 0.1, 5.0))
    np.testing.assert_allclose(p.point(0.63), [0.63, 0.3177, 1.15])
    # a quarter period on: the sine peaks
    np.testing.assert_allclose(p.point(0.63 + 2.5), [3.13, 0.3177 + 0.7, 1.25])
    h = 1e-6
    for u in (0.7, 2.0, 5.5):
        fd = (p.point(u + h) - p.point(u - h)) / (2 * h)
        np.testing.assert_allclose(p.derivative(u), fd, atol=1e-8)
    u = p.parameters(0.005)
    assert len(u) == 1201 and u[-1] == pytest.approx(6.63) and np.allclose(np.diff(u), 0.005)


def test_segment_path_is_c1_and_arcs_end_where_geometry_says():
    r = 0.5
    path = SegmentPath(
        [1.0, 0.0, 0.5], [1, 0, 0], [Line(1.0), Arc(r, math.pi / 2), Arc(0.3, math.pi, (1, 0, 0))]
    )
    assert path.length == pytest.approx(1.0 + r * math.pi / 2 + 0.3 * math.pi)
    # quarter turn left of radius r from (2, 0, 0.5) heading +x ends at (2.5, 0.5, 0.5)
    np.testing.assert_allclose(path.point(1.0 + r * math.pi / 2), [2.5, 0.5, 0.5], atol=1e-12)
    # then a half turn about +x (heading +y): up and back, 0.6 m higher
    np.testing.assert_allclose(path.point(path.length), [2.5, 0.5, 1.1], atol=1e-12)
    np.testing.assert_allclose(path.derivative(path.length), [0, -1, 0], atol=1e-12)
    h = 1e-7
    for u in np.linspace(0.01, path.length - 0.01, 60):
        fd = (path.point(u + h) - path.point(u - h)) / (2 * h)
        np.testing.assert_allclose(path.derivative(u), fd, atol=1e-6)
        assert np.linalg.norm(path.derivative(u)) == pytest.approx(1.0)
    # continuity across the joints
    for s0 in (1.0, 1.0 + r * math.pi / 2):
        np.testing.assert_allclose(path.point(s0 - 1e-9), path.point(s0 + 1e-9), atol=1e-8)
        np.testing.assert_allclose(
            path.derivative(s0 - 1e-9), path.derivative(s0 + 1e-9), atol=1e-8
        )


def test_rise_arc_lifts_the_path():
    path = SegmentPath(
        [0, 0, 0], [1, 0, 0], [Arc(0.25, math.radians(40), UP), Arc(0.25, -math.radians(40), UP)]
    )
    end = path.point(path.length)
    assert end[2] == pytest.approx(2 * 0.25 * (1 - math.cos(math.radians(40))))
    assert end[1] == 0.0
    np.testing.assert_allclose(path.derivative(path.length), [1, 0, 0], atol=1e-12)


@pytest.mark.parametrize(
    ("segments", "needle"),
    [
        ([], "at least one"),
        ([Line(-1.0)], "Line length must be > 0"),
        ([Arc(0.0, 1.0)], "radius > 0"),
        ([Arc(1.0, 1.0, (1.0, 0.0, 0.0))], "not perpendicular"),
        (["line"], "expected a Line or an Arc"),
    ],
)
def test_segment_path_rejects_bad_segments(segments, needle):
    with pytest.raises(InvalidValueError, match=needle):
        SegmentPath([0, 0, 0], [1, 0, 0], segments)


@pytest.fixture(scope="module")
def s_track():
    return SegmentTrack(
        [0.0, 0.0],
        0.2,
        [Line(1.0), Arc(1.5, math.radians(20)), Arc(0.5, -math.radians(120)), Line(1.0)],
    )


def test_segment_track_heading_curvature_and_projection(s_track):
    tr = s_track
    ends = np.cumsum([1.0, 1.5 * math.radians(20), 0.5 * math.radians(120), 1.0])
    assert tr.length == pytest.approx(ends[-1])
    assert tr.heading(tr.length) == pytest.approx(0.2 + math.radians(20 - 120))
    assert tr.curvature(0.5) == 0.0
    assert tr.curvature(1.2) == pytest.approx(1 / 1.5)
    assert tr.curvature(2.0) == pytest.approx(-1 / 0.5)
    h = 1e-7
    for s in np.linspace(0.01, tr.length - 0.01, 80):
        fd = (tr.point(s + h) - tr.point(s - h)) / (2 * h)
        np.testing.assert_allclose(
            fd, [math.cos(tr.heading(s)), math.sin(tr.heading(s))], atol=1e-6
        )
        # a point 2 cm to the side projects back onto s
        normal = np.array([-math.sin(tr.heading(s)), math.cos(tr.heading(s))])
        for side in (1, -1):
            assert tr.arclength_of(*(tr.point(s) + side * 0.02 * normal)) == pytest.approx(
                s, abs=1e-9
            )
    np.testing.assert_allclose(tr.pose(1.3), [*tr.point(1.3), tr.heading(1.3)])


def test_orientation_profile_held_and_turned():
    R0 = pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)
    held = OrientationProfile(R0)
    np.testing.assert_array_equal(held.at(0.7), R0)
    turned = OrientationProfile(R0, axis=(0, 0, 2.0), angle=math.pi / 2)
    for lam in (0.0, 0.25, 1.0):
        rel = turned.at(lam) @ R0.T
        np.testing.assert_allclose(pin.log3(rel), [0, 0, lam * math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(turned.at(2.0), turned.at(1.0))  # clipped
    with pytest.raises(InvalidValueError, match="rotation matrix"):
        OrientationProfile(2 * np.eye(3))
    with pytest.raises(InvalidValueError, match="axis"):
        OrientationProfile(R0, angle=1.0)


def test_spherical_targets_by_hand_and_capped():
    E = np.array([[1.0, 1.0, 1.2], [3.0, 0.0, 0.2]])
    P = np.array([[0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0]])
    out = spherical_targets(E, P, 0.2)
    np.testing.assert_allclose(out[0], [math.sqrt(3), -math.pi / 4, math.atan2(1.0, math.sqrt(2))])
    np.testing.assert_allclose(out[1], [3.0, 0.0, 0.0])
    capped = spherical_targets(E, P, 0.2, d_max=1.5)
    np.testing.assert_allclose(capped[:, 0], [1.5, 1.5])
    planar = spherical_targets(E, P, 0.2, d_max=lambda a: 2.0 + abs(a), planar=True)
    np.testing.assert_allclose(planar[:, 0], [math.sqrt(2), 2.0])
    np.testing.assert_array_equal(planar[:, 2], 0.0)
    with pytest.raises(DimensionError):
        spherical_targets(E, P[:1], 0.2)


def test_sample_dual_x_timing_and_tangent_heading():
    track = SineTrack(0.0, -0.2, 2.5, 0.0, 6.0)
    path = SinePath(0.63, 6.0, y=(0.32, 0.7, 5.0))
    traj = sample_dual(path, track, 0.005, np.eye(3))
    assert traj.steps == 1200
    # the platform advances by the same x step; its heading is the track tangent
    np.testing.assert_allclose(np.diff(traj.platform_pose[:, 0]), 0.005, atol=1e-9)
    x = traj.platform_pose[:, 0]
    np.testing.assert_allclose(traj.platform_pose[:, 2], np.arctan(track.df(x)), atol=1e-12)
    assert math.degrees(traj.platform_pose[0, 2]) == pytest.approx(-14.1, abs=0.05)
    uniform = sample_dual(path, track, 0.005, np.eye(3), platform_timing="uniform")
    np.testing.assert_allclose(np.diff(uniform.track_s), track.length / 1200)
    seg = SegmentTrack([0, 0], 0.0, [Line(3.0)])
    with pytest.raises(InvalidValueError, match="needs a GraphTrack"):
        sample_dual(path, seg, 0.005, np.eye(3))
    with pytest.raises(InvalidValueError, match="valid choices"):
        sample_dual(path, track, 0.005, np.eye(3), platform_timing="fast")


def test_ramp_parameters_trapezoid():
    u = SinePath(0.5, 6.0).parameters(0.005)  # 1200 steps of 5 mm
    assert ramp_parameters(u, 0) is u or np.array_equal(ramp_parameters(u, 0), u)
    p = ramp_parameters(u, 10)
    assert p.size == 1211 and p[0] == u[0] and p[-1] == u[-1]  # the ramps cost 10 steps
    d = np.diff(p)
    v = 6.0 / 1200  # the cruise step: L / (n − K), exactly the nominal here
    np.testing.assert_allclose(d[10:-10], v, rtol=1e-12)
    # constant acceleration over each ramp: the step grows by v / K per period, from v/20
    np.testing.assert_allclose(np.diff(d[:10]), v / 10, rtol=1e-9)
    assert d[10] - d[9] == pytest.approx(v / 20, rel=1e-9)  # the ramp ends mid-period
    np.testing.assert_allclose(d[0], v / 20, rtol=1e-12)
    np.testing.assert_allclose(d[::-1][:10], d[:10], rtol=1e-9)  # the stop mirrors it
    assert np.all(d > 0) and d.max() <= 0.005 * (1 + 1e-12)
    # a path shorter than both ramps: a triangle, still from u[0] to u[-1]
    short = ramp_parameters(np.array([0.0, 0.005, 0.01, 0.015]), 10)
    assert short[0] == 0.0 and short[-1] == 0.015 and np.all(np.diff(short) > 0)
    for bad in (-1, 1.5, True):
        with pytest.raises(InvalidValueError, match="ramp_steps"):
            ramp_parameters(u, bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidValueError, match="increasing"):
        ramp_parameters(np.array([0.0, 0.0, 1.0]), 3)
    # sampled: the end-effector's desired speed ramps instead of jumping to 0.1 m/s
    track = SineTrack(0.0, -0.2, 2.5, 0.0, 6.0)
    path = SinePath(0.63, 6.0, y=(0.32, 0.7, 5.0))
    traj = sample_dual(path, track, 0.005, np.eye(3), ramp_steps=10)
    speed = np.linalg.norm(np.diff(traj.ee_position, axis=0), axis=1) / 0.05
    assert speed[0] < 0.01 and np.abs(np.diff(speed)).max() / 0.05 < 0.25  # [m/s²]


def test_vectorised_forms_equal_the_scalar_ones(s_track):
    """The array forms the fast run loop and the sampling use: the same numbers."""
    rng = np.random.default_rng(11)
    sine = SineTrack(0.3, 0.2, 1.0, 0.0, 5.0)
    for track in (sine, s_track):
        # around the track, beyond its ends, and the few-point shortcut
        x, y = rng.uniform(-1.0, 6.0, 400), rng.uniform(-2.0, 2.0, 400)
        for sl in (slice(None), slice(0, 3)):
            many = track.arclength_of_many(x[sl], y[sl])
            one = [track.arclength_of(a, b) for a, b in zip(x[sl], y[sl], strict=True)]
            np.testing.assert_allclose(many, one, rtol=0, atol=1e-12)
        s = rng.uniform(-0.5, track.length + 0.5, 300)
        np.testing.assert_allclose(track.poses(s), [track.pose(v) for v in s], atol=1e-12)
    xs = rng.uniform(-1.0, 6.0, 300)
    np.testing.assert_allclose(sine.s_of_x_many(xs), [sine.s_of_x(v) for v in xs], atol=1e-12)
    s = rng.uniform(0.0, sine.length, 300)
    np.testing.assert_allclose(sine.x_of_s_many(s), [sine.x_of_s(v) for v in s], atol=1e-12)
    path = SinePath(0.1, 2.0, y=(0.2, 0.1, 0.5), z=(0.6, 0.05, 0.7))
    u = np.linspace(0.1, 2.1, 77)
    np.testing.assert_allclose(path.sample(u), [path.point(v) for v in u], atol=1e-15)
    profile = OrientationProfile(pin.exp3(np.array([0.1, -0.2, 0.3])), axis=[0.3, 0.2, 1.0],
                                 angle=1.3)  # fmt: skip
    f = np.linspace(-0.1, 1.1, 40)
    np.testing.assert_allclose(profile.many(f), [profile.at(v) for v in f], atol=1e-14)


def test_segment_path_sample_equals_point():
    # 3-D arcs about tilted axes, lines between them, and parameters beyond both ends
    path = SegmentPath(
        [0.2, -0.1, 0.5],
        [1.0, 0.0, 0.0],
        [Line(0.3), Arc(0.25, math.pi / 2, axis=(0.0, 0.6, 0.8)), Line(0.2),
         Arc(0.4, -math.pi / 3, axis=(1.0, 0.0, 0.0)), Line(0.1)],
    )  # fmt: skip
    u = np.concatenate([np.linspace(-0.1, path.length + 0.1, 301), path._starts])
    np.testing.assert_allclose(path.sample(u), [path.point(v) for v in u], atol=1e-14)
