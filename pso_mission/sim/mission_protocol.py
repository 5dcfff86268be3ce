"""The vehicle side of the MAVLink mission protocol, as the autopilot model says it behaves.

Upload (MISSION_COUNT, item requests, MISSION_ACK), download (MISSION_REQUEST_LIST,
MISSION_COUNT, items), clear and set-current, for missions, fences and rally points,
with the autopilot's timeouts and refusals (:class:`~pso_mission.mavlink.autopilot.AutopilotModel`):

- PX4 receives into a staging list and replaces its store only when the last item
  arrived and was accepted; a time-out, a cancel or a refused item leave the store as
  it was. ArduPilot truncates its store to the new count at MISSION_COUNT and writes
  each item in place as it arrives (AP_Mission; ``writes_in_place``).
- While receiving, a download request is ignored (PX4) or answered DENIED (ArduPilot),
  so a download is always answered from the store as it is, never from a copy taken
  before an upload that is still changing it (the flaw of MAVSDK's ``mission_raw_server``,
  which this replaces).
- A download answers every item with :meth:`AutopilotModel.echo` of what was stored.

Thread-safe: :meth:`handle` (from the link's reader) and :meth:`tick` (retries and
time-outs, called often) take one lock. ``send`` gets pymavlink messages to send.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

from pso_mission.mavlink.autopilot import AutopilotModel
from pso_mission.mavlink.mission import MavCmd, MavFrame, MissionItem, MissionResult, MissionType
from pso_mission.model.geodesy import GeoPoint

__all__ = ["MissionServer", "MISSION_MESSAGES"]

#: The messages this server consumes.
MISSION_MESSAGES = frozenset({
    "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
    "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
})


@dataclass
class _Receive:
    mission_type: int
    count: int
    peer: tuple[int, int]
    items: list[MissionItem]
    next_seq: int
    last_recv_s: float
    last_request_s: float


def _enum(enum_type, value: int):
    try:
        return enum_type(int(value))
    except ValueError:
        return int(value)


def item_from_message(msg) -> MissionItem:
    """A MISSION_ITEM_INT (or float MISSION_ITEM, degrees) as a :class:`MissionItem`."""
    if msg.get_type() == "MISSION_ITEM":
        x, y = round(msg.x * 1e7), round(msg.y * 1e7)
    else:
        x, y = int(msg.x), int(msg.y)
    return MissionItem(
        seq=int(msg.seq), frame=_enum(MavFrame, msg.frame), command=_enum(MavCmd, msg.command),
        current=int(msg.current), autocontinue=int(msg.autocontinue),
        param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3), param4=float(msg.param4),
        x=x, y=y, z=float(msg.z), mission_type=_enum(MissionType, getattr(msg, "mission_type", 0)),
    )


class MissionServer:
    """One vehicle's mission stores and the protocol that fills and reads them.

    ``encoder`` is a pymavlink ``MAVLink`` object (it builds the messages; its source
    ids are the vehicle's); ``send(msg)`` sends one. ``on_stored(mission_type, items)``
    is called (under the lock) whenever a store changed. ``reject_seq``: refuse the
    mission item with that seq with MISSION_ACK INVALID. ``receive_timeout_s`` and
    ``request_retry_s`` default to the model's.
    """

    def __init__(
        self,
        model: AutopilotModel,
        *,
        system_id: int,
        home: GeoPoint,
        encoder,
        send: Callable[[object], None],
        on_stored: Callable[[int, list[MissionItem]], None] | None = None,
        on_current: Callable[[int], None] | None = None,
        reject_seq: int | None = None,
        receive_timeout_s: float | None = None,
        request_retry_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.model = model
        self.system_id = system_id
        self.home = home
        self._encoder = encoder
        self._send = send
        self._on_stored = on_stored
        self._on_current = on_current
        self._reject_seq = reject_seq
        self.receive_timeout_s = receive_timeout_s if receive_timeout_s is not None else model.receive_timeout_s
        self.request_retry_s = request_retry_s if request_retry_s is not None else model.request_retry_s
        self._clock = clock
        self._lock = threading.Lock()
        self._stores: dict[int, list[MissionItem]] = {int(t): [] for t in MissionType}
        self._rx: _Receive | None = None
        self._last_completed: tuple[int, int, tuple[int, int]] | None = None  # (type, count, peer)
        self.current_seq = 0
        self.counts = {"uploads_accepted": 0, "uploads_failed": 0, "downloads_refused": 0}

    # ------------------------------------------------------------ queries
    def stored(self, mission_type: int = MissionType.MISSION) -> list[MissionItem]:
        with self._lock:
            return list(self._stores[int(mission_type)])

    @property
    def receiving(self) -> bool:
        with self._lock:
            return self._rx is not None

    # ------------------------------------------------------------ input
    def handle(self, msg) -> bool:
        """Process one message addressed to this vehicle; False if it is not a mission-protocol message."""
        kind = msg.get_type()
        if kind not in MISSION_MESSAGES:
            return False
        if getattr(msg, "target_system", self.system_id) not in (self.system_id, 0):
            return True  # for another vehicle: not ours to answer, not MAVSDK's either
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        with self._lock:
            now = self._clock()
            if kind == "MISSION_COUNT":
                self._on_count(msg, peer, now)
            elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                self._on_item(msg, peer, now)
            elif kind == "MISSION_REQUEST_LIST":
                self._on_request_list(msg, peer)
            elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                self._on_request(msg, peer)
            elif kind == "MISSION_ACK":
                self._on_ack(msg, peer)
            elif kind == "MISSION_CLEAR_ALL":
                self._on_clear(msg, peer)
            elif kind == "MISSION_SET_CURRENT":
                items = self._stores[MissionType.MISSION]
                if 0 <= msg.seq < len(items) and self._rx is None:
                    self.current_seq = int(msg.seq)
                    if self._on_current is not None:
                        self._on_current(self.current_seq)
                    self._send(self._encoder.mission_current_encode(self.current_seq, len(items)))
        return True

    def tick(self) -> None:
        """Re-request a lost item, or give up an upload that stalled (the vehicle's time-out)."""
        with self._lock:
            rx = self._rx
            if rx is None:
                return
            now = self._clock()
            if now - rx.last_recv_s > self.receive_timeout_s:
                self._abort(cancelled_ack=self.model.deny_download_while_receiving)
            elif now - rx.last_request_s > self.request_retry_s:
                self._request(rx, now)

    # ------------------------------------------------------------ upload
    def _on_count(self, msg, peer, now: float) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        rx = self._rx
        if rx is not None:
            if peer != rx.peer:
                self._ack(peer, self._busy_result, mission_type)
                return
            if not self.model.writes_in_place and rx.next_seq > 0:
                # PX4: a new count in the middle of a transfer is refused; the transfer goes on.
                self._ack(peer, MissionResult.ERROR, mission_type)
                return
            self._rx = None  # the same partner starts again
        limit = self.model.fence_max_items if mission_type == MissionType.FENCE else None
        if limit is not None and msg.count > limit:
            self._ack(peer, MissionResult.NO_SPACE, mission_type)
            return
        if msg.count == 0:
            self._commit(mission_type, [])
            self._ack(peer, MissionResult.ACCEPTED, mission_type)
            return
        if self.model.writes_in_place:
            store = self._stores[mission_type]
            del store[msg.count:]
        self._rx = _Receive(mission_type, int(msg.count), peer, [], 0, now, now)
        self._request(self._rx, now)

    def _on_item(self, msg, peer, now: float) -> None:
        rx = self._rx
        item = item_from_message(msg)
        mission_type = int(item.mission_type)
        if rx is None:
            last = self._last_completed
            if last is not None and last[0] == mission_type and last[2] == peer and item.seq == last[1] - 1:
                # The last item again: the ground missed our ACK.
                self._ack(peer, MissionResult.ACCEPTED, mission_type)
            else:
                self._ack(peer, MissionResult.ERROR, mission_type)
            return
        if peer != rx.peer:
            self._ack(peer, self._busy_result, mission_type)
            return
        if item.seq != rx.next_seq or mission_type != rx.mission_type:
            if self.model.deny_download_while_receiving:
                self._ack(peer, MissionResult.INVALID_SEQUENCE, rx.mission_type)  # ArduPilot says so and goes on
            return  # PX4 ignores it and re-requests on its timer
        result = self.model.check(item)
        if mission_type == MissionType.MISSION and item.seq == self._reject_seq:
            result = MissionResult.INVALID
        if result != MissionResult.ACCEPTED:
            self._abort(cancelled_ack=False)
            self._ack(peer, result, mission_type)
            return
        rx.last_recv_s = now
        rx.items.append(item)
        if self.model.writes_in_place:
            store = self._stores[mission_type]
            if item.seq < len(store):
                store[item.seq] = item
            else:
                store.append(item)
            self._notify(mission_type)
        rx.next_seq += 1
        if rx.next_seq < rx.count:
            self._request(rx, now)
            return
        self._rx = None
        self._commit(mission_type, rx.items)
        self._last_completed = (mission_type, rx.count, peer)
        self.counts["uploads_accepted"] += 1
        self._ack(peer, MissionResult.ACCEPTED, mission_type)

    def _request(self, rx: _Receive, now: float) -> None:
        encode = (
            self._encoder.mission_request_int_encode if self.model.requests_int else self._encoder.mission_request_encode
        )
        rx.last_request_s = now
        self._send(encode(rx.peer[0], rx.peer[1], rx.next_seq, rx.mission_type))

    def _abort(self, *, cancelled_ack: bool) -> None:
        rx = self._rx
        self._rx = None
        if rx is None:
            return
        self.counts["uploads_failed"] += 1
        if cancelled_ack:
            self._ack(rx.peer, MissionResult.OPERATION_CANCELLED, rx.mission_type)

    def _commit(self, mission_type: int, items: list[MissionItem]) -> None:
        before = self._stores[mission_type]
        self._stores[mission_type] = list(items)
        if mission_type == MissionType.MISSION:
            if self.model.keeps_current_on_same_upload and items and self.model.same_mission(before, items):
                return  # PX4: the same mission (same CRC) again; nothing changes, not even the current item
            self.current_seq = self.model.current_after_upload(before, items, self.current_seq)
        self._notify(mission_type)

    def _notify(self, mission_type: int) -> None:
        if self._on_stored is not None:
            self._on_stored(mission_type, list(self._stores[mission_type]))

    @property
    def _busy_result(self) -> MissionResult:
        return MissionResult.DENIED if self.model.deny_download_while_receiving else MissionResult.ERROR

    # ------------------------------------------------------------ download
    def _refuse_while_receiving(self, peer, mission_type: int) -> bool:
        if self._rx is None:
            return False
        self.counts["downloads_refused"] += 1
        if self.model.deny_download_while_receiving:
            self._ack(peer, MissionResult.DENIED, mission_type)
        return True  # PX4: ignored

    def _on_request_list(self, msg, peer) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self._refuse_while_receiving(peer, mission_type):
            return
        self._send(self._encoder.mission_count_encode(peer[0], peer[1], len(self._stores[mission_type]), mission_type))

    def _on_request(self, msg, peer) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self._refuse_while_receiving(peer, mission_type):
            return
        store = self._stores[mission_type]
        if not 0 <= msg.seq < len(store):
            self._ack(peer, MissionResult.INVALID_SEQUENCE, mission_type)
            return
        echo = self.model.echo(store[msg.seq], home=self.home, current_seq=self.current_seq).item
        self._send(
            self._encoder.mission_item_int_encode(
                peer[0], peer[1], echo.seq, int(echo.frame), int(echo.command), int(echo.current),
                int(echo.autocontinue), float(echo.param1), float(echo.param2), float(echo.param3),
                float(echo.param4), int(echo.x), int(echo.y), float(echo.z), int(echo.mission_type),
            )
        )

    def _on_ack(self, msg, peer) -> None:
        rx = self._rx
        if rx is not None and peer == rx.peer and msg.type == MissionResult.OPERATION_CANCELLED:
            self._abort(cancelled_ack=False)

    def _on_clear(self, msg, peer) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        if self._rx is not None:
            self._ack(peer, self._busy_result, mission_type)
            return
        self._commit(mission_type, [])
        self._ack(peer, MissionResult.ACCEPTED, mission_type)

    def _ack(self, peer, result: MissionResult, mission_type: int) -> None:
        self._send(self._encoder.mission_ack_encode(peer[0], peer[1], int(result), int(mission_type)))

    # ------------------------------------------------------------ progress
    def set_current(self, seq: int) -> None:
        """The vehicle moved on to item ``seq`` (reported with the next :meth:`progress_messages`)."""
        with self._lock:
            self.current_seq = int(seq)

    def item_reached(self, seq: int):
        """MISSION_ITEM_REACHED for ``seq``."""
        return self._encoder.mission_item_reached_encode(int(seq))

    def mission_current(self):
        """MISSION_CURRENT: the current item and the number of items."""
        with self._lock:
            total = len(self._stores[MissionType.MISSION])
            return self._encoder.mission_current_encode(min(self.current_seq, max(total - 1, 0)), total)

