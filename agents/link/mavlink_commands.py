"""COMMAND_LONG / COMMAND_INT with acks and retries as MAVSDK does them."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_connection import MavlinkConnection
from agents.link.mavlink_errors import CommandRejected, CommandTimeout, command_name

MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
MAV_RESULT_IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS
MAV_CMD_REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE
MSG_COMMAND_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
COMMAND_TIMEOUT_S = 0.5
"""MAVSDK's wait for one COMMAND_ACK."""
COMMAND_RETRIES = 3
"""MAVSDK's resends of an unanswered command."""
IN_PROGRESS_TIMEOUT_S = 3.0
"""How long a MAV_RESULT_IN_PROGRESS ack extends the wait."""
ACK_POLL_S = 0.05
"""The longest single read while waiting for an ack."""


class CommandChannel:
    """Commands to a component of the connected system, with their acks.

    It keeps the latest COMMAND_ACK per (component, command), which it hears as a
    listener of ``connection``. ``timeout_s`` and ``retries`` are the defaults of
    each command (settable).
    """

    def __init__(
        self,
        connection: MavlinkConnection,
        timeout_s: float = COMMAND_TIMEOUT_S,
        retries: int = COMMAND_RETRIES,
    ) -> None:
        self.connection = connection
        self.timeout_s = timeout_s
        self.retries = retries
        self.in_progress_timeout_s = IN_PROGRESS_TIMEOUT_S
        self._acks: dict[tuple[int, int], object] = {}
        connection.add_listener(MSG_COMMAND_ACK, self._ack)

    def _ack(self, msg) -> None:
        self._acks[(msg._header.srcComponent, msg.command)] = msg

    def command_long(
        self,
        command: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        p5: float = 0.0,
        p6: float = 0.0,
        p7: float = 0.0,
        *,
        component: int | None = None,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> object:
        """Send COMMAND_LONG and wait for its COMMAND_ACK, retrying like MAVSDK.

        Each attempt waits ``timeout_s`` (0.5 s) for the ack; ``retries`` (3)
        resends raise the confirmation field. IN_PROGRESS extends the wait.
        ``component`` defaults to the autopilot's. Returns the ACCEPTED ack;
        raises ``CommandRejected`` for any other result (with the vehicle's
        STATUSTEXT of that moment, if any) and ``CommandTimeout`` when no ack came.
        """
        conn = self.connection
        conn.require()
        comp = conn.target_component if component is None else component
        msg = mavlink.MAVLink_command_long_message(
            conn.target_system, comp, command, 0, p1, p2, p3, p4, p5, p6, p7
        )
        return self._command(msg, command, comp, timeout_s, retries)

    def command_int(
        self,
        command: int,
        frame: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        *,
        component: int | None = None,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> object:
        """Send COMMAND_INT (x, y as integers: degE7 in global frames) and wait for its ack.

        Acks, retries and errors as ``command_long``.
        """
        conn = self.connection
        conn.require()
        comp = conn.target_component if component is None else component
        msg = mavlink.MAVLink_command_int_message(
            conn.target_system, comp, frame, command, 0, 0, p1, p2, p3, p4, x, y, z
        )
        return self._command(msg, command, comp, timeout_s, retries)

    def _command(
        self, msg, command: int, comp: int, timeout_s: float | None, retries: int | None
    ) -> object:
        conn = self.connection
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        retries = self.retries if retries is None else retries
        key = (comp, command)
        self._acks.pop(key, None)
        texts_before = conn.statustext_count
        confirm = hasattr(msg, "confirmation")
        for attempt in range(retries + 1):
            if confirm:
                msg.confirmation = min(attempt, 255)
            conn.send(msg)
            deadline = time.monotonic() + timeout_s
            while True:
                ack = self._acks.pop(key, None)
                if ack is not None:
                    if ack.result == MAV_RESULT_ACCEPTED:
                        return ack
                    if ack.result == MAV_RESULT_IN_PROGRESS:
                        deadline = time.monotonic() + self.in_progress_timeout_s
                        continue
                    raise CommandRejected(command, ack.result, conn.texts_since(texts_before))
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                conn.poll(min(remaining, ACK_POLL_S))
        raise CommandTimeout(
            f"{command_name(command)}: no COMMAND_ACK from system {conn.target_system} "
            f"component {comp} on {conn.endpoint} after {retries + 1} attempts of {timeout_s:g} s"
        )

    def request_message(self, msg_id: int) -> bool:
        """MAV_CMD_REQUEST_MESSAGE for one message; False when the vehicle refuses it."""
        try:
            self.command_long(MAV_CMD_REQUEST_MESSAGE, float(msg_id))
        except CommandRejected:
            return False
        return True
