"""The building blocks of the ``wmra`` command's parser.

:class:`_Parser` prints bad input as one line ``wmra: error: ...`` on stderr and exits with
code 2; :func:`_attach_negative_values` lets options take negative numbers in the natural
form (``--base -1.2,2,-30``); :class:`_Number` and its shorthands are the argparse
``type=`` range checks of the numeric options.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

__all__ = [
    "EXIT_USAGE",
    "_Number",
    "_Parser",
    "_attach_negative_values",
    "_integer",
    "_port",
    "_positive",
    "_print_help",
    "_real",
]

EXIT_USAGE = 2


#: a value that argparse would take for an option: a negative number or a list starting with one
_NEGATIVE_VALUE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit code 2.

    It also remembers, from the actions that the public ``add_argument`` and
    ``add_subparsers`` calls return, its options, which of them take one value, and its
    commands (for :func:`_attach_negative_values`).

    Attributes:
        option_names: Every option string (``--rate``, ``-h``, ...).
        value_options: The options that take one value, with their actions.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.option_names: set[str] = set()
        self.value_options: dict[str, argparse.Action] = {}
        self._commands: argparse.Action | None = None
        super().__init__(*args, **kwargs)  # adds --help through add_argument

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        action = super().add_argument(*args, **kwargs)
        self._remember(action)
        return action

    def add_argument_group(self, *args: Any, **kwargs: Any) -> Any:
        return self._recording(super().add_argument_group(*args, **kwargs))

    def add_mutually_exclusive_group(self, **kwargs: Any) -> Any:
        return self._recording(super().add_mutually_exclusive_group(**kwargs))

    def add_subparsers(self, **kwargs: Any) -> Any:
        self._commands = super().add_subparsers(**kwargs)
        return self._commands

    @property
    def commands(self) -> dict[str, _Parser]:
        """The parsers of this parser's commands, by name."""
        found = {} if self._commands is None else dict(self._commands.choices or {})
        return {name: p for name, p in found.items() if isinstance(p, _Parser)}

    def value_option(self, token: str) -> bool:
        """Whether ``token`` names an option that takes one value (or abbreviates one)."""
        if token in self.option_names:
            return token in self.value_options
        if not (self.allow_abbrev and token.startswith("--")):
            return False
        matches = [o for o in self.option_names if o.startswith(token)]
        return len(matches) == 1 and matches[0] in self.value_options

    def _remember(self, action: argparse.Action) -> None:
        self.option_names.update(action.option_strings)
        if action.nargs in (None, 1, "?"):
            self.value_options.update(dict.fromkeys(action.option_strings, action))

    def _recording(self, group: Any) -> Any:
        add = group.add_argument

        def add_argument(*args: Any, **kwargs: Any) -> argparse.Action:
            action = add(*args, **kwargs)
            self._remember(action)
            return action

        group.add_argument = add_argument
        return group


def _attach_negative_values(parser: _Parser, argv: Sequence[str]) -> list[str]:
    """Rewrite ``--opt -1.2,2`` as ``--opt=-1.2,2`` where ``--opt`` takes one value.

    argparse reads a value that starts with '-' as an option (``--base -1.2,2,-30``:
    "expected one argument") unless it is a plain negative number, and what counts as
    one differs between Python versions. The (sub)parser is followed through the command
    names, so each word is looked up among the options of the command it belongs to.
    """
    out: list[str] = []
    current = parser
    words = list(argv)
    i = 0
    while i < len(words):
        word = words[i]
        if word == "--":  # the rest is positional
            out.extend(words[i:])
            break
        if current.value_option(word) and i + 1 < len(words):
            value = words[i + 1]
            if _NEGATIVE_VALUE.match(value):
                out.append(f"{word}={value}" if word.startswith("--") else word + value)
            else:
                out.extend((word, value))  # a value, even if it is a command's name
            i += 2
            continue
        if not word.startswith("-"):
            current = current.commands.get(word, current)
        out.append(word)
        i += 1
    return out


@dataclass(frozen=True)
class _Number:
    """An argparse ``type=``: a finite number (or an integer) in a range.

    Out of range, not a number, NaN or infinite, it raises the one-line message
    ``must be a finite number in (0, 350], got '-3'`` (argparse prefixes the option).

    Args:
        lo: Lower bound (None: none).
        hi: Upper bound (None: none).
        lo_open: The lower bound itself is out of range.
        hi_open: The upper bound itself is out of range.
        unit: Unit, shown after the range.
        integer: Integers only.
        note: Shown after the range, e.g. ``0: any free port``.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    integer: bool = False
    note: str = ""

    @property
    def range(self) -> str:
        """The valid range as text: ``in [2, 30] [Hz]``, ``> 0 [s]``."""
        if self.lo is not None and self.hi is not None:
            text = (
                f"in {'(' if self.lo_open else '['}{self.lo:g}, "
                f"{self.hi:g}{')' if self.hi_open else ']'}"
            )
        elif self.lo is not None:
            text = f"{'>' if self.lo_open else '>='} {self.lo:g}"
        elif self.hi is not None:
            text = f"{'<' if self.hi_open else '<='} {self.hi:g}"
        else:
            text = ""
        unit = f" [{self.unit}]" if self.unit else ""
        note = f" ({self.note})" if self.note else ""
        return f"{text}{unit}{note}".strip()

    def contains(self, value: float) -> bool:
        """Whether a (finite) value is in the range."""
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        return self.hi is None or not (value >= self.hi if self.hi_open else value > self.hi)

    def __call__(self, text: str) -> float | int:
        what = "an integer" if self.integer else "a finite number"
        try:
            value: float | int = int(text) if self.integer else float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and self.contains(value)):
            raise argparse.ArgumentTypeError(f"must be {what} {self.range}, got {text!r}")
        return value


def _real(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> _Number:
    """A finite float in [lo, hi] (``lo_open`` / ``hi_open``: without that end)."""
    return _Number(lo, hi, lo_open, hi_open, unit)


def _positive(unit: str = "") -> _Number:
    """A finite float > 0."""
    return _Number(0.0, lo_open=True, unit=unit)


def _integer(lo: int | None = None, hi: int | None = None, *, note: str = "") -> _Number:
    """An integer in [lo, hi]."""
    return _Number(lo, hi, integer=True, note=note)


def _port(any_port: bool = False) -> _Number:
    """A TCP port: 1-65535, or 0-65535 where 0 asks the system for any free port."""
    return _integer(0 if any_port else 1, 65535, note="0: any free port" if any_port else "")


def _print_help(parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
    """The ``func`` of a command group given without its command: print the help, exit 2."""

    def print_help(args: argparse.Namespace) -> int:
        parser.print_help()
        return EXIT_USAGE

    return print_help
