"""A meshcat scene recorded in memory: the same calls as ``meshcat.Visualizer``, no server.

:class:`SceneRecorder` takes ``set_object`` / ``set_transform`` / ``set_property`` /
``delete`` / ``set_animation`` exactly as a ``meshcat.Visualizer`` does (Pinocchio's
``MeshcatVisualizer`` accepts it as its viewer), and keeps the resulting scene tree so that
it can be inspected (tests, scripts) without a browser or a server.

>>> from wmra.viz.scene import SceneRecorder
>>> import meshcat.geometry as g
>>> scene = SceneRecorder()
>>> scene["robot/box"].set_object(g.Box([1.0, 1.0, 1.0]))
>>> scene.node("robot/box").geometry_type
'BoxGeometry'
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InvalidValueError, ViewerError, choices

try:  # meshcat is the `viz` extra
    from meshcat.path import Path as MeshcatPath
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ViewerError("the meshcat scene needs the 'viz' extra: pip install 'wmra[viz]'") from exc

__all__ = ["SceneNode", "SceneRecorder"]

logger = logging.getLogger(__name__)


@dataclass
class SceneNode:
    """One node of a recorded scene.

    Attributes:
        path: The node's absolute path (``"/meshcat/wmra/robot/visuals/link_1_0"``).
        geometry: The meshcat geometry set on it (None: a group node).
        material: Its material.
        transform: Its homogeneous transform relative to its parent [m].
        properties: ``set_property`` values by key.
    """

    path: str
    geometry: Any = None
    material: Any = None
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))
    properties: dict[str, Any] = field(default_factory=dict)

    @property
    def geometry_type(self) -> str | None:
        """The geometry's three.js type (``"BoxGeometry"``, ``"_meshfile_geometry"``, ...),
        or for an object such as a line or point cloud its object type (``"Line"``).
        """
        if self.geometry is None:
            return None
        lowered = _lower(self.geometry)
        if isinstance(lowered, dict):
            return lowered.get("type")
        return type(self.geometry).__name__


def _lower(geometry: Any) -> Any:
    """A geometry's (or object's) three.js type description."""
    lower = getattr(geometry, "lower", None)
    if lower is None:
        return None
    try:
        lowered = lower({})  # a geometry: lower(object_data)
    except TypeError:
        lowered = lower()  # an object (line, points, ...): lower()
    if isinstance(lowered, dict) and isinstance(lowered.get("object"), dict):
        return lowered["object"]
    return lowered


class _Tree:
    """The shared state of one recorded scene."""

    def __init__(self) -> None:
        self.nodes: dict[tuple[str, ...], SceneNode] = {}
        self.animation: Any = None
        self.animation_options: dict[str, Any] = {}
        self.commands = 0


class SceneRecorder:
    """An in-memory stand-in for ``meshcat.Visualizer`` (same path semantics).

    Args:
        entries: Path of this view (default ``("meshcat",)``, meshcat's root).
    """

    def __init__(self, entries: tuple[str, ...] = ("meshcat",), _tree: _Tree | None = None) -> None:
        self._entries = tuple(entries)
        self._tree = _tree if _tree is not None else _Tree()

    @property
    def path(self) -> MeshcatPath:
        """The path of this view, as meshcat's ``Path`` (``meshcat.animation`` reads it)."""
        return MeshcatPath(self._entries)

    # -- meshcat.Visualizer's interface ------------------------------------------------
    def __getitem__(self, path: str) -> SceneRecorder:
        entries = self._entries
        for element in str(path).split("/"):
            entries = () if element == "" else (*entries, element)
        return SceneRecorder(entries, self._tree)

    def _node(self) -> SceneNode:
        self._tree.commands += 1
        node = self._tree.nodes.get(self._entries)
        if node is None:
            node = self._tree.nodes[self._entries] = SceneNode("/" + "/".join(self._entries))
        return node

    def set_object(self, geometry: Any, material: Any = None) -> None:
        """Set this node's geometry (and material)."""
        node = self._node()
        node.geometry, node.material = geometry, material

    def set_transform(self, matrix: np.ndarray | None = None) -> None:
        """Set this node's homogeneous transform relative to its parent [m]."""
        T = np.eye(4) if matrix is None else np.asarray(matrix, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InvalidValueError(f"a transform must be a finite 4x4 matrix, got {T!r}")
        self._node().transform = T.copy()

    def set_property(self, key: str, value: Any) -> None:
        """Set one property (``"visible"``, ``"position"``, ``"top_color"``, ...)."""
        self._node().properties[key] = value

    def set_animation(self, animation: Any, play: bool = True, repetitions: int = 1) -> None:
        """Store a ``meshcat.animation.Animation`` (one per scene, as meshcat does)."""
        self._tree.commands += 1
        self._tree.animation = animation
        self._tree.animation_options = {"play": play, "repetitions": repetitions}

    def delete(self) -> None:
        """Delete this node and everything under it."""
        self._tree.commands += 1
        n = len(self._entries)
        for key in [k for k in self._tree.nodes if k[:n] == self._entries]:
            del self._tree.nodes[key]

    def get_image(self) -> None:
        """A recorder draws nothing; meshcat's ``get_image`` needs a browser."""
        raise ViewerError("a SceneRecorder renders nothing; serve a meshcat.Visualizer instead")

    def url(self) -> str:
        """Not served: raises (meshcat's ``url()`` needs a server)."""
        raise ViewerError("a SceneRecorder is not served; use a meshcat.Visualizer for a URL")

    # -- inspection -----------------------------------------------------------------------
    def _key(self, path: str) -> tuple[str, ...]:
        return self[path]._entries

    def node(self, path: str) -> SceneNode:
        """The node at ``path`` (relative to this view, or absolute with a leading '/').

        Raises:
            InvalidValueError: No node there (the message lists the nodes below this view).
        """
        key = self._key(path)
        try:
            return self._tree.nodes[key]
        except KeyError:
            raise InvalidValueError(
                f"no scene node at {'/' + '/'.join(key)!r}; nodes: {choices(self.paths())}"
            ) from None

    def has(self, path: str) -> bool:
        """Whether a node exists at ``path``."""
        return self._key(path) in self._tree.nodes

    def paths(self, under: str = "") -> list[str]:
        """Absolute paths of the nodes under ``under`` (relative to this view), sorted."""
        prefix = self._key(under) if under else self._entries
        n = len(prefix)
        return sorted(node.path for k, node in self._tree.nodes.items() if k[:n] == prefix)

    def world_transform(self, path: str) -> np.ndarray:
        """The node's transform composed with its ancestors' (world frame) [m]."""
        key = self._key(path)
        T = np.eye(4)
        for i in range(1, len(key) + 1):
            node = self._tree.nodes.get(key[:i])
            if node is not None:
                T = T @ node.transform
        return T

    @property
    def animation(self) -> Any:
        """The last animation set (None before any)."""
        return self._tree.animation

    @property
    def animation_options(self) -> dict[str, Any]:
        """The ``play`` / ``repetitions`` options of the last animation."""
        return dict(self._tree.animation_options)

    @property
    def commands(self) -> int:
        """Number of commands received."""
        return self._tree.commands

    def __repr__(self) -> str:
        return f"SceneRecorder(path={self.path.lower()!r}, nodes={len(self._tree.nodes)})"
