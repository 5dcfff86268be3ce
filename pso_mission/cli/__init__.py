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


#: A value that starts with "-" but is a number or a comma list of numbers
#: (``-35.36,149.16``, ``-100,50,60``, ``-5``): argparse's own test takes only plain
#: negative numbers, so ``--home -35.36,149.16`` would be read as an unknown option.
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
NEGATIVE_VALUE = re.compile(rf"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?:\s*,\s*{_NUMBER})*\s*$")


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
