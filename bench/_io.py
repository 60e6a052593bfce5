"""Shared output of the benchmark scripts."""

from __future__ import annotations

import json
import sys
from typing import Any


def write_json(target: str | None, doc: Any) -> None:
    """Write ``doc`` as JSON to a file, or to stdout for '-'; nothing for None."""
    if not target:
        return
    text = json.dumps(doc, indent=2) + "\n"
    if target == "-":
        sys.stdout.write(text)
    else:
        with open(target, "w", encoding="utf-8") as fh:
            fh.write(text)
