"""Run logs: fixed fields per waypoint, saved as .npz (or .csv), readable after a crash.

A :class:`LogWriter` appends one row per waypoint. A ``.csv`` log is written and flushed
line by line; an ``.npz`` log is rewritten atomically (temporary file, then rename)
every ``checkpoint_every`` rows (in a background thread, so a real-time loop does not
stall) and when the run ends, normally or by an exception, so an interrupted run leaves
a loadable file whose metadata says ``"complete": false``.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidValueError, WmraError, choices

__all__ = ["LOG_FORMATS", "LogError", "LogWriter", "RunLog"]

logger = logging.getLogger(__name__)

LOG_FORMATS = (".npz", ".csv")


class LogError(WmraError):
    """A run log cannot be written or read."""


def _format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in LOG_FORMATS:
        raise InvalidValueError(
            f"log file {str(path)!r}: unknown format {suffix or '(none)'!r}; valid choices: "
            f"{choices(LOG_FORMATS)}"
        )
    return suffix


def _columns(name: str, shape: tuple[int, ...]) -> list[str]:
    if not shape:
        return [name]
    idx = np.indices(shape).reshape(len(shape), -1).T
    return [name + "_" + "_".join(str(i) for i in ix) for ix in idx]


class RunLog:
    """The logged arrays of one run (one row per waypoint) and its metadata.

    Args:
        arrays: Field name → array whose first axis is the row.
        meta: JSON-friendly metadata (scenario, variant, robot, units, ...).
    """

    def __init__(self, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
        self.arrays = {k: np.asarray(v) for k, v in arrays.items()}
        self.meta = dict(meta)
        lengths = {len(v) for v in self.arrays.values()}
        if len(lengths) > 1:
            raise LogError(f"log fields have different row counts: {sorted(lengths)}")

    @property
    def rows(self) -> int:
        """Number of rows."""
        return len(next(iter(self.arrays.values()))) if self.arrays else 0

    @property
    def complete(self) -> bool:
        """Whether the run finished."""
        return bool(self.meta.get("complete", False))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise LogError(
                f"log has no field {name!r}; valid choices: {choices(self.arrays)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.arrays

    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` (atomically) or ``.csv``."""
        path = Path(path)
        if _format(path) == ".npz":
            tmp = path.with_name(path.name + ".tmp.npz")
            np.savez_compressed(tmp, __meta__=np.array(json.dumps(self.meta)), **self.arrays)
            os.replace(tmp, path)
        else:
            with path.open("w", encoding="utf-8") as fh:
                _write_csv_header(fh, self.meta, {k: v.shape[1:] for k, v in self.arrays.items()})
                for i in range(self.rows):
                    _write_csv_row(fh, {k: v[i] for k, v in self.arrays.items()})
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """Read a log written by :meth:`save` or :class:`LogWriter`."""
        path = Path(path)
        fmt = _format(path)
        if not path.is_file():
            raise LogError(f"log file {str(path)!r} does not exist")
        try:
            if fmt == ".npz":
                with np.load(path, allow_pickle=False) as data:
                    meta = json.loads(str(data["__meta__"]))
                    arrays = {k: data[k] for k in data.files if k != "__meta__"}
                return cls(arrays, meta)
            return _read_csv(path)
        except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
            raise LogError(f"log file {str(path)!r} is not a wmra run log: {exc}") from exc


def _write_csv_header(
    fh: Any, meta: Mapping[str, Any], shapes: Mapping[str, tuple[int, ...]]
) -> None:
    head = dict(meta)
    head["fields"] = {k: list(s) for k, s in shapes.items()}
    fh.write("# " + json.dumps(head) + "\n")
    fh.write(",".join(c for k, s in shapes.items() for c in _columns(k, tuple(s))) + "\n")
    fh.flush()


def _write_csv_row(fh: Any, row: Mapping[str, np.ndarray]) -> None:
    fh.write(",".join(repr(float(v)) for k in row for v in np.ravel(row[k])) + "\n")
    fh.flush()


def _read_csv(path: Path) -> RunLog:
    with path.open(encoding="utf-8") as fh:
        first = fh.readline()
        if not first.startswith("# "):
            raise ValueError("missing metadata line")
        meta = json.loads(first[2:])
        fields = meta.pop("fields")
        fh.readline()
        lines = [ln for ln in fh.read().splitlines() if ln.strip()]
    width = sum(int(np.prod(s)) if s else 1 for s in fields.values())
    rows = [ln.split(",") for ln in lines]
    rows = [r for r in rows if len(r) == width]  # a torn last line is dropped
    table = np.array(rows, dtype=float).reshape(len(rows), width)
    arrays, col = {}, 0
    for name, shape in fields.items():
        size = int(np.prod(shape)) if shape else 1
        arrays[name] = table[:, col : col + size].reshape((len(rows), *shape))
        col += size
    return RunLog(arrays, meta)


class LogWriter:
    """Append rows of fixed fields; keep the file on disk loadable at all times.

    Args:
        path: ``.npz`` or ``.csv`` file, or None (memory only).
        fields: Field name → shape of one row (``()`` for a scalar).
        capacity: Expected rows (grows if exceeded).
        meta: Metadata stored with the log.
        checkpoint_every: Rows between rewrites of an ``.npz`` file.
    """

    def __init__(
        self,
        path: str | Path | None,
        fields: Mapping[str, tuple[int, ...]],
        capacity: int,
        meta: Mapping[str, Any],
        checkpoint_every: int = 250,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.format = None if self.path is None else _format(self.path)
        self.fields = {k: tuple(s) for k, s in fields.items()}
        self.meta = dict(meta)
        self.meta["complete"] = False
        self._buf = {k: np.zeros((max(1, capacity), *s)) for k, s in self.fields.items()}
        self.rows = 0
        self.checkpoint_every = max(1, int(checkpoint_every))
        self._fh = None
        self._saver: threading.Thread | None = None
        if self.path is not None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                if self.format == ".csv":
                    self._fh = self.path.open("w", encoding="utf-8")
                    _write_csv_header(self._fh, self.meta, self.fields)
            except OSError as exc:
                raise LogError(f"cannot write log file {str(self.path)!r}: {exc}") from exc

    def append(self, row: Mapping[str, Any]) -> None:
        """Add one row (every field must be present)."""
        missing = set(self.fields) - set(row)
        if missing:
            raise LogError(f"log row misses fields {sorted(missing)}")
        if self.rows == len(next(iter(self._buf.values()))):
            self._buf = {k: np.concatenate([v, np.zeros_like(v)]) for k, v in self._buf.items()}
        for k in self.fields:
            self._buf[k][self.rows] = row[k]
        self.rows += 1
        if self._fh is not None:
            _write_csv_row(self._fh, {k: self._buf[k][self.rows - 1] for k in self.fields})
        elif self.format == ".npz" and self.rows % self.checkpoint_every == 0:
            self._checkpoint()

    def extend(self, rows: Mapping[str, np.ndarray]) -> None:
        """Add several rows at once: each field an array of (rows, *shape)."""
        missing = set(self.fields) - set(rows)
        if missing:
            raise LogError(f"log rows miss fields {sorted(missing)}")
        count = len(rows[next(iter(self.fields))])
        if count == 0:
            return
        size = len(next(iter(self._buf.values())))
        if self.rows + count > size:
            grow = max(size, self.rows + count - size)
            self._buf = {
                k: np.concatenate([v, np.zeros((grow, *v.shape[1:]))]) for k, v in self._buf.items()
            }
        a = self.rows
        for k in self.fields:
            self._buf[k][a : a + count] = rows[k]
        self.rows += count
        if self._fh is not None:
            for i in range(a, self.rows):
                _write_csv_row(self._fh, {k: self._buf[k][i] for k in self.fields})
        elif (
            self.format == ".npz"
            and self.rows // self.checkpoint_every > a // self.checkpoint_every
        ):
            self._checkpoint()

    def _checkpoint(self) -> None:
        """Write a snapshot in a background thread.

        Compressing takes tens of milliseconds, which a real-time loop cannot spend; a
        checkpoint still running is not doubled.
        """
        if self._saver is not None and self._saver.is_alive():
            return
        snap = self.snapshot()
        self._saver = threading.Thread(target=snap.save, args=(self.path,), daemon=True)
        self._saver.start()

    def snapshot(self) -> RunLog:
        """The rows so far as a :class:`RunLog` (copies)."""
        return RunLog({k: v[: self.rows].copy() for k, v in self._buf.items()}, self.meta)

    def close(self, complete: bool, error: str | None = None, **meta: Any) -> RunLog:
        """Finish the log; write it out (partial if ``complete`` is False)."""
        self.meta.update(meta)
        self.meta["complete"] = bool(complete)
        if error is not None:
            self.meta["error"] = error
        if self._saver is not None:
            self._saver.join()  # the final write must come last
        log = self.snapshot()
        if self._fh is not None:
            self._fh.close()
            self._fh = None
            # rewrite so the metadata line records completion
            log.save(self.path)
        elif self.path is not None:
            log.save(self.path)
        if self.path is not None:
            logger.info("log written to %s (%d rows, complete=%s)", self.path, self.rows, complete)
        return log
