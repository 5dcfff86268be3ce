"""Command-line interface: the only place that prints, catches and exits.

``main(argv=None) -> int`` so tests call it directly. Every :class:`PsoMissionError`
becomes one line on stderr and its exit code; ``--traceback`` shows the traceback.
"""

from __future__ import annotations

import argparse
import enum
import importlib
import os
import re
import sys
import textwrap
from typing import Sequence

from ..errors import PsoMissionError

__all__ = ["main", "ExitCode"]


class ExitCode(enum.IntEnum):
    OK = 0
    ERROR = 1
    BAD_INPUT = 2
    INFEASIBLE = 3
    VEHICLE = 4
    INTERRUPTED = 130


#: Sub-command modules, each with ``register(subparsers)``; handlers are ``func(args) -> int``.
COMMAND_MODULES = ("plan", "link", "vehicle", "plot", "sweep")


#: A value, not an option: it starts with "-" and a digit, ``inf`` or ``nan``
#: (``-35.36,149.16``, ``-100,50,60``, ``-5``, ``-35.3,149.1,nan``, ``-inf,0,60``). argparse's own test takes only plain
#: negative numbers, so ``--home -35.36,149.16`` would be read as an unknown option; no
#: option of ours starts with a digit, and the option's own parser judges the value.
NEGATIVE_VALUE = re.compile(r"^-(?:\.?\d|inf|nan)", re.IGNORECASE)
#: Where a value may go on after a comma: a number, a sign or a point.
_GOES_ON = re.compile(r"^[-+.]?\d|^[-+]?\.")


def split_value_error(argv: Sequence[str]) -> str | None:
    """The problem and fix when a space around a comma split one option value in two
    (``--home -35.3, 149.1``, ``--user 47.4 ,8.5``), else None.

    >>> split_value_error(["plan", "--home", "-35.3,", "149.1"])
    "--home got '-35.3,' '149.1': a space beside a comma split the value; write -35.3,149.1 without spaces, or quote it"
    >>> split_value_error(["plan", "--home", "-35.3,149.1"]) is None
    True
    """
    tokens = list(argv)
    for k, token in enumerate(tokens[:-1]):
        if not token.startswith("--"):
            continue
        option, eq, value = token.partition("=")
        start = k + 1 if eq else k + 2  # the first token after the value
        if not eq:
            value = tokens[k + 1] if k + 1 < len(tokens) else ""
        pieces = [value]
        for after in tokens[start:]:  # the pieces a space split off: the value went on past a comma
            if not ((pieces[-1].endswith(",") and _GOES_ON.match(after)) or after.startswith(",")):
                break
            pieces.append(after)
        if len(pieces) > 1 and value and not value.startswith("--"):
            return (f"{option} got {' '.join(repr(piece) for piece in pieces)}: a space beside a comma split the "
                    f"value; write {''.join(pieces)} without spaces, or quote it")
    return None


class _HelpFormatter(argparse.HelpFormatter):
    """Descriptions wrap paragraph by paragraph; lines indented by two spaces (examples) stay as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out = []
        for block in text.split("\n"):
            if block.startswith("  ") or not block.strip():
                out.append(indent + block)
            else:
                out.append(textwrap.fill(block, width, initial_indent=indent, subsequent_indent=indent))
        return "\n".join(out)


class _Parser(argparse.ArgumentParser):
    """argparse that reads ``-35.3,149.1`` as a value and reports usage errors in one line (exit 2).

    Every parser and sub-parser of the CLI is one of these, so every coordinate option,
    present and future, takes negative values typed with a space.
    """

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        args = list(sys.argv[1:] if args is None else args)
        problem = split_value_error(args)
        if problem:
            self.error(problem)
        return super().parse_known_args(args, namespace)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(ExitCode.BAD_INPUT, f"pso-mission: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = _Parser(prog="pso-mission", description="Plan, write and fly UAV missions that serve a ground user's downlink.")
    parser.add_argument("--version", action="version", version=f"pso-mission {__version__}")
    parser.add_argument("--traceback", action="store_true", help="show the full traceback on errors (for debugging)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except PsoMissionError as exc:
        if args.traceback:
            raise
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"pso-mission: error: {message}", file=sys.stderr)
        return int(exc.exit_code)
    except KeyboardInterrupt:
        print("pso-mission: interrupted", file=sys.stderr)
        return int(ExitCode.INTERRUPTED)
    except BrokenPipeError:  # `pso-mission ... | head`: the reader left, nothing to report
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - so the interpreter's final flush is quiet
        except OSError:
            pass
        return int(ExitCode.ERROR)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
