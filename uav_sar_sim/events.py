"""Episode events the simulator reports; callers never have to guess them."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class EventKind(enum.Enum):
    """What happened. Terminal kinds end an episode."""

    COLLISION = "collision"  # contact with a cylinder, or a hard contact with the ground
    ARRIVAL = "arrival"  # inside the arrival radius of the survivor, slowly enough
    HUMAN_FAILURE = "human_failure"  # survivor drifted too far, or approached too fast
    BATTERY_EMPTY = "battery_empty"
    OUT_OF_AREA = "out_of_area"  # left the mission area (a geofence breach)
    UNSAFE_PROXIMITY = "unsafe_proximity"  # entered the survivor's unsafe zone (discomfort)
    SURVIVOR_FLEEING = "survivor_fleeing"  # survivor started to drift away (discomfort)
    LANDED = "landed"  # gentle touchdown on the ground
    TAKEN_OFF = "taken_off"

    @property
    def terminal(self) -> bool:
        return self in _TERMINAL


_TERMINAL = frozenset(
    {
        EventKind.COLLISION,
        EventKind.ARRIVAL,
        EventKind.HUMAN_FAILURE,
        EventKind.BATTERY_EMPTY,
        EventKind.OUT_OF_AREA,
    }
)


@dataclass(frozen=True)
class Event:
    """One event: its kind, the simulation time it happened and a short detail."""

    kind: EventKind
    time_s: float
    detail: str = ""
