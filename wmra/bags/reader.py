"""Reading ROS 2 bags: a single ``.mcap`` or ``.db3`` file or a rosbag2 directory
(``metadata.yaml`` with MCAP or sqlite3 storage), through ``rosbags``.

Messages are decoded with the definitions the bag carries (or ROS 2 Humble's when it
carries none). Every failure of the underlying reader (not a bag, truncated, a corrupt
chunk) is a :class:`~wmra.bags.errors.BagError` naming the file.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.highlevel import AnyReader

from .errors import BagError, BagTopicError
from .messages import TYPESTORE

__all__ = ["BagReader"]

logger = logging.getLogger(__name__)


class BagReader:
    """An open bag; a context manager.

    Args:
        path: The bag: a ``.mcap`` or ``.db3`` file, or a rosbag2 directory.

    Raises:
        BagError: Missing, or not a readable bag.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"bag {str(self.path)!r} does not exist")
        try:
            self._reader = AnyReader([self.path], default_typestore=TYPESTORE)
            self._reader.open()
        except Exception as exc:  # rosbags raises many kinds on a bad file
            raise BagError(self._broken(exc)) from None
        self.topics: dict[str, str] = {}
        self._connections: dict[str, list[Any]] = {}
        for conn in self._reader.connections:
            self.topics.setdefault(conn.topic, conn.msgtype)
            self._connections.setdefault(conn.topic, []).append(conn)

    def _broken(self, exc: BaseException) -> str:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return f"bag {str(self.path)!r} cannot be read (truncated or not a ROS 2 bag?): {text}"

    def require(self, topic: str, types: Iterable[str], option: str) -> str:
        """The type of a topic the caller needs, checked.

        Args:
            topic: Topic name.
            types: Message types accepted (e.g. ``sensor_msgs/msg/Image``).
            option: The command-line option that names the topic, for the message.

        Raises:
            BagTopicError: The topic is missing or of another type.
        """
        types = tuple(types)
        if topic not in self.topics:
            listed = ", ".join(f"{t} ({m})" for t, m in sorted(self.topics.items()))
            raise BagTopicError(
                f"bag {self.path.name!r} has no topic {topic!r} (choose another with {option}); "
                f"its topics: {listed or 'none'}"
            )
        if self.topics[topic] not in types:
            raise BagTopicError(
                f"topic {topic!r} in {self.path.name!r} carries {self.topics[topic]}, not "
                + " or ".join(types)
            )
        return self.topics[topic]

    def messages(self, topics: Iterable[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time [ns], decoded message) of the topics, in log-time order.

        Raises:
            BagError: The file is corrupt or truncated where the messages are.
        """
        conns = [c for t in topics for c in self._connections.get(t, [])]
        if not conns:
            return
        try:
            for conn, stamp, raw in self._reader.messages(connections=conns):
                yield conn.topic, int(stamp), self._reader.deserialize(raw, conn.msgtype)
        except BagError:
            raise
        except Exception as exc:
            raise BagError(self._broken(exc)) from None

    def log_times(self, topic: str) -> list[int]:
        """The log times [ns] of a topic's messages (not decoded)."""
        conns = self._connections.get(topic, [])
        try:
            return (
                [int(ts) for _, ts, _ in self._reader.messages(connections=conns)] if conns else []
            )
        except Exception as exc:
            raise BagError(self._broken(exc)) from None

    def close(self) -> None:
        """Close the file."""
        self._reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
