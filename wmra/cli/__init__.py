"""The ``wmra`` command.

Degrees and the dissertation's conventions only at this edge: arm angles and the platform
heading are given in degrees on the command line; everything printed as JSON is in metres
and radians.

Bad input prints one line ``wmra: error: ...`` on stderr and exits with code 2. Every
numeric option is range-checked by its argparse ``type=`` before any work, and negative
numbers are accepted in the natural form (``--base -1.2,2,-30``, ``--seed -1``).

The parser's building blocks are in :mod:`._options`; each command group has its module:
:mod:`.fk`, :mod:`.run` (``scenarios``, ``run``, ``export``, ``demo``), :mod:`.odometry`,
:mod:`.hw`, :mod:`.sweep` and :mod:`.view`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import WmraError, choices
from ..models import robot_names
from ..scenarios import scenario_names
from ._options import EXIT_USAGE, _attach_negative_values, _Parser
from .fk import add_fk
from .hw import add_hw
from .odometry import add_odometry
from .run import add_demo, add_export, add_run, add_scenarios
from .sweep import add_sweep
from .view import add_view

__all__ = ["main"]


def _build_parser() -> _Parser:
    parser = _Parser(prog="wmra", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"wmra {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    add_fk(sub)
    add_scenarios(sub)
    add_run(sub)
    add_export(sub)
    add_odometry(sub)
    add_hw(sub)
    add_sweep(sub)
    add_view(sub)
    add_demo(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``wmra`` command; returns the exit code."""
    parser = _build_parser()
    args = parser.parse_args(
        _attach_negative_values(parser, sys.argv[1:] if argv is None else argv)
    )
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    if getattr(args, "robot", None) is not None and args.robot not in robot_names():
        parser.error(f"unknown robot {args.robot!r}; valid robots: {choices(robot_names())}")
    if getattr(args, "scenario", None) is not None and args.scenario not in scenario_names():
        parser.error(
            f"unknown scenario {args.scenario!r}; valid choices: {choices(scenario_names())}"
        )
    try:
        return args.func(args)
    except WmraError as exc:
        parser.error(str(exc).splitlines()[0])
    except OSError as exc:
        parser.error(f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc))
    except KeyboardInterrupt:
        # the runner has already saved its partial log (complete: false)
        sys.stderr.write(f"{parser.prog}: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader (e.g. `| head`) went away: stop quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
