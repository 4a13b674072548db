"""A command as the vehicle handles it (COMMAND_LONG and COMMAND_INT alike) and its reply.

``Command`` is either encoding's content; ``Reply`` the result code that becomes the
COMMAND_ACK, the reason when refused, and the work that follows the ACK on the wire.
The result codes are those of MAV_RESULT.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED_FRAME = 9  # MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME, newer than this pymavlink

GLOBAL_AMSL = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT}
GLOBAL_RELATIVE = {
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}


@dataclass
class Command:
    """One command, whichever message carried it.

    For COMMAND_INT, ``p5``/``p6`` are its ``x``/``y`` (degE7 for global
    frames, scaled to degrees here) and ``p7`` its ``z``. ``confirmation`` is
    COMMAND_LONG's transmission count (0 the first); COMMAND_INT has none.
    """

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    p5: float
    p6: float
    p7: float
    frame: int
    is_int: bool
    src_system: int
    src_component: int
    target_component: int
    confirmation: int = 0

    @classmethod
    def from_long(cls, msg) -> Command:
        hdr = msg._header
        return cls(
            msg.command,
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
            mavlink.MAV_FRAME_GLOBAL,
            False,
            hdr.srcSystem,
            hdr.srcComponent,
            msg.target_component,
            msg.confirmation,
        )

    @classmethod
    def from_int(cls, msg) -> Command:
        hdr = msg._header
        scale = 1e-7 if msg.frame in GLOBAL_AMSL | GLOBAL_RELATIVE else 1.0
        return cls(
            msg.command,
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.x * scale,
            msg.y * scale,
            msg.z,
            msg.frame,
            True,
            hdr.srcSystem,
            hdr.srcComponent,
            msg.target_component,
        )


@dataclass
class Reply:
    """A command's result, the reason when refused, and what to send after the ACK."""

    result: int
    text: str = ""
    after: Callable[[], None] | None = None
