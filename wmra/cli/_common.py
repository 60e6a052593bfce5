"""What the ``wmra`` commands share: logging, output-name checks and JSON output."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Any

from ..errors import WmraError

__all__ = [
    "_bags",
    "_check_bag",
    "_check_png",
    "_setup_logging",
    "_variant_path",
    "_write_json",
]


def _write_json(target: str | None, doc: Any) -> None:
    """Write a JSON document to a file, or to stdout for '-'; nothing for None."""
    if target is None:
        return
    text = json.dumps(doc, indent=2) + "\n"
    if target == "-":
        sys.stdout.write(text)
    else:
        Path(target).write_text(text, encoding="utf-8")


def _check_png(path: str | None, option: str = "--plot") -> None:
    if path is not None and Path(path).suffix.lower() != ".png":
        raise WmraError(f"{option} {path!r}: the image is written as PNG; use a .png name")


def _variant_path(path: str | None, variant: str, many: bool) -> str | None:
    if path is None or not many:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{variant}{p.suffix}"))


def _setup_logging(quiet: bool) -> None:
    logging.basicConfig(
        level=logging.WARNING if quiet else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )


def _bags() -> Any:
    """``wmra.bags``, or the one-line message naming the ``bags`` extra."""
    try:
        from .. import bags
    except ImportError as exc:  # rosbags (or one of its dependencies) missing
        raise WmraError(
            f"writing and reading bags needs the 'bags' extra ({exc.name or exc} is "
            "missing): pip install 'wmra[bags]'"
        ) from None
    return bags


def _check_bag(path: str | None, option: str = "--bag") -> None:
    """Before any work: the bag extra is installed and the name is a writable .mcap."""
    if path is not None:
        _bags().check_bag_path(path, option)
