"""``wmra view``: serve a run in the meshcat viewer on localhost.

The viewer needs the ``viz`` extra (meshcat), imported only when the command runs; it can
also write a self-contained page and a screenshot taken in headless Chromium.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import WmraError
from ..scenarios import get_scenario, run, scenario_names
from ._common import _check_png, _setup_logging
from ._options import _Parser, _positive

__all__ = ["add_view"]


def _pixels(text: str) -> tuple[int, int]:
    """An argparse ``type=``: ``WxH`` in pixels, each in [16, 8192] (headless Chromium)."""
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit() or not (16 <= int(w) <= 8192 >= int(h) >= 16):
        raise argparse.ArgumentTypeError(
            f"must be WxH with W and H in [16, 8192] [px], got {text!r}"
        )
    return int(w), int(h)


def _viewer_module():
    try:
        from ..viz import viewer
    except WmraError as exc:  # meshcat missing: ViewerError names the extra
        raise WmraError(str(exc)) from None
    return viewer


def _serve(duration: float | None) -> None:
    """Keep the viewer's server up for ``duration`` seconds (None: until Ctrl-C)."""
    sys.stdout.write(
        "serving; Ctrl-C to stop\n" if duration is None else f"serving for {duration:g} s\n"
    )
    sys.stdout.flush()
    end = math.inf if duration is None else time.monotonic() + duration

    def _stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    # SIGTERM ends the command like Ctrl-C, so that the meshcat server it started (a
    # subprocess in its own session) is shut down by meshcat's exit handler
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        while time.monotonic() < end:
            time.sleep(min(0.2, max(end - time.monotonic(), 0.0)))
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)


def _cmd_view(args: argparse.Namespace) -> int:
    from ..scenarios import RunLog

    if (args.scenario is None) == (args.log is None):
        raise WmraError("give a SCENARIO or --log FILE (exactly one)")
    _check_png(args.screenshot, "--screenshot")
    if args.html is not None and Path(args.html).suffix.lower() != ".html":
        raise WmraError(f"--html {args.html!r}: the page is written as HTML; use a .html name")
    _setup_logging(args.quiet)
    viewer_mod = _viewer_module()
    if args.log is not None:
        log = RunLog.load(args.log)
    else:
        sc = get_scenario(args.scenario).with_variant(args.variant)
        log = run(sc, progress=not args.quiet).log
    viewer = viewer_mod.Viewer.for_log(
        log, animate=not args.no_animation, fps=args.fps, play=args.play
    )
    sys.stdout.write(f"meshcat viewer: {viewer.url()}\n")
    if args.html is not None:
        Path(args.html).write_text(viewer.scene.static_html(), encoding="utf-8")
        sys.stdout.write(f"static page written to {args.html}\n")
    if args.screenshot is not None:
        viewer.screenshot(args.screenshot, *args.size)
        sys.stdout.write(f"screenshot written to {args.screenshot}\n")
        if args.duration is None:
            return 0
    _serve(args.duration)
    return 0


def add_view(sub: argparse._SubParsersAction[_Parser]) -> None:
    """Add the ``view`` command to the top-level parser's commands."""
    view = sub.add_parser("view", help="serve a run in the meshcat viewer (localhost)")
    view.add_argument(
        "scenario", metavar="SCENARIO", nargs="?", help=f"one of {', '.join(scenario_names())}"
    )
    view.add_argument("--variant", metavar="V", help="variant name (default: the scenario's)")
    view.add_argument("--log", metavar="FILE", help="view a run log (.npz or .csv) instead")
    fps = _positive("1/s")
    view.add_argument("--fps", type=fps, default=25.0, help=f"animation frame rate, {fps.range}")
    view.add_argument("--play", action="store_true", help="start the animation at once")
    view.add_argument("--no-animation", action="store_true", help="paths and frames only")
    view.add_argument("--html", metavar="FILE", help="also write a self-contained page")
    view.add_argument(
        "--screenshot",
        metavar="FILE",
        help="render the page in headless Chromium to a PNG and exit (unless --duration)",
    )
    view.add_argument(
        "--size", type=_pixels, default=(800, 600), metavar="WxH", help="screenshot size [px]"
    )
    view.add_argument(
        "--duration",
        type=_positive("s"),
        metavar="S",
        help="serve for S > 0 seconds (default: until Ctrl-C)",
    )
    view.add_argument("--quiet", action="store_true", help="no progress bar")
    view.set_defaults(func=_cmd_view)
