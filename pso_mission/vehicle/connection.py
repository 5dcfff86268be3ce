"""Connection strings as people type them, mapped to the one MAVSDK URL that means it.

MAVSDK (4.x) opens ``udpin://HOST:PORT`` (listen), ``udpout://HOST:PORT`` (send to),
``tcpin://HOST:PORT`` (accept), ``tcpout://HOST:PORT`` (connect to) and
``serial://DEVICE:BAUD``. MAVProxy, pymavlink and QGroundControl users type other forms;
:func:`parse_connection` maps each to MAVSDK's URL, the way ``mavutil`` reads it:

=============================  =====================================
typed                          MAVSDK URL
=============================  =====================================
``udpin://H:P``, ``udpout://``  unchanged (``tcpin://``, ``tcpout://`` too)
``udp://H:P``, ``udp://:P``     ``udpin://H:P``, ``udpin://0.0.0.0:P`` (MAVSDK's old form)
``tcp://H:P``                   ``tcpout://H:P`` (MAVSDK's old form)
``udp:H:P``, ``udpin:H:P``      ``udpin://H:P`` (MAVProxy: ``udp:`` listens)
``udpout:H:P``                  ``udpout://H:P``
``tcp:H:P``, ``tcpin:H:P``      ``tcpout://H:P``, ``tcpin://H:P``
``H:P``                         ``udpin://H:P`` (QGroundControl, ``mavutil``)
``serial:///dev/X[:BAUD]``      ``serial:///dev/X:BAUD``
``/dev/X[,BAUD]``, ``COM3``     ``serial:///dev/X:BAUD``
=============================  =====================================

A serial baud rate comes from the string or from ``baud`` (``--baud``), else
:data:`DEFAULT_BAUD`. Anything else is an :class:`~pso_mission.errors.InputError` whose
one line lists the accepted forms.

>>> parse_connection("udp:127.0.0.1:14550").url
'udpin://127.0.0.1:14550'
>>> parse_connection("/dev/ttyACM0,115200").url
'serial:///dev/ttyACM0:115200'
"""

from __future__ import annotations

import asyncio
import ipaddress
import os
import re
import time
from dataclasses import dataclass
from typing import Callable

from ..errors import InputError, VehicleError

__all__ = [
    "DEFAULT_CONNECT_URL",
    "DEFAULT_CONNECT_TIMEOUT_S",
    "DEFAULT_BAUD",
    "ACCEPTED_FORMS",
    "Connection",
    "parse_connection",
    "no_heartbeat_message",
    "open_error_message",
    "first_autopilot",
    "check_device",
    "WAITING_AFTER_S",
]

#: Where MAVSDK apps listen for PX4 SITL (and ``pso-mission sim``): every command's default.
DEFAULT_CONNECT_URL = "udpin://127.0.0.1:14540"
#: How long a command waits for the first heartbeat (seconds, wall clock).
DEFAULT_CONNECT_TIMEOUT_S = 20.0
#: Say "waiting for a vehicle" when no heartbeat came within this long (seconds): a live
#: autopilot sends one every second, so a quiet link after 1.5 s is worth a word.
WAITING_AFTER_S = 1.5
#: Baud rate of a serial link when none is given (SiK radios and most autopilots' TELEM ports).
DEFAULT_BAUD = 57600

#: What the error lists (one line).
ACCEPTED_FORMS = (
    "udpin://HOST:PORT, udpout://HOST:PORT, tcpin://HOST:PORT, tcpout://HOST:PORT, serial:///dev/X:BAUD, "
    "udp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, HOST:PORT, /dev/X[,BAUD], COMn[,BAUD]"
)

_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")
_WINDOWS_PORT = re.compile(r"^COM\d{1,3}$", re.IGNORECASE)


@dataclass(frozen=True)
class Connection:
    """A parsed connection: ``url`` is what MAVSDK opens, ``given`` what was typed.

    ``kind`` is one of udpin, udpout, tcpin, tcpout, serial; ``host``/``port`` for
    the network kinds, ``device``/``baud`` for serial.
    """

    url: str
    given: str
    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def describe(self) -> str:
        """``url`` plus, when it differs, what was typed: for the echo line."""
        return self.url if self.given == self.url else f"{self.url} (from {self.given})"

    @property
    def listens(self) -> bool:
        """Whether we wait for the vehicle to speak first (udpin, tcpin)."""
        return self.kind in ("udpin", "tcpin")


def _bad(text: str, why: str) -> InputError:
    return InputError(f"connection {text!r} {why}; accepted forms: {ACCEPTED_FORMS}")


def _host_port(text: str, rest: str, *, empty_host: str | None = None) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 in brackets) to (host, port)."""
    if rest.startswith("["):
        close = rest.find("]")
        host, sep, port_text = rest[1:close], rest[close + 1 : close + 2], rest[close + 2 :]
        if close < 0 or sep != ":":
            raise _bad(text, "has a malformed [IPv6]:PORT")
    else:
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            raise _bad(text, "has no :PORT")
    if not host:
        if empty_host is None:
            raise _bad(text, "has no HOST before :PORT")
        host = empty_host
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise _bad(text, f"has port {port_text!r}, not a number from 1 to 65535")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if not _HOSTNAME.match(host):
            raise _bad(text, f"has host {host!r}, which is neither an IP address nor a host name") from None
    return host, int(port_text)


def _baud(text: str, value: str | int | None, flag: int | None) -> int:
    if value is None or value == "":
        baud = flag if flag is not None else DEFAULT_BAUD
    else:
        if not str(value).isdigit() or int(value) <= 0:
            raise _bad(text, f"has baud rate {value!r}, not a positive whole number")
        baud = int(value)
        if flag is not None and flag != baud:
            raise InputError(f"connection {text!r} says baud {baud} but --baud says {flag}: give one")
    return baud


def _network(text: str, kind: str, url_host: str, port: int) -> Connection:
    shown = f"[{url_host}]" if ":" in url_host else url_host
    return Connection(f"{kind}://{shown}:{port}", text, kind, host=url_host, port=port)


def parse_connection(text: str, baud: int | None = None) -> Connection:
    """The MAVSDK URL of a typed connection string; see the module docstring.

    ``baud`` (``--baud``) applies to serial devices only.
    """
    if baud is not None and (isinstance(baud, bool) or int(baud) != baud or baud <= 0):
        raise InputError(f"--baud {baud!r} must be a positive whole number, e.g. 57600")
    given = str(text).strip()
    if not given:
        raise _bad(text, "is empty")
    scheme, sep, rest = given.partition("://")
    if sep:
        scheme = scheme.lower()
        if scheme in ("udpin", "udpout", "tcpin", "tcpout"):
            kind = scheme
            host, port = _host_port(given, rest, empty_host="0.0.0.0" if scheme in ("udpin", "tcpin") else None)
        elif scheme == "udp":
            kind = "udpin"
            host, port = _host_port(given, rest, empty_host="0.0.0.0")
        elif scheme == "tcp":
            kind = "tcpout"
            host, port = _host_port(given, rest)
        elif scheme in ("serial", "serial_flowcontrol"):
            device, colon, rate = rest.rpartition(":")
            if not colon or not rate.isdigit():
                device, rate = rest, None
            connection = _serial(given, device, rate, baud)
            if scheme == "serial_flowcontrol":
                connection = Connection(connection.url.replace("serial://", "serial_flowcontrol://", 1), given, "serial",
                                        device=connection.device, baud=connection.baud)
            return connection
        else:
            raise _bad(text, f"has an unknown scheme {scheme + '://'!r}")
        if baud is not None:
            raise InputError(f"--baud goes with a serial device, not with {given}")
        return _network(given, kind, host, port)
    if given.startswith("/") or _WINDOWS_PORT.match(given.split(",")[0]):
        device, comma, rate = given.partition(",")
        return _serial(given, device, rate if comma else None, baud)
    head, colon, tail = given.partition(":")
    prefixes = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcpout", "tcpin": "tcpin"}
    if colon and head.lower() in prefixes and ":" in tail:
        kind = prefixes[head.lower()]
        host, port = _host_port(given, tail, empty_host="0.0.0.0" if kind in ("udpin", "tcpin") else None)
    elif colon:
        kind = "udpin"
        host, port = _host_port(given, given)
    else:
        raise _bad(text, "is not a connection")
    if baud is not None:
        raise InputError(f"--baud goes with a serial device, not with {given}")
    return _network(given, kind, host, port)


def _serial(given: str, device: str, rate: str | None, flag: int | None) -> Connection:
    if not device:
        raise _bad(given, "names no serial device")
    speed = _baud(given, rate, flag)
    return Connection(f"serial://{device}:{speed}", given, "serial", device=device, baud=speed)


def check_device(connection: Connection) -> None:
    """A serial device that is not there: one line naming the fix (before MAVSDK's bare CONNECTION_ERROR)."""
    if connection.kind == "serial" and connection.device.startswith("/") and not os.path.exists(connection.device):
        raise VehicleError(
            f"serial device {connection.device} does not exist: plug the autopilot or radio in, "
            "or give the right device (ls /dev/ttyACM* /dev/ttyUSB*)"
        )


def open_error_message(connection: Connection, exc: BaseException) -> str:
    """One line for a connection MAVSDK could not open."""
    text = str(exc)
    if connection.kind == "serial":
        return f"cannot open serial device {connection.device} at {connection.baud} baud ({text}): check the device and its permissions"
    if connection.kind in ("udpin", "tcpin"):
        return f"cannot listen on {connection.host}:{connection.port} ({text}): is another program using that port?"
    return f"cannot open {connection.url} ({text})"


def no_heartbeat_message(connection: Connection | str, timeout_s: float) -> str:
    """The one line for "no vehicle answered", with the fix that fits the kind of link."""
    conn = connection if isinstance(connection, Connection) else parse_connection(connection)
    if conn.kind == "udpin":
        hint = (f"start the vehicle or 'pso-mission sim' sending MAVLink to port {conn.port}, "
                "or give --connect where it sends")
    elif conn.kind == "udpout":
        hint = f"start the vehicle listening on {conn.host}:{conn.port}, or give --connect where it listens"
    elif conn.kind == "tcpout":
        hint = f"start the vehicle or SITL serving TCP on {conn.host}:{conn.port} (ArduPilot SITL: 5760), or fix --connect"
    elif conn.kind == "tcpin":
        hint = f"make the vehicle connect to TCP port {conn.port}, or fix --connect"
    else:
        hint = f"check the cable, the device and the baud rate ({conn.baud}; --baud)"
    return f"no autopilot heartbeat on {conn.url} within {timeout_s:g} s: {hint}"


async def first_autopilot(
    mavsdk, connection: Connection | str, timeout_s: float, *, on_waiting: Callable[[str], None] | None = None,
    grace_s: float = WAITING_AFTER_S,
):
    """``mavsdk.first_autopilot`` that calls ``on_waiting(line)`` once when no heartbeat came within ``grace_s``.

    Returns the system, or None after ``timeout_s`` in total.
    """
    conn = connection if isinstance(connection, Connection) else parse_connection(connection)
    start = time.monotonic()
    if on_waiting is None or timeout_s <= grace_s:
        return await mavsdk.first_autopilot(timeout_s=timeout_s)
    system = await mavsdk.first_autopilot(timeout_s=grace_s)
    if system is not None:
        return system
    on_waiting(f"waiting for a vehicle on {conn.describe()} (up to {timeout_s:g} s, --connect-timeout) ...")
    left = timeout_s - (time.monotonic() - start)
    if left <= 0:
        return None
    await asyncio.sleep(0)
    return await mavsdk.first_autopilot(timeout_s=left)
