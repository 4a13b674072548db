"""The mission protocol, answered for a vehicle that holds no mission, fence or rally points.

A ground station that downloads gets MISSION_COUNT 0 at once; clearing is
acknowledged; an upload of items is refused with MISSION_ACK DENIED (the
vehicle flies offboard setpoints, not missions), so nobody waits for a timeout.
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink


class MissionProtocol:
    """Replies of an empty mission store."""

    def __init__(self, send: Callable[[object], None]) -> None:
        self._send = send

    def _ack(self, msg: mavlink.MAVLink_message, result: int) -> None:
        hdr = msg._header
        mission_type = getattr(msg, "mission_type", 0)
        self._send(
            mavlink.MAVLink_mission_ack_message(
                hdr.srcSystem, hdr.srcComponent, result, mission_type
            )
        )

    def request_list(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_REQUEST_LIST -> MISSION_COUNT 0."""
        hdr = msg._header
        self._send(
            mavlink.MAVLink_mission_count_message(
                hdr.srcSystem, hdr.srcComponent, 0, msg.mission_type
            )
        )
        return ""

    def count(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_COUNT (an upload): 0 items is a clear, anything else is refused."""
        if msg.count == 0:
            self._ack(msg, mavlink.MAV_MISSION_ACCEPTED)
            return ""
        self._ack(msg, mavlink.MAV_MISSION_DENIED)
        return f"mission upload of {msg.count} items refused"

    def clear_all(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_CLEAR_ALL -> MISSION_ACK ACCEPTED."""
        self._ack(msg, mavlink.MAV_MISSION_ACCEPTED)
        return ""

    def request_item(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_REQUEST(_INT): there is no item to give."""
        self._ack(msg, mavlink.MAV_MISSION_INVALID_SEQUENCE)
        return f"mission item {msg.seq} requested from an empty mission"

    def item(self, msg: mavlink.MAVLink_message) -> str:
        """MISSION_ITEM(_INT) outside an upload."""
        self._ack(msg, mavlink.MAV_MISSION_DENIED)
        return "mission item outside an upload refused"
