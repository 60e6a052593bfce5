"""The results file of a sweep: JSON lines, one row per finished point, appended as it ends.

Line 1 is a header naming the sweep (``{"wmra_sweep": 1, "fingerprint": …, "sweep":
…}``); each further line is one row (:meth:`wmra.sweep.PointRunner.run`): ``key``,
``params``, ``status`` ("ok" or "error"), ``metrics`` or ``error``, ``solver`` (the
path a scenario point ran on), ``wall_s`` and ``worker``. Each row is flushed when
written, so a sweep stopped in any way (Ctrl-C, a killed worker, a crash of the client)
keeps every row written. A last line cut short by
a crash mid-write is dropped when the file is opened again. A re-run of the same sweep
reads the rows and skips their points; a row for a key seen before replaces it (a
retried error).
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

from .errors import SweepError
from .sweep import Sweep

__all__ = ["FORMAT", "ResultsFile", "read_results"]

logger = logging.getLogger(__name__)

#: the header's format number
FORMAT = 1


def _encode(row: dict[str, Any]) -> str:
    return json.dumps(row, allow_nan=True, separators=(",", ":"), default=_default)


def _default(x: Any) -> Any:
    try:
        return x.item()  # numpy scalars
    except AttributeError:
        return repr(x)


def _read_lines(path: Path) -> tuple[list[dict[str, Any]], int]:
    """The decoded lines of a results file and the byte length of its whole lines."""
    data = path.read_bytes()
    docs: list[dict[str, Any]] = []
    good = 0
    pos = 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        if end < 0:
            logger.warning("%s: dropping a last line cut short (%d bytes)", path, len(data) - pos)
            break
        line = data[pos:end]
        try:
            doc = json.loads(line)
        except json.JSONDecodeError:
            # only a torn write can leave a bad line, and only as the last one
            if data[end + 1 :].strip():
                raise SweepError(f"{path}: line {len(docs) + 1} is not JSON") from None
            logger.warning("%s: dropping a last line that is not JSON", path)
            break
        docs.append(doc)
        pos = good = end + 1
    return docs, good


def read_results(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(header, rows) of a results file; the last row of each key wins.

    Raises:
        SweepError: Not a sweep's results file.
    """
    path = Path(path)
    docs, _ = _read_lines(path)
    if not docs or docs[0].get("wmra_sweep") != FORMAT:
        raise SweepError(f"{path} is not a wmra sweep results file (no header line)")
    rows: dict[str, dict[str, Any]] = {}
    for doc in docs[1:]:
        rows[doc["key"]] = doc
    return docs[0], list(rows.values())


class ResultsFile:
    """A sweep's results file, open for appending rows.

    Args:
        path: The file; created with its header at the first row if missing.
        sweep: The sweep it holds.

    Raises:
        SweepError: The file holds another sweep (its header's fingerprint differs), or
            a row of a point whose parameters differ from this sweep's point of that key.
    """

    def __init__(self, path: str | Path, sweep: Sweep) -> None:
        self.path = Path(path)
        self.sweep = sweep
        self.rows: dict[str, dict[str, Any]] = {}
        header = {
            "wmra_sweep": FORMAT,
            "fingerprint": sweep.fingerprint(),
            "label": sweep.label(),
            "sweep": sweep.identity(),
        }
        self._header = header
        self._file: IO[str] | None = None
        if self.path.exists() and self.path.stat().st_size > 0:
            docs, good = _read_lines(self.path)
            self._check(docs, header)
            for doc in docs[1:]:
                self.rows[doc["key"]] = doc
            if good < self.path.stat().st_size:
                os.truncate(self.path, good)  # a torn last line: append after the last whole one
            self._file = self.path.open("a", encoding="utf-8")

    def _check(self, docs: list[dict[str, Any]], header: dict[str, Any]) -> None:
        if not docs or docs[0].get("wmra_sweep") != FORMAT:
            raise SweepError(
                f"{self.path} exists and is not a wmra sweep results file; give another --out"
            )
        if docs[0].get("fingerprint") != header["fingerprint"]:
            raise SweepError(
                f"{self.path} holds another sweep ({docs[0].get('label')}, fingerprint "
                f"{docs[0].get('fingerprint')}; this one is {header['label']}, "
                f"{header['fingerprint']}); give another --out or remove the file"
            )
        params = {p.key: p.params() for p in self.sweep.points}
        for doc in docs[1:]:
            key = doc.get("key")
            if key in params and not _same(doc.get("params"), params[key]):
                raise SweepError(
                    f"{self.path}: point {key!r} was run with {doc.get('params')}, this sweep's "
                    f"is {params[key]}; give another --out or remove the file"
                )

    def _write(self, doc: dict[str, Any]) -> None:
        if self._file is None:  # created with the first row: a sweep that never starts
            self.path.parent.mkdir(parents=True, exist_ok=True)  # leaves no file
            self._file = self.path.open("w", encoding="utf-8")
            self._file.write(_encode(self._header) + "\n")
        self._file.write(_encode(doc) + "\n")
        self._file.flush()

    def done(self, retry_errors: bool = False) -> set[str]:
        """Keys with a row (without the error rows, when they are to be retried)."""
        return {k for k, r in self.rows.items() if not (retry_errors and r["status"] == "error")}

    def append(self, row: dict[str, Any]) -> None:
        """Write a row and flush it."""
        self._write(row)
        self.rows[row["key"]] = row

    def ordered(self) -> list[dict[str, Any]]:
        """The sweep's rows in the order of its points (points without a row left out)."""
        return [self.rows[p.key] for p in self.sweep.points if p.key in self.rows]

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _same(a: Any, b: Any) -> bool:
    """JSON values equal, floats to their round trip (a row's params were JSON)."""
    return bool(_norm(a) == _norm(b))


def _norm(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _norm(v) for k, v in x.items()}
    if isinstance(x, Iterable) and not isinstance(x, str):
        return [_norm(v) for v in x]
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return json.loads(json.dumps(x))
