"""Minimal CLI entry point for the vehicle commands; the lead's version replaces it."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from pso_mission.errors import PsoMissionError

__all__ = ["main"]


def build_parser() -> argparse.ArgumentParser:
    from pso_mission.cli import vehicle

    parser = argparse.ArgumentParser(prog="pso-mission")
    parser.add_argument("--traceback", action="store_true", help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    vehicle.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except PsoMissionError as exc:
        if args.traceback:
            raise
        print(f"pso-mission: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
        return int(exc.exit_code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
