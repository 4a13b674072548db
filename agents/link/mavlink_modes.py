"""Autopilot flavours and their flight-mode numbers (HEARTBEAT ``custom_mode``).

The client speaks of a few generic modes; each flavour maps them to its own
numbers:

| generic    | PX4 (main, sub)              | ArduCopter custom_mode |
|------------|------------------------------|------------------------|
| OFFBOARD   | OFFBOARD (6, 0)              | GUIDED 4               |
| HOLD       | AUTO.LOITER (4, 3)           | BRAKE 17               |
| TAKEOFF    | AUTO.TAKEOFF (4, 2)          | GUIDED 4               |
| LAND       | AUTO.LAND (4, 6)             | LAND 9                 |
| LOITER     | AUTO.LOITER (4, 3)           | LOITER 5               |

PX4 packs its mode into ``custom_mode`` as ``main << 16 | sub << 24``.
ArduCopter's LOITER needs a centred throttle stick, so HOLD is BRAKE there.
"""

from __future__ import annotations

import enum

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavlink

MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID
MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4


class Autopilot(enum.IntEnum):
    """Autopilot flavour as HEARTBEAT.autopilot reports it."""

    GENERIC = mavlink.MAV_AUTOPILOT_GENERIC
    ARDUPILOT = MAV_AUTOPILOT_ARDUPILOTMEGA
    PX4 = MAV_AUTOPILOT_PX4

    @classmethod
    def from_heartbeat(cls, autopilot: int) -> Autopilot:
        """Flavour of a HEARTBEAT.autopilot value; anything unknown is GENERIC (PX4-like)."""
        try:
            return cls(autopilot)
        except ValueError:
            return cls.GENERIC


def _named(prefix: str) -> dict[int, str]:
    """pymavlink's PX4 custom-mode constants of one prefix, by number."""
    return {
        getattr(mavutil, k): k.removeprefix(prefix)
        for k in dir(mavutil)
        if k.startswith(prefix) and isinstance(getattr(mavutil, k), int)
    }


PX4_MAIN_AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
PX4_MAIN_MODES = _named("PX4_CUSTOM_MAIN_MODE_") | {9: "SIMPLE", 10: "TERMINATION"}
PX4_AUTO_SUB_MODES = _named("PX4_CUSTOM_SUB_MODE_AUTO_") | {9: "PRECLAND", 10: "VTOL_TAKEOFF"}
ARDUCOPTER_MODES = {
    k: e.name.removeprefix("COPTER_MODE_")
    for k, e in apm.enums["COPTER_MODE"].items()
    if not e.name.endswith("ENUM_END")
}

_AUTO = PX4_MAIN_AUTO
PX4_MODES: dict[str, tuple[int, int]] = {
    "OFFBOARD": (mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD, 0),
    "HOLD": (_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER),
    "LOITER": (_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER),
    "TAKEOFF": (_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF),
    "LAND": (_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND),
    "MISSION": (_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION),
    "RTL": (_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL),
    "POSCTL": (mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, 0),
    "ALTCTL": (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0),
    "MANUAL": (mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL, 0),
}
ARDUCOPTER_GENERIC: dict[str, int] = {
    "OFFBOARD": apm.COPTER_MODE_GUIDED,
    "GUIDED": apm.COPTER_MODE_GUIDED,
    "TAKEOFF": apm.COPTER_MODE_GUIDED,
    "HOLD": apm.COPTER_MODE_BRAKE,
    "BRAKE": apm.COPTER_MODE_BRAKE,
    "LOITER": apm.COPTER_MODE_LOITER,
    "LAND": apm.COPTER_MODE_LAND,
    "RTL": apm.COPTER_MODE_RTL,
    "STABILIZE": apm.COPTER_MODE_STABILIZE,
    "ALT_HOLD": apm.COPTER_MODE_ALT_HOLD,
    "POSHOLD": apm.COPTER_MODE_POSHOLD,
}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 ``custom_mode`` word of a main mode and a sub mode."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def px4_split_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 ``custom_mode`` word."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def custom_mode_for(autopilot: Autopilot, mode: str) -> int:
    """HEARTBEAT ``custom_mode`` a vehicle of this flavour reports in a generic mode."""
    mode = mode.upper()
    if autopilot is Autopilot.ARDUPILOT:
        if mode not in ARDUCOPTER_GENERIC:
            raise ValueError(f"mode {mode!r} unknown for ArduCopter")
        return ARDUCOPTER_GENERIC[mode]
    if mode not in PX4_MODES:
        raise ValueError(f"mode {mode!r} unknown for PX4")
    return px4_custom_mode(*PX4_MODES[mode])


def set_mode_params(autopilot: Autopilot, mode: str) -> tuple[float, float]:
    """MAV_CMD_DO_SET_MODE param2 and param3 (after the base-mode flags in param1)."""
    mode = mode.upper()
    if autopilot is Autopilot.ARDUPILOT:
        return float(custom_mode_for(autopilot, mode)), 0.0
    if mode not in PX4_MODES:
        raise ValueError(f"mode {mode!r} unknown for PX4")
    main, sub = PX4_MODES[mode]
    return float(main), float(sub)


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """Readable name of a HEARTBEAT ``custom_mode`` (``OFFBOARD``, ``AUTO.LOITER``, ``GUIDED``)."""
    if autopilot is Autopilot.ARDUPILOT:
        return ARDUCOPTER_MODES.get(custom_mode, f"MODE_{custom_mode}")
    main, sub = px4_split_custom_mode(custom_mode)
    name = PX4_MAIN_MODES.get(main, f"MAIN_{main}")
    if main == PX4_MAIN_AUTO:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, f'SUB_{sub}')}"
    return name


def is_mode(autopilot: Autopilot, custom_mode: int, mode: str) -> bool:
    """Whether a HEARTBEAT ``custom_mode`` is the generic mode ``mode``."""
    mode = mode.upper()
    if autopilot is Autopilot.ARDUPILOT:
        return custom_mode == custom_mode_for(autopilot, mode)
    main, sub = px4_split_custom_mode(custom_mode)
    want_main, want_sub = PX4_MODES[mode]
    return main == want_main and (want_main != PX4_MAIN_AUTO or sub == want_sub)
