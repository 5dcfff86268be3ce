"""Argument parsing and output helpers shared by the sub-commands.

- Coordinates: every ``LAT,LON[,ALT]`` and ``X,Y,Z`` value may start with ``-``
  (``--home -35.36,149.16``); :class:`Parser` in ``cli/__init__`` makes argparse read
  such a value as a value, not as an option.
- Vehicle link: :func:`add_connection_arguments` gives every vehicle command the same
  ``--connect``, ``--baud`` and ``--connect-timeout``; :func:`connection_from_args`
  maps what was typed to MAVSDK's URL (:mod:`pso_mission.vehicle.connection`) and echoes it;
  :func:`link_options` prints the waiting line while no heartbeat has come.
- Output: :class:`Output` sends the human lines to stdout, or to stderr when stdout
  carries data (``--json``, or a ``-`` file name); :meth:`Output.emit` prints the one
  JSON object of ``--json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, Iterable

from ..atomic import is_stdout
from ..vehicle.connection import DEFAULT_BAUD, DEFAULT_CONNECT_TIMEOUT_S, DEFAULT_CONNECT_URL, Connection, check_device, parse_connection
from ..errors import InputError

__all__ = [
    "parse_xyz",
    "positive_float",
    "non_negative_float",
    "positive_int",
    "add_connection_arguments",
    "add_json_argument",
    "connection_from_args",
    "announce",
    "link_options",
    "Output",
    "json_ready",
    "CONNECT_FORMS_HELP",
    "planners_help",
]


def parse_xyz(text: str, what: str = "point") -> tuple[float, float, float]:
    """``"X,Y,Z"`` metres to a tuple; a clear InputError otherwise."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"{what} {text!r} is not X,Y,Z: give three numbers in metres, e.g. 1000,1000,800")
    return values  # type: ignore[return-value]


def _number_type(check, description: str, kind=float):
    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'a whole number' if kind is int else 'a number'}"
            ) from None
        if not math.isfinite(value) or not check(value):
            raise argparse.ArgumentTypeError(f"{text!r} must be {description}")
        return value

    return convert


positive_float = _number_type(lambda v: v > 0, "a positive number")
non_negative_float = _number_type(lambda v: v >= 0, "zero or a positive number")
positive_int = _number_type(lambda v: v > 0, "a positive whole number", int)


#: What each planner is, for the help of every command that takes ``--planner``.
PLANNER_HELP = {
    "swarm": "whole-path swarm with exact refinement, the best; docs/planner-swarm.md",
    "paper": "the paper's node-by-node modified PSO",
    "direct": "the conventional planner the paper compares with: flies to B above the user",
}


def planners_help() -> str:
    """``swarm (...), paper (...), direct (...)`` for the registered planners."""
    from ..planners import planner_names

    return ", ".join(f"{name} ({PLANNER_HELP[name]})" if name in PLANNER_HELP else name for name in planner_names())


# ----------------------------------------------------------------------------- vehicle link
CONNECT_FORMS_HELP = (
    "MAVSDK URL (udpin://HOST:PORT listens, udpout://HOST:PORT sends, tcpin://, tcpout://, "
    "serial:///dev/X:BAUD) or the MAVProxy/QGroundControl forms udp:HOST:PORT (listen), udpin:HOST:PORT, "
    "udpout:HOST:PORT, tcp:HOST:PORT (connect), HOST:PORT (UDP, listen), /dev/ttyACM0[,BAUD]"
)


def add_connection_arguments(
    p: argparse.ArgumentParser, *, default: str | None = DEFAULT_CONNECT_URL,
    timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S, what: str = "the vehicle",
) -> None:
    """``--connect``, ``--baud`` and ``--connect-timeout``, with one meaning in every command."""
    shown = f" (default {default}: PX4 SITL and 'pso-mission sim')" if default else ""
    p.add_argument("--connect", default=default, metavar="URL", help=f"where {what} is: {CONNECT_FORMS_HELP}{shown}")
    p.add_argument("--baud", type=positive_int, metavar="N",
                   help=f"baud rate of a serial --connect (default {DEFAULT_BAUD}, or the one in the string)")
    p.add_argument("--connect-timeout", type=positive_float, default=timeout_s, metavar="S",
                   help=f"give up when no heartbeat came within S seconds (default {timeout_s:g})")


def connection_from_args(args: argparse.Namespace, *, url: str | None = None) -> Connection:
    """The parsed ``--connect`` (a one-line InputError listing the accepted forms)."""
    return parse_connection(url if url is not None else args.connect, getattr(args, "baud", None))


def announce(connection: Connection) -> None:
    """Echo, on stderr, the MAVSDK URL a typed form was mapped to (nothing when typed as such).

    A serial device that is not there fails here first, as one line.
    """
    check_device(connection)
    if connection.given != connection.url:
        print(f"pso-mission: connecting to {connection.url} (from {connection.given})", file=sys.stderr, flush=True)


def _say_waiting(line: str) -> None:
    print(f"pso-mission: {line}", file=sys.stderr, flush=True)


def link_options(args: argparse.Namespace, **overrides: Any):
    """LinkOptions from the shared options: the connect time-out and the waiting line."""
    from ..vehicle import LinkOptions

    values: dict[str, Any] = {"connect_timeout_s": args.connect_timeout, "on_waiting": _say_waiting}
    values.update(overrides)
    return LinkOptions(**values)


# ----------------------------------------------------------------------------- output
def add_json_argument(p: argparse.ArgumentParser, what: str = "the result") -> None:
    p.add_argument("--json", action="store_true",
                   help=f"print {what} as one JSON object on stdout (the other lines go to stderr; keys: docs/json.md)")


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists, NaN and inf as null."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return json_ready(value.tolist())
    if hasattr(value, "value") and hasattr(type(value), "__members__"):  # an Enum
        return json_ready(value.value)
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    return number if math.isfinite(number) else None


class Output:
    """Where a command speaks.

    With ``--json``, or when one of ``stdout_files`` is ``-``, stdout carries data only:
    the human lines go to stderr. Two things that both want stdout are refused.
    """

    def __init__(self, *, json_mode: bool = False, stdout_files: Iterable[tuple[str, str | None]] = ()) -> None:
        takers = [flag for flag, path in stdout_files if is_stdout(path)]
        if json_mode:
            takers.insert(0, "--json")
        if len(takers) > 1:
            raise InputError(f"{takers[0]} and {takers[1]} - both write to stdout: give {takers[1]} a file name")
        self.json_mode = json_mode
        self.data_on_stdout = bool(takers)
        self._emitted = False

    @property
    def stream(self):
        return sys.stderr if self.data_on_stdout else sys.stdout

    def say(self, text: str = "") -> None:
        """A line for people."""
        print(text, file=self.stream, flush=True)

    def emit(self, data: dict) -> None:
        """The one JSON object (``--json`` only; a no-op otherwise)."""
        if not self.json_mode:
            return
        if self._emitted:
            raise RuntimeError("Output.emit called twice: --json prints one object")
        self._emitted = True
        sys.stdout.write(json.dumps(json_ready(data), allow_nan=False) + "\n")
        sys.stdout.flush()
