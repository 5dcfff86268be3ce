"""The simulator's UDP socket on loopback, between MAVSDK's raw:// connection and its one peer."""

from __future__ import annotations

import logging
import socket

from pso_mission.errors import InputError

__all__ = ["parse_udp_url", "UdpLink"]

_log = logging.getLogger("pso_mission.sim")


def parse_udp_url(url: str) -> tuple[str, str, int]:
    """Split ``udpin://HOST:PORT`` or ``udpout://HOST:PORT`` into (mode, host, port).

    >>> parse_udp_url("udpout://127.0.0.1:14540")
    ('udpout', '127.0.0.1', 14540)
    """
    scheme, sep, rest = url.partition("://")
    host, colon, port = rest.rpartition(":")
    if not sep or scheme not in ("udpin", "udpout") or not colon or not port.isdigit():
        raise InputError(
            f"unsupported simulator address {url!r}: use udpout://HOST:PORT or udpin://HOST:PORT"
        )
    return scheme, host or "127.0.0.1", int(port)


class UdpLink:
    """A UDP socket on loopback that talks to one peer only.

    ``udpout://HOST:PORT``: the peer is that address, from the start. ``udpin://HOST:PORT``:
    the peer is the first address heard from. Datagrams from any other address are
    dropped (and logged once per address), so a stray local socket cannot take over the link.
    """

    def __init__(self, url: str) -> None:
        mode, host, port = parse_udp_url(url)
        if not (host == "localhost" or host.startswith("127.")):
            raise InputError(f"the simulator talks on loopback only (127.0.0.1), not {host!r}")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if mode == "udpin":
            self._sock.bind((host, port))
            self._peer: tuple[str, int] | None = None
        else:
            self._sock.bind(("127.0.0.1", 0))
            self._peer = (socket.gethostbyname(host), port)
        self._sock.settimeout(0.05)
        self.local_address = self._sock.getsockname()
        self.ignored: set[tuple[str, int]] = set()

    @property
    def peer(self) -> tuple[str, int] | None:
        return self._peer

    def send(self, data: bytes) -> None:
        peer = self._peer
        if peer is not None:
            try:
                self._sock.sendto(data, peer)
            except OSError:
                pass  # a listener not up yet is normal for UDP; the heartbeat retries

    def recv(self) -> bytes | None:
        try:
            data, addr = self._sock.recvfrom(65535)
        except (socket.timeout, BlockingIOError):
            return None
        except OSError:
            return None
        if self._peer is None:
            self._peer = addr
        elif addr != self._peer:
            if addr not in self.ignored:
                self.ignored.add(addr)
                _log.warning(
                    "simulator: ignoring datagrams from %s:%d (it talks only to its peer %s:%d)", *addr, *self._peer
                )
            return None
        return data

    def close(self) -> None:
        self._sock.close()
