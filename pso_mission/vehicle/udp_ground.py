"""The ground station's UDP socket for ``udpin://`` and ``udpout://`` links, fed to MAVSDK's ``raw://``.

Owning the socket lets the link see where each datagram came from, which MAVSDK does
not tell: two vehicles answering with the same system id from two addresses (a
forgotten ``pso-mission sim`` beside a SITL) are detected and the vehicle commands
refuse to talk to "whichever answers". Like MAVSDK's own udpin, replies go to every
address heard from; with udpout to the configured one.
"""

from __future__ import annotations

import socket
import threading
import time
from typing import Callable

__all__ = ["GroundUdp", "heartbeat_sources", "udp_address"]

from pymavlink.dialects.v20 import common as _mavlink

_V2, _V1 = _mavlink.PROTOCOL_MARKER_V2, _mavlink.PROTOCOL_MARKER_V1
_HEARTBEAT = _mavlink.MAVLINK_MSG_ID_HEARTBEAT
# Frame sizes around the payload: header and checksum (and a signature when signed).
_V2_OVERHEAD = _mavlink.HEADER_LEN_V2 + 2
_V1_OVERHEAD = _mavlink.HEADER_LEN_V1 + 2


def udp_address(url: str) -> tuple[str, str, int] | None:
    """(mode, host, port) of a ``udpin://`` / ``udpout://`` URL, None for other links.

    >>> udp_address("udpin://127.0.0.1:14540"), udp_address("tcpout://127.0.0.1:5760")
    (('udpin', '127.0.0.1', 14540), None)
    """
    scheme, sep, rest = url.partition("://")
    host, colon, port = rest.rpartition(":")
    if not sep or scheme not in ("udpin", "udpout") or not colon or not port.isdigit():
        return None
    return scheme, host or "0.0.0.0", int(port)


def heartbeat_sources(data: bytes) -> list[int]:
    """System ids of the HEARTBEATs in one datagram (MAVLink 1 and 2 framing, read from the headers).

    >>> from pymavlink.dialects.v20 import common as m
    >>> enc = m.MAVLink(None, srcSystem=7, srcComponent=1)
    >>> heartbeat_sources(m.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(enc))
    [7]
    """
    out: list[int] = []
    i, n = 0, len(data)
    while i + 8 <= n:
        magic = data[i]
        if magic == _V2:
            length = data[i + 1]
            signed = data[i + 2] & _mavlink.MAVLINK_IFLAG_SIGNED
            sysid = data[i + 5]
            msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16) if i + 10 <= n else -1
            size = length + _V2_OVERHEAD + (_mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)
        elif magic == _V1:
            length = data[i + 1]
            sysid, msgid = data[i + 3], data[i + 5]
            size = length + _V1_OVERHEAD
        else:
            i += 1
            continue
        if msgid == _HEARTBEAT:
            out.append(sysid)
        i += size
    return out


class GroundUdp:
    """A UDP socket between the network and MAVSDK's ``raw://`` connection (``feed`` / ``send``)."""

    def __init__(self, url: str, feed: Callable[[bytes], None]) -> None:
        mode, host, port = udp_address(url) or ("", "", 0)
        if not mode:
            raise ValueError(f"not a UDP link: {url!r}")
        self.url = url
        self._feed = feed
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if mode == "udpin":
            self._sock.bind((host, port))
            self._peers: list[tuple[str, int]] = []
        else:
            self._sock.bind(("0.0.0.0", 0))
            self._peers = [(socket.gethostbyname(host), port)]
        self._sock.settimeout(0.05)
        self._lock = threading.Lock()
        self._sources: dict[int, dict[tuple[str, int], float]] = {}  # sysid -> address -> first heartbeat
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ground-udp", daemon=True)

    def start(self) -> None:
        """Start feeding MAVSDK (once its ``raw://`` connection exists)."""
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(65535)
            except (socket.timeout, BlockingIOError):
                continue
            except OSError:
                return
            with self._lock:
                if addr not in self._peers and udp_address(self.url)[0] == "udpin":
                    self._peers.append(addr)
                for sysid in heartbeat_sources(data):
                    self._sources.setdefault(sysid, {}).setdefault(addr, time.monotonic())
            try:
                self._feed(data)
            except Exception:  # MAVSDK destroyed while we were feeding it
                return

    def send(self, data: bytes) -> None:
        with self._lock:
            peers = list(self._peers)
        for peer in peers:
            try:
                self._sock.sendto(data, peer)
            except OSError:
                pass

    def first_heartbeat_s(self, sysid: int) -> float | None:
        """When the first heartbeat of ``sysid`` arrived (time.monotonic), None if none did."""
        with self._lock:
            times = self._sources.get(sysid, {}).values()
            return min(times) if times else None

    def addresses(self, sysid: int) -> list[tuple[str, int]]:
        """The addresses heartbeats of system ``sysid`` came from, in the order they were first heard."""
        with self._lock:
            heard = self._sources.get(sysid, {})
            return sorted(heard, key=heard.get)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._sock.close()
