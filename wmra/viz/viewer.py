"""meshcat viewer: the robot from its URDF visuals, its paths, frames, and a logged run.

The robot is drawn by Pinocchio's ``MeshcatVisualizer`` from the visual geometry of the
URDF the robot was built from (:attr:`MobileManipulator.urdf_xml`, meshes resolved through
:attr:`MobileManipulator.package_dirs`). Paths are meshcat lines, frames are triads, and a
logged run becomes a meshcat animation that the browser plays by itself (the page's
"Animations" controls), so nothing has to keep streaming from Python.

The scene goes to a ``meshcat.Visualizer`` (a server on localhost; :func:`serve` starts
one) or to a :class:`~wmra.viz.scene.SceneRecorder` (in memory, for tests and scripts).

Scene layout under ``/meshcat/<root>`` (default root ``wmra``)::

    robot/visuals/<geometry>     the robot (Pinocchio's naming)
    paths/<name>                 lines: ee_desired, ee_actual, platform_desired, platform_actual
    frames/<name>/<i>            triads: ee and platform frames at intervals
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import DimensionError, InvalidValueError, ViewerError
from ..robot import MobileManipulator, State

try:  # meshcat is the `viz` extra
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ViewerError("the meshcat viewer needs the 'viz' extra: pip install 'wmra[viz]'") from exc

__all__ = ["COLORS", "Camera", "Viewer", "serve"]

logger = logging.getLogger(__name__)

#: Line colours (0xRRGGBB) of the paths drawn by :meth:`Viewer.show_run`.
COLORS = {
    "ee_desired": 0x1F77B4,
    "ee_actual": 0xD62728,
    "platform_desired": 0x2CA02C,
    "platform_actual": 0xFF7F0E,
}

#: meshcat's default camera: three.js PerspectiveCamera(75°, aspect, 0.01 m, 100 m)
MESHCAT_FOV_DEG = 75.0


def serve() -> Any:
    """Start a meshcat server on localhost (free ports from 7000) and connect to it.

    meshcat prints its URL on stdout; here it is logged instead, and the caller gets it
    from ``.url()``. The server process ends with this Python process.

    Raises:
        ViewerError: The server could not start.
    """
    quiet = io.StringIO()
    try:
        with contextlib.redirect_stdout(quiet):
            vis = meshcat.Visualizer()
    except Exception as exc:  # zmq / tornado errors
        raise ViewerError(f"the meshcat server did not start: {exc}") from exc
    logger.info("meshcat server at %s", vis.url())
    return vis


@dataclass(frozen=True)
class Camera:
    """A perspective camera looking at ``target`` from ``position``, z up.

    Args:
        target: Point looked at [m] (world).
        position: Camera position [m] (world).
        fov_deg: Vertical field of view [deg] (meshcat's default 75°).
    """

    target: tuple[float, float, float]
    position: tuple[float, float, float]
    fov_deg: float = MESHCAT_FOV_DEG

    def __post_init__(self) -> None:
        t, p = np.asarray(self.target, float), np.asarray(self.position, float)
        if t.shape != (3,) or p.shape != (3,) or not np.all(np.isfinite(np.r_[t, p])):
            raise InvalidValueError(f"camera target and position must be finite 3-vectors: {self}")
        d = t - p
        if np.linalg.norm(d) < 1e-6 or np.linalg.norm(d[:2]) < 1e-9 * np.linalg.norm(d):
            raise InvalidValueError(
                f"the camera must be away from its target and not straight above it: {self}"
            )
        if not 1.0 <= self.fov_deg <= 170.0:
            raise InvalidValueError(f"fov_deg {self.fov_deg} outside [1, 170] deg")

    @classmethod
    def framing(
        cls,
        points: np.ndarray,
        direction: Sequence[float] = (0.9, -1.6, 1.0),
        fov_deg: float = MESHCAT_FOV_DEG,
        aspect: float = 4 / 3,
        margin: float = 1.1,
    ) -> Camera:
        """A camera that sees every point, from ``direction`` (world, towards the camera).

        Args:
            points: (N, 3) points to keep in view [m].
            direction: Direction from the target to the camera.
            fov_deg: Vertical field of view [deg].
            aspect: Image width / height.
            margin: Extra distance factor (> 1 leaves a border).
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if not len(pts) or not np.all(np.isfinite(pts)):
            raise InvalidValueError("Camera.framing needs finite points")
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        center = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.1)
        half = math.radians(fov_deg) / 2
        half_h = math.atan(math.tan(half) * min(aspect, 1.0))
        dist = margin * radius / math.sin(min(half, half_h))
        u = np.asarray(direction, dtype=float)
        u = u / np.linalg.norm(u)
        return cls(tuple(center), tuple(center + dist * u), fov_deg)

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward) unit vectors of the camera in the world."""
        forward = np.asarray(self.target, float) - np.asarray(self.position, float)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        return right, np.cross(right, forward), forward

    def project(self, points: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (u right, v down) and depth of world points.

        Args:
            points: (N, 3) world points [m].
            width: Image width [px].
            height: Image height [px].

        Returns:
            (N, 2) pixels [px] and (N,) depth along the view axis [m] (≤ 0: behind).
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        right, up, forward = self.basis()
        rel = pts - np.asarray(self.position, float)
        depth = rel @ forward
        f = (height / 2) / math.tan(math.radians(self.fov_deg) / 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = width / 2 + f * (rel @ right) / depth
            v = height / 2 - f * (rel @ up) / depth
        return np.column_stack([u, v]), depth


def _visual_model(robot: MobileManipulator) -> pin.GeometryModel:
    if not robot.urdf_xml:
        raise ViewerError(
            f"robot {robot.name!r} has no URDF text to read visuals from; build it with "
            "MobileManipulator.from_urdf or wmra.load_robot"
        )
    try:
        return pin.buildGeomFromUrdfString(
            robot.model, robot.urdf_xml, pin.GeometryType.VISUAL, package_dirs=robot.package_dirs
        )
    except (ValueError, RuntimeError) as exc:
        raise ViewerError(
            f"cannot load the visuals of {robot.name!r}: {exc} (package_dirs: "
            f"{robot.package_dirs}; pass package_dirs= to from_urdf to resolve package:// "
            "meshes)"
        ) from exc


def _local_box(obj: pin.GeometryObject) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding box of a geometry in its own frame, mesh scale applied [m]."""
    geom = obj.geometry
    geom.computeLocalAABB()
    box = geom.aabb_local
    scale = np.asarray(obj.meshScale, dtype=float).reshape(3)
    lo, hi = np.asarray(box.min_) * scale, np.asarray(box.max_) * scale
    return np.minimum(lo, hi), np.maximum(lo, hi)


def _points(points: np.ndarray, what: str) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise DimensionError(f"{what}: expected (N >= 2, 3) points [m], got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InvalidValueError(f"{what}: points must be finite")
    return pts


def _platform_transform(x: float, y: float, phi: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(phi), math.sin(phi)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [x, y, z]
    return T


class Viewer:
    """A meshcat scene of one robot.

    Args:
        robot: The robot (its URDF visuals are drawn).
        scene: A ``meshcat.Visualizer`` or :class:`~wmra.viz.scene.SceneRecorder`; None
            starts a meshcat server (:func:`serve`).
        root: Scene node under which everything is drawn.

    Raises:
        ViewerError: No URDF text, or a mesh that cannot be found.
    """

    def __init__(self, robot: MobileManipulator, scene: Any = None, *, root: str = "wmra") -> None:
        if not root or "/" in root.strip("/"):
            raise InvalidValueError(f"root must be one path element, got {root!r}")
        self.robot = robot
        self.root = root.strip("/")
        self.scene = scene if scene is not None else serve()
        self.visual_model = _visual_model(robot)
        self.visual_data = self.visual_model.createData()
        self._data = robot.model.createData()
        self._pin = MeshcatVisualizer(robot.model, None, self.visual_model)
        self._pin.initViewer(viewer=self.scene)
        self._pin.loadViewerModel(rootNodeName=f"{self.root}/robot")
        #: The camera last set with :meth:`set_camera` (None: meshcat's default).
        self.camera: Camera | None = None
        self.display(robot.state())

    @classmethod
    def for_log(
        cls,
        log: Any,
        scene: Any = None,
        *,
        robot: MobileManipulator | None = None,
        animate: bool = True,
        fps: float = 25.0,
        play: bool = False,
    ) -> Viewer:
        """A viewer of a logged run: robot, paths, frames, animation, and a camera
        framing it all.

        Args:
            log: A :class:`~wmra.scenarios.RunLog`, a run result, or a log file path.
            scene: As for :class:`Viewer`.
            robot: The robot; default the embedded robot named in the log's metadata.
            animate: Add the animation.
            fps: Animation frame rate [1/s].
            play: Start playing when a browser connects.

        Raises:
            ViewerError: The log names no robot and none is given.
        """
        from ..models import load_robot
        from ..scenarios.log import RunLog

        if isinstance(log, (str, bytes)) or hasattr(log, "__fspath__"):
            log = RunLog.load(log)
        log = getattr(log, "log", log)
        if robot is None:
            name = log.meta.get("robot")
            if not name:
                raise ViewerError("the log's metadata names no robot; pass robot=")
            robot = load_robot(name)
        viewer = cls(robot, scene)
        viewer.show_run(log, animate=animate, fps=fps, play=play)
        viewer.set_camera(viewer.framing(log))
        return viewer

    def framing(self, log: Any | None = None, state: State | None = None) -> Camera:
        """A camera seeing the robot at ``state`` (default: the log's first row, else
        home) and every path of ``log``.
        """
        pts = []
        if log is not None:
            log = getattr(log, "log", log)
            pts += [log["ee_pos"], log["ee_pos_des"]]
            pts += [
                np.hstack([log[k][:, :2], np.zeros((log.rows, 1))])
                for k in ("platform", "platform_des")
            ]
            if state is None:
                state = State(log["arm"][0], log["platform"][0])
        state = state if state is not None else self.robot.state()
        pts.append(self.robot_points(state))
        return Camera.framing(np.vstack(pts))

    def robot_points(self, state: State) -> np.ndarray:
        """Corners of each visual geometry's bounding box at ``state`` ((8 G, 3) [m])."""
        corners = []
        placements = self.placements(state)
        for obj, T in zip(self.visual_model.geometryObjects, placements.values(), strict=True):
            lo, hi = _local_box(obj)
            box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])  # fmt: skip
            corners.append(box @ T[:3, :3].T + T[:3, 3])
        return np.vstack(corners)

    # -- basics -----------------------------------------------------------------------
    def url(self) -> str:
        """The page's URL (a served scene only)."""
        return self.scene.url()

    def node(self, path: str) -> Any:
        """The scene node ``<root>/<path>``."""
        return self.scene[f"{self.root}/{path}"]

    def visual_nodes(self) -> list[str]:
        """Scene paths (relative to meshcat's root) of the robot's visual geometries."""
        return [
            self._pin.getViewerNodeName(obj, pin.GeometryType.VISUAL)
            for obj in self.visual_model.geometryObjects
        ]

    def placements(self, state: State) -> dict[str, np.ndarray]:
        """World placement (4x4, unscaled) of each visual geometry at ``state`` [m]."""
        q = self.robot.to_configuration(state)
        pin.forwardKinematics(self.robot.model, self._data, q)
        pin.updateGeometryPlacements(
            self.robot.model, self._data, self.visual_model, self.visual_data
        )
        return {
            name: self.visual_data.oMg[i].homogeneous.copy()
            for i, name in enumerate(self.visual_nodes())
        }

    def display(self, state: State) -> None:
        """Draw the robot at ``state``."""
        self._pin.display(self.robot.to_configuration(state))

    def set_camera(self, camera: Camera) -> None:
        """Point meshcat's default camera: at ``camera.position``, looking at its target.

        meshcat 0.3's orbit controls always look at the page's origin, so the target is
        moved there: the scene root, the grid and the axes are shifted by −target (world
        coordinates inside the scene are unchanged), and the camera sits at
        position − target. Orbiting with the mouse then turns about the target.
        """
        self.camera = camera
        target = np.asarray(camera.target, float)
        offset = np.asarray(camera.position, float) - target
        shift = np.eye(4)
        shift[:3, 3] = -target
        for path in (f"/meshcat/{self.root}", "/Grid", "/Axes"):
            self.scene[path].set_transform(shift)
        self.scene["/Cameras/default"].set_transform(np.eye(4))
        # the camera node is y-up (three.js), rotated +90° about x into the z-up world
        self.scene["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
        )
        self.scene["/Cameras/default/rotated/<object>"].set_property("fov", camera.fov_deg)

    def ready_js(self) -> str:
        """A JavaScript condition, true in a meshcat page once this scene has arrived: all
        visual geometries exist and the camera sits where :meth:`set_camera` put it.
        """
        path = ", ".join(repr(p) for p in ["meshcat", *self.root.split("/"), "robot", "visuals"])
        cond = [
            f"typeof viewer !== 'undefined' && Object.keys(viewer.scene_tree.find([{path}])"
            f".children).length === {len(self.visual_nodes())}"
        ]
        if self.camera is not None:
            off = np.asarray(self.camera.position, float) - np.asarray(self.camera.target, float)
            local = (off[0], off[2], -off[1])  # the y-up camera node's coordinates
            cond += [
                f"Math.abs(viewer.camera.position.{a} - ({float(v)!r})) < 1e-6"
                for a, v in zip("xyz", local, strict=True)
            ]
        return " && ".join(cond)

    def screenshot(
        self, path: str | os.PathLike[str] | None = None, width: int = 800, height: int = 600
    ) -> np.ndarray:
        """Render the served page in headless Chromium (:mod:`wmra.viz.browser`).

        Args:
            path: Also write the image as PNG here.
            width: Image width [px].
            height: Image height [px].

        Returns:
            (height, width, 3) uint8 RGB image.

        Raises:
            ViewerError: The scene is not served, or no Chromium is installed.
        """
        from PIL import Image

        from .browser import HeadlessChromium

        url = self.url()
        with HeadlessChromium(width, height) as browser:
            browser.open(url)
            browser.wait_for(self.ready_js())
            browser.wait_for("new Promise(r => requestAnimationFrame(() => r(true)))")
            image = browser.screenshot()
        if path is not None:
            Image.fromarray(image).save(path)
            logger.info("viewer screenshot written to %s", path)
        return image

    def set_background(
        self, top: Sequence[float] = (1.0, 1.0, 1.0), bottom: Sequence[float] | None = None
    ) -> None:
        """Background colours, RGB in [0, 1] (one colour: uniform)."""
        self.scene["/Background"].set_property("top_color", list(top))
        self.scene["/Background"].set_property("bottom_color", list(bottom or top))

    def show_helpers(self, grid: bool = True, axes: bool = True) -> None:
        """Show or hide meshcat's ground grid and world axes."""
        self.scene["/Grid"].set_property("visible", bool(grid))
        self.scene["/Axes"].set_property("visible", bool(axes))

    # -- overlays ---------------------------------------------------------------------
    def show_path(
        self, name: str, points: np.ndarray, color: int = 0x1F77B4, linewidth: float = 2.0
    ) -> None:
        """Draw a polyline through ``points`` ((N, 3) [m]) at ``paths/<name>``."""
        pts = _points(points, f"path {name!r}")
        line = mg.Line(
            mg.PointsGeometry(pts.T.astype(np.float32)),
            mg.LineBasicMaterial(color=int(color), linewidth=float(linewidth)),
        )
        self.node(f"paths/{name}").set_object(line)

    def show_frames(self, name: str, transforms: Sequence[np.ndarray], scale: float = 0.1) -> None:
        """Draw a triad (x red, y green, z blue) per 4x4 transform at ``frames/<name>/<i>``.

        Args:
            name: Group name.
            transforms: World transforms [m].
            scale: Axis length [m].
        """
        self.node(f"frames/{name}").delete()
        for i, T in enumerate(transforms):
            T = np.asarray(T, dtype=float)
            if T.shape != (4, 4):
                raise DimensionError(f"frame {i} of {name!r}: expected 4x4, got {T.shape}")
            node = self.node(f"frames/{name}/{i}")
            node.set_object(mg.triad(scale))
            node.set_transform(T)

    def show_run(
        self,
        log: Any,
        *,
        frames: int = 8,
        frame_scale: float = 0.12,
        animate: bool = True,
        fps: float = 25.0,
        play: bool = False,
    ) -> None:
        """Draw a logged run: desired and actual paths, frames at intervals, animation.

        Args:
            log: A :class:`~wmra.scenarios.RunLog` (or a run result with ``.log``).
            frames: Number of end-effector and platform frames drawn along the run.
            frame_scale: Triad axis length [m].
            animate: Add the run as a meshcat animation.
            fps: Animation frame rate [1/s]; the run is sampled at this rate of its time.
            play: Start playing when a browser connects (else use the page's controls).
        """
        log = getattr(log, "log", log)
        rows = log.rows
        if rows < 2:
            raise InvalidValueError(f"a run log needs at least 2 rows to draw, got {rows}")
        arm = np.asarray(log["arm"], dtype=float)
        if arm.shape[1] != self.robot.n:
            raise DimensionError(
                f"the log has {arm.shape[1]} arm joints, robot {self.robot.name!r} has "
                f"{self.robot.n}"
            )
        lift = 0.005  # platform paths drawn 5 mm above the ground grid [m]
        ground = np.full((rows, 1), lift)
        self.show_path("ee_desired", log["ee_pos_des"], COLORS["ee_desired"])
        self.show_path("ee_actual", log["ee_pos"], COLORS["ee_actual"])
        self.show_path(
            "platform_desired", np.hstack([log["platform_des"][:, :2], ground]),
            COLORS["platform_desired"],
        )  # fmt: skip
        self.show_path(
            "platform_actual", np.hstack([log["platform"][:, :2], ground]),
            COLORS["platform_actual"],
        )  # fmt: skip
        idx = np.unique(np.linspace(0, rows - 1, max(int(frames), 2)).round().astype(int))
        ee_T = []
        for i in idx:
            T = np.eye(4)
            T[:3, :3] = log["ee_rot"][i]
            T[:3, 3] = log["ee_pos"][i]
            ee_T.append(T)
        self.show_frames("ee", ee_T, frame_scale)
        self.show_frames(
            "platform",
            [_platform_transform(*log["platform"][i], z=lift) for i in idx],
            frame_scale,
        )
        states = [State(arm[i], log["platform"][i]) for i in range(rows)]
        self.display(states[0])
        if animate:
            self.animate(states, np.asarray(log["t"], dtype=float), fps=fps, play=play)

    def animate(
        self, states: Sequence[State], times: np.ndarray, fps: float = 25.0, play: bool = False
    ) -> Animation:
        """Send the states as a meshcat animation, sampled at ``fps`` of their time.

        Args:
            states: Robot states.
            times: Their times [s], non-decreasing.
            fps: Frame rate [1/s].
            play: Start playing at once.

        Returns:
            The animation (its clips hold one track per visual geometry).
        """
        times = np.asarray(times, dtype=float)
        if len(states) != len(times) or len(states) < 2:
            raise DimensionError(f"{len(states)} states and {len(times)} times (need ≥ 2, equal)")
        if not np.all(np.diff(times) >= 0) or not np.all(np.isfinite(times)):
            raise InvalidValueError("animation times must be finite and non-decreasing [s]")
        if not fps > 0:
            raise InvalidValueError(f"fps must be > 0, got {fps}")
        n_frames = max(math.floor((times[-1] - times[0]) * fps) + 1, 2)
        sample_t = times[0] + np.arange(n_frames) / fps
        rows = np.minimum(np.searchsorted(times, sample_t), len(states) - 1)
        anim = Animation(default_framerate=fps)
        for frame, i in enumerate(rows):
            with anim.at_frame(self.scene, frame) as f:
                for name, T in self.placements(states[int(i)]).items():
                    # what set_transform records, with Pinocchio's quaternion (x, y, z, w)
                    # instead of meshcat's eigen-decomposition (10x slower)
                    node = f[name]
                    node.set_property("position", "vector3", T[:3, 3].tolist())
                    quat = pin.Quaternion(T[:3, :3]).coeffs()
                    node.set_property("quaternion", "quaternion", quat.tolist())
        self.scene.set_animation(anim, play=play)
        logger.info("animation: %d frames at %g fps from %d states", n_frames, fps, len(states))
        return anim
