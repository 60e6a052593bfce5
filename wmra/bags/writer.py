"""Writing a ROS 2 bag as one MCAP file, atomically.

``rosbags`` writes a rosbag2 bag (a directory with ``metadata.yaml`` and its storage
file). :class:`BagWriter` writes it in a temporary directory beside the target and, on
success, moves the MCAP storage file to the target name: a single ``.mcap`` that Foxglove
opens as it is and ``ros2 bag play`` / ``ros2 bag info`` read directly (the file carries
its rosbag2 metadata and the topics' QoS profiles). On an error nothing is left behind.

The file holds no wall-clock time: its header names the writer (``rosbags-<version>``),
every stamp is the caller's. Chunks are zstd-compressed (rosbag2's storage compression);
the same messages give a byte-identical file.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from .errors import BagError
from .messages import TYPESTORE, nanoseconds

__all__ = ["BAG_SUFFIX", "BagWriter", "check_bag_path"]

logger = logging.getLogger(__name__)

BAG_SUFFIX = ".mcap"

_NEVER = QosTime(sec=0, nsec=0)


def _qos(latched: bool) -> list[Qos]:
    """Reliable; latched topics (transient local, keep last 1) as /tf_static is published."""
    return [
        Qos(
            history=QosHistory.KEEP_LAST,
            depth=1 if latched else 10,
            reliability=QosReliability.RELIABLE,
            durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
            deadline=_NEVER,
            lifespan=_NEVER,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=_NEVER,
            avoid_ros_namespace_conventions=False,
        )
    ]


def check_bag_path(path: str | Path, option: str = "bag") -> Path:
    """The target of a bag to write: an ``.mcap`` name in an existing directory.

    Raises:
        BagError: Another suffix, or the directory does not exist.
    """
    path = Path(path)
    if path.suffix.lower() != BAG_SUFFIX:
        raise BagError(
            f"{option} {str(path)!r}: a bag is written as one MCAP file; valid choices: "
            f"a name ending in {BAG_SUFFIX!r}"
        )
    if not path.parent.resolve().is_dir():
        raise BagError(f"{option} {str(path)!r}: the directory {str(path.parent)!r} does not exist")
    return path


class BagWriter:
    """A bag being written: topics, then messages; a context manager.

    Args:
        path: Target ``.mcap`` file (replaced if it exists, only on success).

    Use::

        with BagWriter("run.mcap") as bag:
            bag.topic("/odom", "nav_msgs/msg/Odometry")
            bag.write("/odom", t, msg)
    """

    def __init__(self, path: str | Path) -> None:
        self.path = check_bag_path(path)
        self._tmp: Path | None = None
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self.messages = 0

    def __enter__(self) -> BagWriter:
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        self._writer = Writer(self._tmp / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        return self

    def topic(self, name: str, msgtype: str, *, latched: bool = False) -> None:
        """Declare a topic of a ROS 2 message type (e.g. ``nav_msgs/msg/Odometry``)."""
        if self._writer is None:
            raise BagError("the bag is not open (use BagWriter as a context manager)")
        if name in self._connections:
            raise BagError(f"topic {name!r} declared twice")
        self._connections[name] = self._writer.add_connection(
            name, msgtype, typestore=TYPESTORE, offered_qos_profiles=_qos(latched)
        )
        self._types[name] = msgtype

    def write(self, name: str, t: float, msg: Any) -> None:
        """Write a message on a declared topic, logged at time t [s]."""
        if self._writer is None:
            raise BagError("the bag is not open (use BagWriter as a context manager)")
        try:
            conn = self._connections[name]
        except KeyError:
            raise BagError(
                f"topic {name!r} was not declared; declared: {sorted(self._connections)}"
            ) from None
        data = TYPESTORE.serialize_cdr(msg, self._types[name])
        self._writer.write(conn, nanoseconds(t), data)
        self.messages += 1

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._tmp is not None and self._writer is not None
        try:
            if kind is None:
                self._writer.close()
                os.replace(self._tmp / "bag" / "bag.mcap", self.path)
                logger.info(
                    "bag written to %s (%d messages, %d topics)",
                    self.path,
                    self.messages,
                    len(self._connections),
                )
            else:
                self._writer.abort()
        finally:
            self._writer = None
            shutil.rmtree(self._tmp, ignore_errors=True)
