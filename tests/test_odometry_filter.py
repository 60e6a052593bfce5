"""The EKF that removes the encoder's bias, its consistency, and the keyframe graph."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("open3d")
pytest.importorskip("filterpy")

from wmra.odometry import SquareConfig, calibration_config, evaluate, run_square, se2
from wmra.odometry.bias import EncoderBias
from wmra.odometry.ekf import nees, registration_covariance
from wmra.odometry.graph import GraphEdge, LoopCloser, optimise, planar_information
from wmra.odometry.icp import planar

# -- the encoder's bias, learned online ---------------------------------------------------
TRUE_BIAS = np.array([0.075, 0.018])  # k_r, k_c [rad/m]: about the square's wheels


def _true_motion(enc: np.ndarray, b: np.ndarray) -> np.ndarray:
    x, y, psi = enc
    s = math.hypot(x, y)
    d = b[0] * psi + b[1] * s
    c, sn = math.cos(d / 2), math.sin(d / 2)
    return np.array([c * x - sn * y, sn * x + c * y, psi + d])


def _motions(rng, n):
    """Keyframe-sized motions: straights of 0.3 m and turns of 10 degrees."""
    out = []
    for i in range(n):
        if i % 2:
            out.append(np.array([0.3, rng.normal(0, 0.002), rng.normal(0, 0.002)]))
        else:
            out.append(
                np.array([rng.normal(0, 0.002), 0.0, math.radians(10) * rng.choice([-1, 1])])
            )
    return out


def test_the_bias_is_learned_from_icp_alone():
    rng = np.random.default_rng(0)
    bias = EncoderBias()
    cov = np.diag([1e-6, 1e-6, 1e-6])  # ICP's error: 1 mm, 0.06 deg
    for enc in _motions(rng, 60):
        icp = _true_motion(enc, TRUE_BIAS) + rng.multivariate_normal(np.zeros(3), cov)
        bias.observe(enc, icp, cov)
    assert np.allclose(bias.b, TRUE_BIAS, atol=0.005), bias.b
    # and removing it predicts the truth within ICP's noise, where the raw encoder does not
    enc = np.array([0.0, 0.0, math.radians(10)])
    truth = _true_motion(enc, TRUE_BIAS)
    corrected, extra = bias.correct(enc)
    assert abs(corrected[2] - truth[2]) < 2e-3 < abs(enc[2] - truth[2])
    assert np.all(np.linalg.eigvalsh(extra) >= -1e-15)


def test_the_bias_jacobian_is_the_model_derivative():
    enc = np.array([0.25, -0.04, 0.12])
    H = EncoderBias.jacobian(enc)
    eps = 1e-7
    for j in range(2):
        db = np.zeros(2)
        db[j] = eps
        fd = (_true_motion(enc, db) - _true_motion(enc, -db)) / (2 * eps)
        assert np.allclose(H[:, j], fd, atol=1e-6), (j, H[:, j], fd)


def test_bias_prior_is_checked():
    with pytest.raises(Exception, match="prior_sd"):
        EncoderBias((0.1, -1.0))


# -- consistency ---------------------------------------------------------------------------
def test_nees_of_a_consistent_gaussian_is_its_dimension():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    P = A @ A.T + 0.1 * np.eye(3)
    e = rng.multivariate_normal(np.zeros(3), P, size=20000)
    v = nees(e, np.broadcast_to(P, (len(e), 3, 3)))
    assert v.mean() == pytest.approx(3.0, rel=0.03)
    assert nees(e[:1], 4.0 * P[None])[0] == pytest.approx(v[0] / 4.0)


def test_registration_covariance_orders_translation_first():
    info = np.diag([1.0, 2.0, 4.0, 100.0, 200.0, 400.0])  # (omega, t)
    cov = registration_covariance(info)
    assert np.allclose(np.diag(cov), [0.01, 0.005, 0.0025, 1.0, 0.5, 0.25], rtol=1e-6)


# -- the pose graph ----------------------------------------------------------------------
def test_a_loop_closure_pulls_a_drifting_chain_onto_the_truth():
    truth = [se2(0, 0, 0), se2(1, 0, math.pi / 2), se2(1, 1, math.pi), se2(0, 1, -math.pi / 2)]
    truth.append(se2(0.0, 0.0, 0.0))
    drift = se2(0.0, 0.0, math.radians(3))  # every odometry edge turns 3 degrees too far
    poses, edges = [truth[0]], []
    info = planar_information(np.diag([1e-4, 1e-4, 1e-4]))
    for i in range(4):
        T = np.linalg.inv(truth[i]) @ truth[i + 1] @ drift
        poses.append(poses[-1] @ T)
        edges.append(GraphEdge(i, i + 1, T, info))
    before = np.hypot(*(planar(poses[4])[:2]))
    loop = GraphEdge(0, 4, np.linalg.inv(truth[0]) @ truth[4], 100 * info, loop=True)
    after = optimise(poses, [*edges, loop])
    assert np.allclose(after[0], truth[0])  # node 0 held
    err = np.hypot(*(planar(after[4])[:2]))
    assert before > 0.1 and err < 0.02, (before, err)
    # the reversed edge (newer to older) would be a different constraint
    flipped = GraphEdge(0, 4, np.linalg.inv(truth[4] @ se2(0.3, 0, 0)), 100 * info, loop=True)
    assert np.hypot(*(planar(optimise(poses, [*edges, flipped])[4])[:2])) > 0.1
    assert optimise(poses, edges) == [pytest.approx(p) for p in poses]  # no loop: unchanged


def test_loop_closer_checks_its_settings():
    with pytest.raises(Exception, match="radius"):
        LoopCloser(None, radius=0.0)  # type: ignore[arg-type]


# -- on a square (the test scale) --------------------------------------------------------
SMALL = SquareConfig(side=0.5, speed=0.3, turn_rate=0.8, rate_hz=10, resolution=0.5, seed=1)


@pytest.fixture(scope="module")
def graph_runs():
    keep = {"modes": ("offline",), "registrations": ("keyframe", "graph")}
    return run_square(calibration_config(SMALL), **keep), run_square(SMALL, **keep)


def test_the_filter_beats_icp_and_the_graph_beats_both(graph_runs):
    calibration, run = graph_runs
    key = evaluate(calibration, run, "offline", "keyframe")["methods"]
    doc = evaluate(calibration, run, "offline", "graph")
    graph = doc["methods"]
    assert doc["loop_closures"] >= 2
    assert run.pipelines[("offline", "graph")] is run.pipelines[("offline", "keyframe")]
    for name in ("final_pos_err_m", "final_heading_err_deg"):
        # measured: ICP 24 mm / 2.3 deg, EKF 3.7 mm / 1.1, graph EKF 2.5 mm / 0.008
        assert key["icp_optimised"][name] < key["icp"][name]
        assert graph["icp_optimised"][name] < key["icp_optimised"][name]
        assert graph["icp"][name] < key["icp"][name]
    ratio = key["encoder"]["final_pos_err_m"] / graph["icp_optimised"]["final_pos_err_m"]
    assert ratio > 20


def test_the_filter_is_consistent_on_its_calibration_run(graph_runs):
    calibration, run = graph_runs
    nees_doc = evaluate(calibration, run, "offline", "keyframe")["nees"]
    for part in ("calibration", "evaluation"):
        for what in ("icp", "fused", "encoder"):
            st = nees_doc[part][what]
            assert st["n"] > 50
            assert 0.3 < st["mean"] < 8.0, (part, what, st)  # chi-square, 3 dof: 3
    assert nees_doc["calibration"]["icp"]["mean"] == pytest.approx(3.0, rel=1e-9)  # s2 learned
