"""The MAVLink mission protocol: mission, fence and rally stores, uploads and downloads.

Each mission type has its own store. An upload (MISSION_COUNT, then the
vehicle asks for every item with MISSION_REQUEST_INT, re-asking every
``RETRY_S`` and giving up after ``TIMEOUT_S`` without progress) replaces a
store only once every item is in and checked, so a failed upload leaves the
old plan in place. A download is answered item by item from the store. Bad
input gets the MAV_MISSION_RESULT a PX4 vehicle answers; nothing waits for
ever. Timers are wall-clock (the protocol is the link's business, not the
simulation's): ``poll(now)`` runs them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from .mission_items import ALL, CAPACITY, MissionItem, check_item, check_plan

RETRY_S = 0.25
"""Re-ask for an item this often (PX4's MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT)."""

TIMEOUT_S = 5.0
"""Abandon an upload after this long without an item (PX4's mission protocol timeout)."""

_RESULT = mavlink.enums["MAV_MISSION_RESULT"]


def _result_name(result: int) -> str:
    entry = _RESULT.get(result)
    return entry.name if entry else str(result)


@dataclass
class _Upload:
    """An upload in progress: who sends it, of what type, the items so far."""

    partner: tuple[int, int]
    mission_type: int
    count: int
    items: list[MissionItem] = field(default_factory=list)
    int_mode: bool = True
    last_request: float = 0.0
    last_progress: float = 0.0


class MissionProtocol:
    """Stores and transfers of the three mission types for one autopilot component.

    ``on_change(mission_type)`` is called when a store was replaced or cleared;
    ``set_current(seq)`` answers MISSION_SET_CURRENT (True when ``seq`` was taken).
    """

    def __init__(
        self,
        send: Callable[[object], None],
        on_change: Callable[[int], None] = lambda mission_type: None,
        set_current: Callable[[int], bool] = lambda seq: False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._send = send
        self._on_change = on_change
        self._set_current = set_current
        self._clock = clock
        self.stores: dict[int, list[MissionItem]] = {t: [] for t in CAPACITY}
        self.upload: _Upload | None = None
        self._done: tuple[tuple[int, int], int, int] | None = None

    def items(self, mission_type: int) -> list[MissionItem]:
        """The stored items of one type."""
        return self.stores[mission_type]

    # -- replies --------------------------------------------------------------------------
    def _ack_to(self, partner: tuple[int, int], result: int, mission_type: int) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(*partner, result, mission_type))

    def _ack(self, msg: mavlink.MAVLink_message, result: int) -> None:
        hdr = msg._header
        self._ack_to((hdr.srcSystem, hdr.srcComponent), result, getattr(msg, "mission_type", 0))

    def _request(self, up: _Upload) -> None:
        seq = len(up.items)
        cls = (
            mavlink.MAVLink_mission_request_int_message
            if up.int_mode
            else mavlink.MAVLink_mission_request_message
        )
        self._send(cls(*up.partner, seq, up.mission_type))
        up.last_request = self._clock()

    def _fail(self, up: _Upload, result: int) -> str:
        self.upload = None
        self._ack_to(up.partner, result, up.mission_type)
        return f"upload of {up.count} items abandoned: {_result_name(result)}"

    # -- upload -----------------------------------------------------------------------------
    def count(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_COUNT: start an upload (0 items: clear the store)."""
        hdr = msg._header
        partner = (hdr.srcSystem, hdr.srcComponent)
        kind = msg.mission_type
        if kind not in CAPACITY:
            self._ack(msg, mavlink.MAV_MISSION_UNSUPPORTED)
            return f"mission type {kind} not supported"
        if msg.count > CAPACITY[kind]:
            self._ack(msg, mavlink.MAV_MISSION_NO_SPACE)
            return f"{msg.count} items do not fit in {CAPACITY[kind]}"
        up = self.upload
        if up is not None and up.partner != partner:
            self._ack(msg, mavlink.MAV_MISSION_DENIED)
            return "an upload from another ground station is in progress"
        self._done = None
        if msg.count == 0:
            self.upload = None
            self._ack(msg, mavlink.MAV_MISSION_ACCEPTED)
            self._replace(kind, [])
            return ""
        now = self._clock()
        self.upload = _Upload(partner, kind, msg.count, last_progress=now)
        self._request(self.upload)
        return ""

    def item(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_ITEM_INT or legacy MISSION_ITEM during an upload."""
        hdr = msg._header
        partner = (hdr.srcSystem, hdr.srcComponent)
        up = self.upload
        if up is None or up.partner != partner or up.mission_type != msg.mission_type:
            done = self._done
            if done == (partner, msg.mission_type, msg.seq):
                self._ack(msg, mavlink.MAV_MISSION_ACCEPTED)  # our last ACK was lost
                return ""
            self._ack(msg, mavlink.MAV_MISSION_DENIED)
            return "mission item outside an upload refused"
        expected = len(up.items)
        if msg.get_type() == "MISSION_ITEM":
            up.int_mode = False
        if msg.seq == expected - 1:
            self._request(up)  # a repeat of the last item: our request was lost
            return ""
        if msg.seq != expected:
            return self._fail(up, mavlink.MAV_MISSION_INVALID_SEQUENCE) + f" (item {msg.seq})"
        item = MissionItem.from_message(msg)
        result = check_item(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            return self._fail(up, result) + f" (item {msg.seq}, command {item.command})"
        up.items.append(item)
        up.last_progress = self._clock()
        if len(up.items) < up.count:
            self._request(up)
            return ""
        result = check_plan(up.items)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            return self._fail(up, result)
        self.upload = None
        self._done = (partner, up.mission_type, up.count - 1)
        self._ack_to(partner, mavlink.MAV_MISSION_ACCEPTED, up.mission_type)
        self._replace(up.mission_type, up.items)
        return ""

    def poll(self, now: float | None = None) -> str:
        """Re-ask for the awaited item, or abandon a stalled upload; "" or what happened."""
        up = self.upload
        if up is None:
            return ""
        now = self._clock() if now is None else now
        if now - up.last_progress >= TIMEOUT_S:
            return self._fail(up, mavlink.MAV_MISSION_OPERATION_CANCELLED) + " (timeout)"
        if now - up.last_request >= RETRY_S:
            self._request(up)
        return ""

    def _replace(self, mission_type: int, items: list[MissionItem]) -> None:
        self.stores[mission_type] = list(items)
        self._on_change(mission_type)

    # -- download and the rest -----------------------------------------------------------------
    def request_list(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_REQUEST_LIST -> MISSION_COUNT of that store."""
        kind = msg.mission_type
        if kind not in CAPACITY:
            self._ack(msg, mavlink.MAV_MISSION_UNSUPPORTED)
            return f"mission type {kind} not supported"
        hdr = msg._header
        self._send(
            mavlink.MAVLink_mission_count_message(
                hdr.srcSystem, hdr.srcComponent, len(self.stores[kind]), kind
            )
        )
        return ""

    def request_item(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_REQUEST_INT -> MISSION_ITEM_INT; legacy MISSION_REQUEST -> MISSION_ITEM."""
        items = self.stores.get(msg.mission_type)
        if items is None or not 0 <= msg.seq < len(items):
            self._ack(msg, mavlink.MAV_MISSION_INVALID_SEQUENCE)
            return f"item {msg.seq} requested of {len(items or [])}"
        hdr = msg._header
        target = (hdr.srcSystem, hdr.srcComponent)
        item = items[msg.seq]
        if msg.get_type() == "MISSION_REQUEST":
            self._send(item.to_float_message(target))
        else:
            self._send(item.to_int_message(target))
        return ""

    def clear_all(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_CLEAR_ALL of one type (or MAV_MISSION_TYPE_ALL) -> MISSION_ACK ACCEPTED."""
        kind = msg.mission_type
        kinds = list(CAPACITY) if kind == ALL else [kind]
        if kind != ALL and kind not in CAPACITY:
            self._ack(msg, mavlink.MAV_MISSION_UNSUPPORTED)
            return f"mission type {kind} not supported"
        if self.upload is not None and self.upload.mission_type in kinds:
            self.upload = None
        self._ack(msg, mavlink.MAV_MISSION_ACCEPTED)
        for k in kinds:
            self._replace(k, [])
        return ""

    def set_current(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_SET_CURRENT: the flight answers with MISSION_CURRENT."""
        if self._set_current(msg.seq):
            return ""
        return f"no mission item {msg.seq}"
