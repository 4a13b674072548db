"""What ``uav-sar-agent fly`` flies and how: its settings, limits and exit statuses."""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_client import (
    MavlinkError,
)

EXIT_ARRIVED = 0
EXIT_FAILED = 1
EXIT_NOT_ARRIVED = 3
SURVIVOR_COMPONENT = mavlink.MAV_COMP_ID_USER2
FENCE_DECEL_MPS2 = 5.0
"""Braking assumed by the agent's geofence: the stopping point v^2 / 2a must stay inside."""
ALTITUDE_TOLERANCE_M = 3.0
SPEED_TOLERANCE_MPS = 5.0
STANDOFF_TIME_S = 10.0
"""At most this long (vehicle time) to reach the standoff point before holding."""
STANDOFF_MISS_M = 2.0
"""Held farther than the standoff plus this: the operator is warned."""
ALTITUDE_GAIN = 1.0
MAX_CLIMB_MPS = 1.5
RANGE_SENSOR_NEEDED = (
    "the policy needs a 360-degree range sensor sending OBSTACLE_DISTANCE "
    "(PX4's collision-prevention input, e.g. a 360-degree lidar driver, or a companion "
    "computer's lidar); not arming"
)
_UNHEALTHY_IGNORED = mavlink.MAV_SYS_STATUS_PREARM_CHECK | mavlink.MAV_SYS_STATUS_LOGGING


class FlyError(MavlinkError):
    """The vehicle cannot fly the policy (said before arming where it can be)."""


@dataclass
class FlyConfig:
    """What ``fly`` flies and how; ``None`` takes the mission's value."""

    policy: str
    endpoint: str
    mission: str = "e2"
    lockstep: bool = False
    altitude_m: float | None = None
    max_speed_mps: float | None = None
    survivor_geo: tuple[float, float] | None = None
    survivor_ne: tuple[float, float] | None = None
    area_centre: tuple[float, float] | None = None
    finish: str = "hold"
    on_interrupt: str = "hold"
    max_time_s: float | None = None
    fence_margin_m: float = 2.0
    standoff_m: float = 3.0
    min_clearance_m: float = 0.6
    stale_s: float = 0.5
    min_battery: float = 0.3
    connect_timeout_s: float = 30.0
    survivor_component: int = SURVIVOR_COMPONENT
    obstacle_component: int | None = None
    max_turn_deg: float = 45.0
