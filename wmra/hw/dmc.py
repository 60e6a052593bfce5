"""The subset of Galil's DMC language that :class:`~wmra.hw.GalilEmulator` runs.

A real controller stores any downloaded text and reports an error when a thread reaches
a line it cannot execute. The emulator compiles the program when it is downloaded
(``DL``) instead, and rejects the download with the controller's error code for whatever
it cannot run, so a program is never half-emulated. The subset (what the heartbeat
program of :mod:`wmra.hw.heartbeat` needs, and a little more):

- labels ``#NAME`` (a letter, then up to 6 letters or digits) alone on a line;
- comments: lines starting with ``NO``, ``REM`` or ``'``;
- several statements on a line, separated by ``;``;
- assignments ``name=expression`` (a lowercase letter, then up to 7 letters or digits);
- ``IF (condition)`` / ``ELSE`` / ``ENDIF``, ``JP #LABEL`` and ``JP #LABEL,condition``,
  ``WT n`` [ms], ``EN``;
- the axis commands the emulator executes, without output (``ST``, ``JG``, ``BG``, ...).

Expressions are numbers, variables and operands (``TIME``, ``_TM``, ``_XQn``, ``_TPx``,
``_TVx``, ``_TC``), the operators ``+ - * / & |``, the comparisons ``< > = <= >= <>``
(1 when true, 0 when false) and parentheses. As on the controller, operators have no
precedence: an expression is evaluated from left to right, and parentheses group.

Error codes are the controller's ``TC`` codes: 1 unrecognized command, 2 only valid in a
program, 10 undefined label, 59 mismatched parentheses, 60 line too long or too many
lines, 61 duplicate or bad label, 63 IF without ENDIF.
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Protocol

__all__ = [
    "MAX_LINES",
    "Assign",
    "Command",
    "Comment",
    "DmcError",
    "Else",
    "End",
    "EndIf",
    "Expression",
    "If",
    "Jump",
    "Label",
    "Program",
    "Scope",
    "Statement",
    "Wait",
    "parse_expression",
    "parse_program",
]

#: Program lines a download may hold (a DMC-40x0 holds more; the emulator needs few)
MAX_LINES = 2000

_VARIABLE = re.compile(r"^([a-z][A-Za-z0-9]{0,7})=(.*)$")
_LABEL = re.compile(r"^#[A-Za-z][A-Za-z0-9]{0,6}$")
_TOKEN = re.compile(r"\s*(?:(\d+\.?\d*|\.\d+)|([A-Za-z_][A-Za-z0-9_]*)|(<=|>=|<>|[-+*/&|<>=()]))")


class DmcError(Exception):
    """A program or expression the emulator cannot run, with the controller's TC code."""

    def __init__(self, code: int, message: str) -> None:
        self.code = code
        super().__init__(message)


class Scope(Protocol):
    """Where an expression reads its names (variables and operands)."""

    def value(self, name: str) -> float:
        """The value of a variable or operand (raises :class:`DmcError` if undefined)."""


#: A compiled expression: its value in a scope
Expression = Callable[[Scope], float]


def _compare(op: Callable[[float, float], bool]) -> Callable[[float, float], float]:
    return lambda a, b: 1.0 if op(a, b) else 0.0


def _divide(a: float, b: float) -> float:
    if b == 0.0:
        raise DmcError(6, "division by zero")
    return a / b


_BINARY: dict[str, Callable[[float, float], float]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": _divide,
    "&": lambda a, b: float(int(a) & int(b)),
    "|": lambda a, b: float(int(a) | int(b)),
    "<": _compare(operator.lt),
    ">": _compare(operator.gt),
    "=": _compare(operator.eq),
    "<=": _compare(operator.le),
    ">=": _compare(operator.ge),
    "<>": _compare(operator.ne),
}


def _tokens(text: str) -> list[str]:
    out, pos, text = [], 0, text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise DmcError(1, f"cannot read {text[pos:]!r} in {text!r}")
        out.append(m.group(m.lastindex or 0))
        pos = m.end()
    return out


class _Parser:
    def __init__(self, text: str) -> None:
        self.text, self.tokens, self.i = text, _tokens(text), 0

    def peek(self) -> str | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self) -> str:
        token = self.peek()
        if token is None:
            raise DmcError(1, f"expression {self.text!r} ends too early")
        self.i += 1
        return token

    def expression(self) -> Expression:
        value = self.primary()
        while self.peek() in _BINARY:
            op, right = _BINARY[self.take()], self.primary()
            value = _binary(op, value, right)
        return value

    def primary(self) -> Expression:
        token = self.take()
        if token == "(":
            inner = self.expression()
            if self.peek() != ")":
                raise DmcError(59, f"mismatched parentheses in {self.text!r}")
            self.take()
            return inner
        if token in ("-", "+"):
            operand = self.primary()
            return operand if token == "+" else (lambda s: -operand(s))
        if token[0].isdigit() or token[0] == ".":
            number = float(token)
            return lambda s: number
        if token[0].isalpha() or token[0] == "_":
            return lambda s: s.value(token)
        if token == ")":
            raise DmcError(59, f"mismatched parentheses in {self.text!r}")
        raise DmcError(1, f"unexpected {token!r} in {self.text!r}")


def _binary(op: Callable[[float, float], float], left: Expression, right: Expression) -> Expression:
    return lambda s: op(left(s), right(s))


def parse_expression(text: str) -> Expression:
    """Compile an expression (evaluated left to right, parentheses group).

    Raises:
        DmcError: Code 59 for mismatched parentheses, 1 for anything else unreadable.
    """
    parser = _Parser(text)
    if parser.peek() is None:
        raise DmcError(1, "empty expression")
    value = parser.expression()
    rest = parser.peek()
    if rest is not None:
        raise DmcError(59 if rest == ")" else 1, f"unexpected {rest!r} in {text!r}")
    return value


# -- statements ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Label:
    """``#NAME``: a jump target (does nothing when executed)."""

    name: str


@dataclass(frozen=True)
class Comment:
    """``NO ...``, ``REM ...`` or ``'...``."""

    text: str


@dataclass(frozen=True)
class Assign:
    """``name=expression``."""

    name: str
    value: Expression


@dataclass(frozen=True)
class Wait:
    """``WT n``: the thread waits n [ms]."""

    ms: Expression


@dataclass
class If:
    """``IF (condition)``; when false, execution goes on after its ELSE or ENDIF."""

    condition: Expression
    skip_to: tuple[int, int] = (0, 0)  # (line, statement) after the matching ELSE/ENDIF


@dataclass
class Else:
    """``ELSE``: reached at the end of the IF branch, it goes on after the ENDIF."""

    skip_to: tuple[int, int] = (0, 0)


@dataclass(frozen=True)
class EndIf:
    """``ENDIF``."""


@dataclass(frozen=True)
class Jump:
    """``JP #LABEL[,condition]``."""

    label: str
    condition: Expression | None = None


@dataclass(frozen=True)
class End:
    """``EN``: the thread ends."""


@dataclass(frozen=True)
class Command:
    """An axis command the emulator executes (``ST``, ``JG A=5``, ...), no output."""

    name: str
    argument: str


Statement = Label | Comment | Assign | Wait | If | Else | EndIf | Jump | End | Command


@dataclass
class Program:
    """A compiled download: its statements line by line, and where each label is."""

    text: str
    lines: list[tuple[Statement, ...]]
    labels: dict[str, int] = field(default_factory=dict)


def _statement(part: str, commands: Iterable[str]) -> Statement:
    if part.startswith("#"):
        raise DmcError(1, f"a label must stand alone on its line: {part!r}")
    if part == "ELSE":
        return Else()
    if part == "ENDIF":
        return EndIf()
    if part == "EN":
        return End()
    if part.startswith("IF"):
        return If(parse_expression(part[2:]))
    if part.startswith("JP"):
        target, _, condition = part[2:].strip().partition(",")
        target = target.strip()
        if not _LABEL.match(target):
            raise DmcError(61, f"bad label {target!r} in {part!r}")
        return Jump(target, parse_expression(condition) if condition.strip() else None)
    if part.startswith("WT"):
        if "," in part:
            raise DmcError(1, f"the emulator runs WT n [ms] only, not {part!r}")
        return Wait(parse_expression(part[2:]))
    m = _VARIABLE.match(part.replace(" ", ""))
    if m:
        return Assign(m.group(1), parse_expression(m.group(2)))
    if part[:2] in commands:
        return Command(part[:2], part[2:].strip())
    raise DmcError(1, f"the emulator cannot run {part!r} in a program")


def _is_comment(line: str) -> bool:
    return line.startswith(("NO", "REM", "'"))


def parse_program(
    text: str, commands: Iterable[str], line_limit: int = 80, max_lines: int = MAX_LINES
) -> Program:
    """Compile a download (lines separated by CR or LF).

    Args:
        text: The program text.
        commands: The axis commands that may appear in it (two letters each).
        line_limit: Longest line [characters].
        max_lines: Most lines.

    Raises:
        DmcError: With the controller's TC code (see the module docstring).
    """
    raw = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if raw and raw[-1] == "":
        raw.pop()
    if len(raw) > max_lines:
        raise DmcError(60, f"{len(raw)} lines, more than the {max_lines} a download may hold")
    commands = frozenset(commands)
    program = Program(text, [])
    for number, line in enumerate(raw):
        if len(line) > line_limit:
            raise DmcError(60, f"line {number} has {len(line)} characters (at most {line_limit})")
        stripped = line.strip()
        if not stripped:
            program.lines.append(())
        elif stripped.startswith("#"):
            if not _LABEL.match(stripped):
                raise DmcError(61, f"bad label {stripped!r} on line {number}")
            if stripped in program.labels:
                raise DmcError(61, f"duplicate label {stripped!r} on line {number}")
            program.labels[stripped] = number
            program.lines.append((Label(stripped),))
        elif _is_comment(stripped):
            if ";" in stripped:
                raise DmcError(1, f"the emulator runs no statement after a comment: {line!r}")
            program.lines.append((Comment(stripped),))
        else:
            parts = [p.strip() for p in stripped.split(";")]
            if any(not p for p in parts):
                raise DmcError(1, f"empty statement on line {number}: {line!r}")
            program.lines.append(tuple(_statement(p, commands) for p in parts))
    _match_ifs(program)
    return program


def _match_ifs(program: Program) -> None:
    """Point every IF and ELSE at the statement after its ELSE or ENDIF."""
    stack: list[tuple[If, Else | None]] = []
    for n, line in enumerate(program.lines):
        for i, s in enumerate(line):
            after = (n, i + 1)
            if isinstance(s, If):
                stack.append((s, None))
            elif isinstance(s, Else):
                if not stack or stack[-1][1] is not None:
                    raise DmcError(63, f"ELSE without IF on line {n}")
                stack[-1][0].skip_to = after
                stack[-1] = (stack[-1][0], s)
            elif isinstance(s, EndIf):
                if not stack:
                    raise DmcError(63, f"ENDIF without IF on line {n}")
                opened, otherwise = stack.pop()
                if otherwise is None:
                    opened.skip_to = after
                else:
                    otherwise.skip_to = after
    if stack:
        raise DmcError(63, "IF statement without ENDIF")
