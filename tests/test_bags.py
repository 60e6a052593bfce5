"""Runs and recordings as ROS 2 bags (issue 19): export, record, replay, TUM and evo.

Bags are written with rosbags and read back here with the independent ``mcap`` reader and
``mcap-ros2-support``'s CDR decoder (its own parser of the message definitions).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
mcap_reader = pytest.importorskip("mcap.reader")
mcap_decoder = pytest.importorskip("mcap_ros2.decoder")

from wmra.bags import STEP_FIELDS, TOPICS, export_log  # noqa: E402
from wmra.cli import main  # noqa: E402
from wmra.scenarios.log import RunLog  # noqa: E402

# the fields of the standard ROS 2 (Humble) definitions that the bags use, as the
# interface files define them (checked against the schemas the bag carries)
STANDARD_FIELDS = {
    "std_msgs/msg/String": ["string data"],
    "tf2_msgs/msg/TFMessage": ["geometry_msgs/TransformStamped[] transforms"],
    "sensor_msgs/msg/JointState": [
        "std_msgs/Header header", "string[] name", "float64[] position", "float64[] velocity",
        "float64[] effort",
    ],
    "nav_msgs/msg/Odometry": [
        "std_msgs/Header header", "string child_frame_id",
        "geometry_msgs/PoseWithCovariance pose", "geometry_msgs/TwistWithCovariance twist",
    ],
    "geometry_msgs/msg/PoseStamped": ["std_msgs/Header header", "geometry_msgs/Pose pose"],
    "nav_msgs/msg/Path": ["std_msgs/Header header", "geometry_msgs/PoseStamped[] poses"],
    "std_msgs/msg/Float64MultiArray": ["std_msgs/MultiArrayLayout layout", "float64[] data"],
    "sensor_msgs/msg/Image": [
        "std_msgs/Header header", "uint32 height", "uint32 width", "string encoding",
        "uint8 is_bigendian", "uint32 step", "uint8[] data",
    ],
    "sensor_msgs/msg/CameraInfo": [
        "std_msgs/Header header", "uint32 height", "uint32 width", "string distortion_model",
        "float64[] d", "float64[9] k", "float64[9] r", "float64[12] p", "uint32 binning_x",
        "uint32 binning_y", "sensor_msgs/RegionOfInterest roi",
    ],
}  # fmt: skip


def read_mcap(path: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, object]]]]:
    """(topic → type, topic → [(log time [ns], decoded message)]) with the mcap reader."""
    types: dict[str, str] = {}
    out: dict[str, list[tuple[int, object]]] = {}
    with path.open("rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[mcap_decoder.DecoderFactory()])
        summary = reader.get_summary()
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            types[ch.topic] = schema.name
            assert schema.encoding == "ros2msg" and ch.message_encoding == "cdr"
            text = schema.data.decode().split("=" * 80)[0]
            lines = [ln.split("#")[0].strip() for ln in text.splitlines()]
            lines = [ln for ln in lines if ln and "=" not in ln]  # fields, not constants
            if schema.name in STANDARD_FIELDS:
                assert lines == STANDARD_FIELDS[schema.name], schema.name
        for _, ch, msg, ros in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(ch.topic, []).append((msg.log_time, ros))
    return types, out


def quat_matrix(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def pose_matrix(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_matrix(p.orientation)
    T[:3, 3] = [p.position.x, p.position.y, p.position.z]
    return T


def tf_matrix(tf) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_matrix(tf.rotation)
    T[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
    return T


def stamp(h) -> int:
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def chain(frames: dict[str, tuple[str, np.ndarray]], child: str, root: str) -> np.ndarray:
    """The transform of ``child`` in ``root`` from child → (parent, T)."""
    T = np.eye(4)
    while child != root:
        parent, T_pc = frames[child]
        T = T_pc @ T
        child = parent
    return T


# -- export ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def wmra_log(scenario_run) -> RunLog:
    return scenario_run("wmra-spherical", "ee-first-all").log


@pytest.fixture(scope="module")
def exported(wmra_log, tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run.mcap"
    export_log(wmra_log, path)
    return path, *read_mcap(path)


def test_export_round_trip_every_field(wmra_log, exported):
    log = wmra_log
    path, types, msgs = exported
    assert types == TOPICS
    N, n = log.rows, log.meta["n"]
    t_ns = np.rint(log["t"] * 1e9).astype(np.int64)
    for topic, expected in (("/tf", N), ("/joint_states", N), ("/odom", N), ("/tf_static", 1),
                            ("/robot_description", 1), ("/wmra/ee/actual_path", 1)):  # fmt: skip
        assert len(msgs[topic]) == expected, topic
    for topic in ("/tf", "/joint_states", "/odom", "/wmra/ee/actual", "/wmra/solver/step"):
        log_times = np.array([lt for lt, _ in msgs[topic]])
        stamps = np.array([
            lt if topic == "/wmra/solver/step"
            else stamp(m.header if hasattr(m, "header") else m.transforms[0].header)
            for lt, m in msgs[topic]
        ])  # fmt: skip
        np.testing.assert_array_equal(log_times, t_ns, err_msg=topic)
        np.testing.assert_array_equal(stamps, t_ns, err_msg=topic)
    # joint states: the arm, then both wheels (angles from the wheel speeds)
    js = [m for _, m in msgs["/joint_states"]]
    assert js[0].name == [f"joint_{i}" for i in range(1, 8)] + ["wheel_left_joint",
                                                                "wheel_right_joint"]  # fmt: skip
    pos = np.array([m.position for m in js])
    vel = np.array([m.velocity for m in js])
    np.testing.assert_allclose(pos[:, :n], log["arm"], atol=1e-12)
    np.testing.assert_allclose(vel[:, :n], log["qdot"][:, :n], atol=1e-12)
    np.testing.assert_allclose(vel[:, n:], log["wheel_speed"], atol=1e-12)
    dt = log.meta["dt"]
    np.testing.assert_allclose(np.diff(pos[:, n:], axis=0), log["wheel_speed"][1:] * dt, atol=1e-9)
    np.testing.assert_allclose(pos[0, n:], 0.0)
    # odometry: the planar base and its twist
    odo = [m for _, m in msgs["/odom"]]
    assert {(m.header.frame_id, m.child_frame_id) for m in odo} == {("odom", "base_footprint")}
    T = np.array([pose_matrix(m.pose.pose) for m in odo])
    np.testing.assert_allclose(T[:, :2, 3], log["platform"][:, :2], atol=1e-9)
    np.testing.assert_allclose(T[:, 2, 3], 0.0, atol=1e-12)
    phi = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    np.testing.assert_allclose(np.remainder(phi - log["platform"][:, 2] + np.pi, 2 * np.pi) - np.pi,
                               0.0, atol=1e-9)  # fmt: skip
    np.testing.assert_allclose([m.twist.twist.linear.x for m in odo], log["qdot"][:, n], atol=1e-12)
    np.testing.assert_allclose([m.twist.twist.angular.z for m in odo], log["qdot"][:, n + 1],
                               atol=1e-12)  # fmt: skip
    # end-effector poses, desired and actual, and their paths
    for topic, pos_f, rot_f in (("/wmra/ee/actual", "ee_pos", "ee_rot"),
                                ("/wmra/ee/desired", "ee_pos_des", "ee_rot_des")):  # fmt: skip
        T = np.array([pose_matrix(m.pose) for _, m in msgs[topic]])
        np.testing.assert_allclose(T[:, :3, 3], log[pos_f], atol=1e-9)
        np.testing.assert_allclose(T[:, :3, :3], log[rot_f], atol=1e-9)
        path_topic = topic.replace("desired", "desired_path").replace("actual", "actual_path")
        ((_, path),) = msgs[path_topic]
        P = np.array([pose_matrix(p.pose) for p in path.poses])
        np.testing.assert_allclose(P[:, :3, 3], log[pos_f], atol=1e-9)
        np.testing.assert_array_equal([stamp(p.header) for p in path.poses], t_ns)
    P = np.array([pose_matrix(m.pose) for _, m in msgs["/wmra/platform/desired"]])
    np.testing.assert_allclose(P[:, :2, 3], log["platform_des"][:, :2], atol=1e-9)
    np.testing.assert_allclose(np.arctan2(P[:, 1, 0], P[:, 0, 0]),
                               np.remainder(log["platform_des"][:, 2] + np.pi, 2 * np.pi) - np.pi,
                               atol=1e-9)  # fmt: skip
    # the solver facts and their documented layout
    lv = [m for _, m in msgs["/wmra/solver/levels"]]
    L = len(log.meta["levels"])
    assert [(d.label, d.size, d.stride) for d in lv[0].layout.dim] == [
        ("level:" + ",".join(log.meta["levels"]), L, 5 * L),
        ("met,residual,damping,scale,manipulability", 5, 5),
    ]
    A = np.array([m.data for m in lv]).reshape(N, L, 5)
    fields = ("level_met", "level_residual", "level_damping", "level_scale", "level_manip")
    for j, f in enumerate(fields):
        np.testing.assert_allclose(A[:, :, j], log[f], atol=1e-12)
    held = [m for _, m in msgs["/wmra/solver/held"]]
    slots = n + 6
    assert held[0].layout.dim[1].label.split(",")[: n + 1] == [*log.meta["arm_joints"],
                                                               "left wheel speed"]  # fmt: skip
    np.testing.assert_array_equal(np.array([m.data for m in held]).reshape(N, L, slots),
                                  log["held"])  # fmt: skip
    st = [m for _, m in msgs["/wmra/solver/step"]]
    labels = st[0].layout.dim[0].label.split(",")
    S = np.array([m.data for m in st])
    assert labels == [name for name, _, _ in STEP_FIELDS]
    for c, (_, field, i) in enumerate(STEP_FIELDS):
        np.testing.assert_allclose(S[:, c], log[field] if i is None else log[field][:, i],
                                   atol=1e-12, err_msg=field)  # fmt: skip
    meta = json.loads(msgs["/wmra/meta"][0][1].data)
    assert meta == json.loads(json.dumps(log.meta, sort_keys=True))


def test_export_tf_tree_reaches_the_end_effector(wmra_log, exported):
    log = wmra_log
    _, _, msgs = exported
    urdf = msgs["/robot_description"][0][1].data
    assert urdf.startswith("<") and "<robot" in urdf and "package://" not in urdf
    static = {tf.child_frame_id: (tf.header.frame_id, tf_matrix(tf.transform))
              for tf in msgs["/tf_static"][0][1].transforms}  # fmt: skip
    assert static["base_link"][0] == "base_footprint"
    for k in (0, log.rows // 2, log.rows - 1):
        frames = dict(static)
        frames.update({tf.child_frame_id: (tf.header.frame_id, tf_matrix(tf.transform))
                       for tf in msgs["/tf"][k][1].transforms})  # fmt: skip
        T = chain(frames, "ee_link", "odom")
        np.testing.assert_allclose(T[:3, 3], log["ee_pos"][k], atol=1e-9)
        np.testing.assert_allclose(T[:3, :3], log["ee_rot"][k], atol=1e-9)


def test_export_is_deterministic_and_reads_csv_logs(wmra_log, exported, tmp_path):
    path, _, _ = exported
    # the same log, saved as .csv (repr floats) and exported by the command: the same bytes
    wmra_log.save(tmp_path / "run.csv")
    assert main(["export", str(tmp_path / "run.csv"), str(tmp_path / "again.mcap")]) == 0
    assert (tmp_path / "again.mcap").read_bytes() == path.read_bytes()


def test_export_of_a_robot_with_meshes_and_locked_joints(scenario_run, tmp_path):
    log = scenario_run("tiago-track", "mm").log
    short = RunLog({k: v[:5] for k, v in log.arrays.items()}, log.meta)
    path = export_log(short, tmp_path / "tiago.mcap")
    _, msgs = read_mcap(path)
    urdf = msgs["/robot_description"][0][1].data
    assert "package://" not in urdf and "file:///" in urdf  # meshes resolvable here
    static = {tf.child_frame_id: (tf.header.frame_id, tf_matrix(tf.transform))
              for tf in msgs["/tf_static"][0][1].transforms}  # fmt: skip
    assert static["torso_lift_link"][1][2, 3] > 0.15  # locked at 0.15 m above its origin
    for k in range(5):
        frames = dict(static)
        frames.update({tf.child_frame_id: (tf.header.frame_id, tf_matrix(tf.transform))
                       for tf in msgs["/tf"][k][1].transforms})  # fmt: skip
        T = chain(frames, "arm_tool_link", "odom")
        np.testing.assert_allclose(T[:3, 3], short["ee_pos"][k], atol=1e-9)


def test_run_command_writes_the_bag_of_its_log(tmp_path, capsys):
    argv = ["run", "pmm-track", "--variant", "mm", "--quiet", "--log", str(tmp_path / "r.npz")]
    assert main([*argv, "--bag", str(tmp_path / "r.mcap")]) == 0
    export_log(RunLog.load(tmp_path / "r.npz"), tmp_path / "x.mcap")
    assert (tmp_path / "r.mcap").read_bytes() == (tmp_path / "x.mcap").read_bytes()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["export", "{tmp}/missing.npz", "{tmp}/x.mcap"], "does not exist"),
        (["export", "{log}", "{tmp}/x.db3"], "valid choices: a name ending in '.mcap'"),
        (["export", "{log}", "{tmp}/nodir/x.mcap"], "does not exist"),
        (["run", "pmm-track", "--bag", "{tmp}/x.bag"], "valid choices: a name ending in '.mcap'"),
    ],
)
def test_export_bad_input_one_line_exit_2(capsys, tmp_path, wmra_log, argv, needle):
    log = wmra_log.save(tmp_path / "run.npz")
    argv = [a.format(tmp=tmp_path, log=log) for a in argv]
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert not list(tmp_path.glob("*.mcap")) and not list(tmp_path.glob(".*"))


# -- record and replay the odometry square ----------------------------------------------
pytest.importorskip("open3d")
pytest.importorskip("filterpy")

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402

from wmra.bags.record import SQUARE_TOPICS, SquareRecorder  # noqa: E402
from wmra.bags.replay import replay_square  # noqa: E402
from wmra.odometry import SquareConfig, calibration_config, evaluate, run_square  # noqa: E402
from wmra.odometry.calibration import Calibration  # noqa: E402

# smaller than tests/test_odometry.py's SMALL (160 x 120 at 5 Hz): about a second a run
TINY = SquareConfig(side=0.3, speed=0.3, turn_rate=0.8, rate_hz=5, resolution=0.25, seed=1)
KEEP = {"modes": ("offline",), "registrations": ("keyframe",)}
WALL = ("icp_ms_per_frame",)  # the registrations' wall time: the only field that may differ


def assert_docs_equal(a, b, tol=1e-9):
    if "nees" in a and "nees" in b:  # the consistency on a calibration run needs the run
        a, b = dict(a), dict(b)
        for d in (a, b):
            d["nees"] = {"evaluation": d["nees"]["evaluation"]}
    assert set(a) == set(b)
    for k in a:
        if k in WALL:
            continue
        if isinstance(a[k], dict):
            assert_docs_equal(a[k], b[k], tol)
        elif isinstance(a[k], float):
            assert b[k] == pytest.approx(a[k], rel=tol, abs=tol), k
        else:
            assert a[k] == b[k], k


@pytest.fixture(scope="module")
def square_bags(tmp_path_factory):
    """The calibration and evaluation runs recorded (16UC1), and the evaluation run
    recorded again in 32FC1; the direct runs' results."""
    d = tmp_path_factory.mktemp("square")
    runs = {}
    for name, cfg, enc in (("cal16", calibration_config(TINY), "16UC1"), ("run16", TINY, "16UC1"),
                           ("run32", TINY, "32FC1")):  # fmt: skip
        with SquareRecorder(d / f"{name}.mcap", cfg, encoding=enc) as rec:
            runs[name] = run_square(cfg, frame_hook=rec, **KEEP)
    return d, runs


def test_recorded_square_bag_has_the_ros_topics(square_bags):
    d, runs = square_bags
    types, msgs = read_mcap(d / "run16.mcap")
    assert types == SQUARE_TOPICS
    n = len(runs["run16"].t)
    img = [m for _, m in msgs["/camera/depth/image_raw"]]
    assert len(img) == n and img[0].encoding == "16UC1" and img[0].step == 2 * img[0].width
    assert (img[0].width, img[0].height) == (160, 120)
    assert img[0].header.frame_id == "camera_depth_optical_frame"
    mm = np.frombuffer(bytes(img[0].data), "<u2").reshape(120, 160)
    assert 500 <= mm[mm > 0].min() and mm.max() <= 4500  # the Kinect's range, in mm
    info = msgs["/camera/depth/camera_info"][0][1]
    np.testing.assert_allclose(np.reshape(info.k, (3, 3)), [[131.25, 0, 79.5], [0, 131.25, 59.5],
                                                            [0, 0, 1]])  # fmt: skip
    truth = np.array([[m.pose.position.x, m.pose.position.y] for _, m in
                      msgs["/ground_truth/pose"]])  # fmt: skip
    np.testing.assert_allclose(truth, runs["run16"].truth[:, :2], atol=1e-12)
    js = [m for _, m in msgs["/joint_states"]]
    assert js[0].name == ["wheel_left_joint", "wheel_right_joint"]
    counts = np.array([m.position for m in js]) * 2000 / (2 * np.pi)
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-6)  # encoder readings
    # the camera mount: base_link -> camera_link -> optical frame composes to T_PK
    static = {tf.child_frame_id: (tf.header.frame_id, tf_matrix(tf.transform))
              for tf in msgs["/tf_static"][0][1].transforms}  # fmt: skip
    from wmra.odometry import camera_mount

    np.testing.assert_allclose(chain(static, "camera_depth_optical_frame", "base_link"),
                               camera_mount(), atol=1e-12)  # fmt: skip
    _, msgs32 = read_mcap(d / "run32.mcap")
    img32 = msgs32["/camera/depth/image_raw"][0][1]
    assert img32.encoding == "32FC1" and img32.step == 4 * img32.width
    # the same first frame (same seed, same pose) in metres and in millimetres
    z = np.frombuffer(bytes(img32.data), "<f4").reshape(120, 160)
    assert np.array_equal(z > 0, mm > 0)
    np.testing.assert_allclose(mm / 1000.0, z, atol=0.0005 + 1e-7)
    from wmra.bags.messages import decode_depth

    np.testing.assert_allclose(decode_depth(img[0]), mm / 1000.0, rtol=1e-7)
    np.testing.assert_array_equal(decode_depth(img32), z)


@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_replay_equals_the_direct_run(square_bags, encoding):
    d, runs = square_bags
    name = "run16" if encoding == "16UC1" else "run32"
    direct = evaluate(runs["cal16"], runs[name])
    cal = replay_square(d / "cal16.mcap")
    rep = replay_square(d / f"{name}.mcap")
    assert rep.has_truth and rep.skipped == 0
    np.testing.assert_allclose(rep.run.truth, runs[name].truth, atol=1e-9)
    np.testing.assert_array_equal(rep.run.encoder, runs[name].encoder)
    assert rep.run.config.rate_hz == TINY.rate_hz
    assert_docs_equal(direct, evaluate(cal.run, rep.run))
    # the covariances through a file give the same estimates
    learned = Calibration.learn(runs["cal16"], [("offline", "keyframe")])
    path = learned.save(d / f"fusion-{encoding}.json")
    assert_docs_equal(direct, evaluate(Calibration.load(path), rep.run))


def rewrite(src: Path, dst: Path, rename: dict[str, str], storage: StoragePlugin, edit=None):
    """Copy a bag with its topics renamed (and messages edited) into another storage."""
    with AnyReader([src]) as reader, Writer(dst, version=9, storage_plugin=storage) as writer:
        conns = {}
        for c in reader.connections:
            conns[c.id] = writer.add_connection(rename.get(c.topic, c.topic), c.msgtype,
                                                typestore=reader.typestore)  # fmt: skip
        for c, ts, raw in reader.messages():
            if edit is not None:
                msg = reader.deserialize(raw, c.msgtype)
                if edit(c.topic, msg):
                    raw = reader.typestore.serialize_cdr(msg, c.msgtype)
            writer.write(conns[c.id], ts, raw)


def test_replay_of_a_sqlite3_bag_with_other_names_through_the_flags(square_bags, tmp_path, capsys):
    d, runs = square_bags
    direct = evaluate(runs["cal16"], runs["run16"])
    rename = {"/camera/depth/image_raw": "/kinect/depth_registered/image_raw",
              "/camera/depth/camera_info": "/kinect/depth_registered/info",
              "/joint_states": "/base/joints", "/ground_truth/pose": "/mocap/chair"}  # fmt: skip
    for name in ("cal16", "run16"):
        rewrite(d / f"{name}.mcap", tmp_path / name, rename, StoragePlugin.SQLITE3)
    assert (tmp_path / "run16" / "metadata.yaml").is_file()
    assert list((tmp_path / "run16").glob("*.db3"))
    flags = ["--depth", "/kinect/depth_registered/image_raw", "--camera-info",
             "/kinect/depth_registered/info", "--joints", "/base/joints", "--truth",
             "/mocap/chair", "--camera-frame", "camera_depth_optical_frame"]  # fmt: skip
    outs = ["--json", str(tmp_path / "out.json"), "--quiet", "--tum", str(tmp_path / "tum"),
            "--fusion-out", str(tmp_path / "f.json")]  # fmt: skip
    code = main(["odometry", "replay", str(tmp_path / "run16"), *flags, "--calibration",
                 str(tmp_path / "cal16"), *outs])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert_docs_equal(direct, json.loads((tmp_path / "out.json").read_text()))
    assert (tmp_path / "tum" / "truth.tum").is_file()
    # the same with the covariances from the file, and without the truth
    code = main(["odometry", "replay", str(d / "run16.mcap"), "--no-truth",
                 "--fusion", str(tmp_path / "f.json"), "--json", str(tmp_path / "nt.json"),
                 "--quiet"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    doc = json.loads((tmp_path / "nt.json").read_text())
    assert doc["ground_truth"] is False and doc["frames"] == len(runs["run16"].t)
    enc = doc["methods"]["encoder"]["final_pose"]
    np.testing.assert_allclose(enc, runs["run16"].encoder[-1], atol=1e-12)


def _truncate(src: Path, dst: Path) -> None:
    data = src.read_bytes()
    dst.write_bytes(data[: len(data) // 2])


def _rgb(src: Path, dst: Path) -> None:
    def edit(topic, msg):
        if topic == "/camera/depth/image_raw":
            msg.encoding = "rgb8"
            return True
        return False

    tmp = dst.with_name("rgb")
    rewrite(src, tmp, {}, StoragePlugin.MCAP, edit)
    next(tmp.glob("*.mcap")).rename(dst)
    shutil.rmtree(tmp)


@pytest.mark.parametrize(
    ("make", "flags", "needle"),
    [
        (None, ["--depth", "/camera/rgb/image_raw"],
         "has no topic '/camera/rgb/image_raw' (choose another with --depth); its topics: "),
        (None, ["--joints", "/odom"], "topic '/odom' in 'bag.mcap' carries nav_msgs/msg/Odometry, "
                                      "not sensor_msgs/msg/JointState"),
        (None, ["--wheel-joints", "left,right"], "have no wheel joint 'left'"),
        (None, ["--camera-frame", "kinect_optical"], "no transform from 'base_link' to "
                                                     "'kinect_optical'"),
        (None, ["--truth", "/mocap"], "has no topic '/mocap' (choose another with --truth)"),
        (_rgb, [], "has encoding 'rgb8', which is not depth; valid choices: '16UC1' (mm), "
                   "'32FC1' (m)"),
        (_truncate, [], "cannot be read (truncated or not a ROS 2 bag?)"),
        ("missing", [], "bag '{tmp}/bag.mcap' does not exist"),
        (None, ["--no-fusion"], "give either --calibration BAG"),
    ],
)  # fmt: skip
def test_replay_bad_bag_one_line_exit_2(square_bags, tmp_path, capsys, make, flags, needle):
    d, _ = square_bags
    bag = tmp_path / "bag.mcap"
    if make is None:
        bag.write_bytes((d / "run16.mcap").read_bytes())
    elif callable(make):
        make(d / "run16.mcap", bag)
    cal = [] if "--no-fusion" in flags else ["--calibration", str(d / "cal16.mcap")]
    flags = [f for f in flags if f != "--no-fusion"]
    outs = ["--json", str(tmp_path / "o.json"), "--plot", str(tmp_path / "o.png"), "--tum",
            str(tmp_path / "tum"), "--fusion-out", str(tmp_path / "f.json")]  # fmt: skip
    with pytest.raises(SystemExit) as info:
        main(["odometry", "replay", str(bag), *flags, *cal, *outs, "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("wmra") and "Traceback" not in err
    assert needle.format(tmp=tmp_path) in err, err
    # nothing half-written
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if make == "missing" else ["bag.mcap"])


def test_a_failed_recording_leaves_no_bag(tmp_path):
    with pytest.raises(RuntimeError), SquareRecorder(tmp_path / "x.mcap", TINY) as rec:
        rec(0, 0.0, np.ones((120, 160), np.float32), np.zeros(3), np.zeros(2))
        raise RuntimeError("the run failed")
    assert list(tmp_path.iterdir()) == []


# -- TUM files and evo --------------------------------------------------------------------
def test_ape_and_rpe_equal_evos_on_the_tum_files(square_bags, tmp_path):
    evo_file = pytest.importorskip("evo.tools.file_interface")
    from evo.core import metrics
    from evo.core.metrics import PoseRelation, Unit

    from wmra.odometry import estimate
    from wmra.odometry.tum import write_tum_set

    _, runs = square_bags
    cal, run = runs["cal16"], runs["run16"]
    doc = evaluate(cal, run)
    write_tum_set(tmp_path, run.t, estimate(cal, run), run.truth, "offline-keyframe-")
    ref = evo_file.read_tum_trajectory_file(str(tmp_path / "truth.tum"))
    np.testing.assert_array_equal(ref.timestamps, run.t)
    delta = round(run.config.rate_hz)  # our RPE: frame pairs one second apart, all of them
    for method, ours in doc["methods"].items():
        est = evo_file.read_tum_trajectory_file(str(tmp_path / f"offline-keyframe-{method}.tum"))
        ape = metrics.APE(PoseRelation.translation_part)  # no alignment, no scale
        ape.process_data((ref, est))
        assert ape.get_statistic(metrics.StatisticsType.rmse) == pytest.approx(
            ours["ape_rmse_m"], abs=1e-9
        )
        rpe = metrics.RPE(PoseRelation.translation_part, delta=delta, delta_unit=Unit.frames,
                          all_pairs=True)  # fmt: skip
        rpe.process_data((ref, est))
        assert rpe.get_statistic(metrics.StatisticsType.rmse) == pytest.approx(
            ours["rpe_rmse_m"], abs=1e-9
        )


def test_without_the_bags_extra_one_line_naming_it(monkeypatch, capsys, tmp_path):
    import wmra

    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.setitem(sys.modules, name, None)  # as if rosbags were not installed
    for name in [m for m in sys.modules if m.startswith("wmra.bags")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.delattr(wmra, "bags", raising=False)
    for argv in (["export", "x.npz", str(tmp_path / "y.mcap")],
                 ["run", "pmm-track", "--bag", str(tmp_path / "y.mcap")],
                 ["odometry", "replay", "x.mcap", "--fusion", "f.json"]):  # fmt: skip
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "pip install 'wmra[bags]'" in err, err


def test_square_command_records_and_replay_command_reproduces_it(tmp_path):
    # fresh processes: the commands import what they need themselves
    cfg = ["--loops", "1", "--side", "0.3", "--rate", "5", "--resolution", "0.25", "--quiet"]
    out = [sys.executable, "-m", "wmra", "odometry"]

    def wmra_cmd(*argv: str) -> None:
        proc = subprocess.run([*out, *argv], capture_output=True, text=True, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr

    wmra_cmd("square", *cfg, "--bag", "sq.mcap", "--calibration-bag", "cal.mcap",
             "--fusion-out", "fusion.json", "--tum", "tum", "--json", "sq.json")  # fmt: skip
    wmra_cmd("replay", "sq.mcap", "--fusion", "fusion.json", "--json", "rep.json", "--quiet",
             "--tum", "tum-rep")  # fmt: skip
    assert_docs_equal(json.loads((tmp_path / "sq.json").read_text()),
                      json.loads((tmp_path / "rep.json").read_text()))  # fmt: skip
    names = sorted(p.name for p in (tmp_path / "tum").iterdir())
    methods = ("encoder", "icp", "icp_optimised", "icp_updated")
    assert names == sorted(["truth.tum"] + [f"offline-keyframe-{m}.tum" for m in methods])
    a = np.loadtxt(tmp_path / "tum" / "offline-keyframe-icp_optimised.tum")
    b = np.loadtxt(tmp_path / "tum-rep" / "offline-keyframe-icp_optimised.tum")
    np.testing.assert_allclose(a, b, atol=1e-9)
