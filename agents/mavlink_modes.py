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

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12


class Autopilot(enum.IntEnum):
    """Autopilot flavour as HEARTBEAT.autopilot reports it."""

    GENERIC = 0
    ARDUPILOT = MAV_AUTOPILOT_ARDUPILOTMEGA
    PX4 = MAV_AUTOPILOT_PX4

    @classmethod
    def from_heartbeat(cls, autopilot: int) -> Autopilot:
        """Flavour of a HEARTBEAT.autopilot value; anything unknown is GENERIC (PX4-like)."""
        try:
            return cls(autopilot)
        except ValueError:
            return cls.GENERIC


PX4_MAIN_MODES = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "SIMPLE",
    10: "TERMINATION",
}
PX4_AUTO_SUB_MODES = {
    1: "READY",
    2: "TAKEOFF",
    3: "LOITER",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
    10: "VTOL_TAKEOFF",
}
ARDUCOPTER_MODES = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    16: "POSHOLD",
    17: "BRAKE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
}

PX4_MODES: dict[str, tuple[int, int]] = {
    "OFFBOARD": (6, 0),
    "HOLD": (4, 3),
    "LOITER": (4, 3),
    "TAKEOFF": (4, 2),
    "LAND": (4, 6),
    "MISSION": (4, 4),
    "RTL": (4, 5),
    "POSCTL": (3, 0),
    "ALTCTL": (2, 0),
    "MANUAL": (1, 0),
}
ARDUCOPTER_GENERIC: dict[str, int] = {
    "OFFBOARD": 4,
    "GUIDED": 4,
    "TAKEOFF": 4,
    "HOLD": 17,
    "BRAKE": 17,
    "LOITER": 5,
    "LAND": 9,
    "RTL": 6,
    "STABILIZE": 0,
    "ALT_HOLD": 2,
    "POSHOLD": 16,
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
    if main == 4:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, f'SUB_{sub}')}"
    return name


def is_mode(autopilot: Autopilot, custom_mode: int, mode: str) -> bool:
    """Whether a HEARTBEAT ``custom_mode`` is the generic mode ``mode``."""
    mode = mode.upper()
    if autopilot is Autopilot.ARDUPILOT:
        return custom_mode == custom_mode_for(autopilot, mode)
    main, sub = px4_split_custom_mode(custom_mode)
    want_main, want_sub = PX4_MODES[mode]
    return main == want_main and (want_main != 4 or sub == want_sub)
