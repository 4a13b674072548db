"""The telemetry snapshot and the decoding of MAVLink messages into it.

Everything is NED as MAVLink sends it (x north, y east, z down), SI units,
angles in radians, yaw clockwise from north. The agent side stays in NED.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, fields
from operator import attrgetter

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_modes import Autopilot, mode_name

NAN = math.nan
INF = math.inf
NAN3 = (NAN, NAN, NAN)
UINT16_MAX = 0xFFFF

MAV_FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL
MAV_FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
MAV_FRAME_BODY_NED = mavlink.MAV_FRAME_BODY_NED
MAV_FRAME_BODY_FRD = mavlink.MAV_FRAME_BODY_FRD
_BODY_FRAMES = frozenset({MAV_FRAME_BODY_NED, MAV_FRAME_BODY_FRD})

MAV_LANDED_STATE_UNDEFINED = mavlink.MAV_LANDED_STATE_UNDEFINED
MAV_LANDED_STATE_ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
MAV_LANDED_STATE_IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
MAV_LANDED_STATE_TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
MAV_LANDED_STATE_LANDING = mavlink.MAV_LANDED_STATE_LANDING

MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED

MSG_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
MSG_SYS_STATUS = mavlink.MAVLINK_MSG_ID_SYS_STATUS
MSG_ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
MSG_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_GLOBAL_POSITION_INT = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_GPS_GLOBAL_ORIGIN = mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
MSG_FOLLOW_TARGET = mavlink.MAVLINK_MSG_ID_FOLLOW_TARGET
MSG_BATTERY_STATUS = mavlink.MAVLINK_MSG_ID_BATTERY_STATUS
MSG_HOME_POSITION = mavlink.MAVLINK_MSG_ID_HOME_POSITION
MSG_EXTENDED_SYS_STATE = mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_OBSTACLE_DISTANCE = mavlink.MAVLINK_MSG_ID_OBSTACLE_DISTANCE


@dataclass(slots=True)
class Telemetry:
    """Latest known vehicle state. NaN (or empty) means not received yet.

    ``survivor_position_ned`` comes from the survivor's FOLLOW_TARGET
    (latitude, longitude, altitude AMSL) mapped into the local frame about
    the GPS_GLOBAL_ORIGIN (``geo_to_ned``); it stays NaN until both are known.

    ``lidar_ranges_m`` holds one range per beam: ``inf`` where the beam saw
    nothing up to ``lidar_max_m``, NaN where the beam is unknown. Beam ``i``
    points ``lidar_angles_rad[i]`` clockwise from the reference of
    ``lidar_frame`` (MAV_FRAME_BODY_FRD: the vehicle's nose; MAV_FRAME_GLOBAL
    or MAV_FRAME_LOCAL_NED: north); ``lidar_bearings_ned()`` gives them from north.
    """

    time_boot_ms: int = 0
    position_ned: tuple[float, float, float] = NAN3
    velocity_ned: tuple[float, float, float] = NAN3
    attitude: tuple[float, float, float] = NAN3
    body_rates: tuple[float, float, float] = NAN3
    lat_deg: float = NAN
    lon_deg: float = NAN
    alt_amsl_m: float = NAN
    relative_alt_m: float = NAN
    home_alt_amsl_m: float = NAN
    home_lat_deg: float = NAN
    home_lon_deg: float = NAN
    home_position_ned: tuple[float, float, float] = NAN3
    battery_remaining: float = NAN
    battery_voltage_v: float = NAN
    battery_current_a: float = NAN
    landed_state: int = MAV_LANDED_STATE_UNDEFINED
    armed: bool = False
    base_mode: int = 0
    custom_mode: int = 0
    mode: str = ""
    system_status: int = 0
    lidar_ranges_m: tuple[float, ...] = ()
    lidar_angles_rad: tuple[float, ...] = ()
    lidar_frame: int = MAV_FRAME_BODY_FRD
    lidar_min_m: float = NAN
    lidar_max_m: float = NAN
    lidar_time_usec: int = 0
    origin_lat_deg: float = NAN
    origin_lon_deg: float = NAN
    origin_alt_m: float = NAN
    survivor_lat_deg: float = NAN
    survivor_lon_deg: float = NAN
    survivor_alt_m: float = NAN
    survivor_position_ned: tuple[float, float, float] = NAN3
    survivor_velocity_ned: tuple[float, float, float] = NAN3
    survivor_time_boot_ms: int = 0
    heartbeats: int = field(default=0, compare=False)
    messages: int = field(default=0, compare=False)

    @property
    def time_s(self) -> float:
        """Vehicle (simulation) time from ``time_boot_ms``, in seconds."""
        return self.time_boot_ms * 1e-3

    @property
    def yaw(self) -> float:
        """Heading, radians clockwise from north."""
        return self.attitude[2]

    @property
    def in_air(self) -> bool:
        """Landed state says airborne (in air, taking off or landing)."""
        return self.landed_state in (
            MAV_LANDED_STATE_IN_AIR,
            MAV_LANDED_STATE_TAKEOFF,
            MAV_LANDED_STATE_LANDING,
        )

    @property
    def on_ground(self) -> bool:
        return self.landed_state == MAV_LANDED_STATE_ON_GROUND

    @property
    def altitude_m(self) -> float:
        """Height above the local origin (``-down``)."""
        return -self.position_ned[2]

    @property
    def horizontal_speed(self) -> float:
        return math.hypot(self.velocity_ned[0], self.velocity_ned[1])

    @property
    def survivor_known(self) -> bool:
        return not math.isnan(self.survivor_position_ned[0])

    def survivor_offset_ned(self) -> tuple[float, float, float]:
        """Survivor minus vehicle position, NED."""
        s, p = self.survivor_position_ned, self.position_ned
        return s[0] - p[0], s[1] - p[1], s[2] - p[2]

    def survivor_distance_m(self, horizontal: bool = True) -> float:
        """Distance to the survivor (horizontal by default)."""
        dn, de, dd = self.survivor_offset_ned()
        return math.hypot(dn, de) if horizontal else math.sqrt(dn * dn + de * de + dd * dd)

    def lidar_bearings_ned(self) -> tuple[float, ...]:
        """Beam directions in radians clockwise from north."""
        if self.lidar_frame in _BODY_FRAMES:
            yaw = self.attitude[2]
            return tuple(a + yaw for a in self.lidar_angles_rad)
        return self.lidar_angles_rad

    def lidar_min_range_m(self) -> float:
        """Closest valid return, ``inf`` when nothing was seen."""
        best = INF
        for r in self.lidar_ranges_m:
            if r < best:
                best = r
        return best

    def copy(self) -> Telemetry:
        """A snapshot that later messages do not change (a shallow copy)."""
        if type(self) is Telemetry:
            return Telemetry(*_field_values(self))
        return copy.copy(self)


_field_values = attrgetter(*(f.name for f in fields(Telemetry)))


EARTH_RADIUS_M = 6378137.0


def geo_to_ned(
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    origin_lat_deg: float,
    origin_lon_deg: float,
    origin_alt_m: float,
) -> tuple[float, float, float]:
    """Latitude, longitude, altitude AMSL -> local NED about an origin (flat earth).

    Equirectangular about the origin with the WGS-84 equatorial radius: over a
    few hundred metres it is exact to well under a millimetre per metre.
    """
    deg_per_m_lat = math.degrees(1.0 / EARTH_RADIUS_M)
    deg_per_m_lon = math.degrees(1.0 / (EARTH_RADIUS_M * math.cos(math.radians(origin_lat_deg))))
    return (
        (lat_deg - origin_lat_deg) / deg_per_m_lat,
        (lon_deg - origin_lon_deg) / deg_per_m_lon,
        origin_alt_m - alt_m,
    )


def obstacle_ranges(
    distances: list[int] | tuple[int, ...], max_distance_cm: int
) -> tuple[float, ...]:
    """Ranges (m) of OBSTACLE_DISTANCE.distances: ``max_distance + 1`` means nothing seen
    (``inf``), ``UINT16_MAX`` an unknown beam (NaN); trailing unknown beams are dropped."""
    n = len(distances)
    while n and distances[n - 1] == UINT16_MAX:
        n -= 1
    none_seen = max_distance_cm + 1
    return tuple(
        [INF if d == none_seen else (NAN if d == UINT16_MAX else d * 0.01) for d in distances[:n]]
    )


def beam_angles(
    n: int, increment_deg: int, increment_f_deg: float, angle_offset_deg: float
) -> tuple[float, ...]:
    """Angles (rad, clockwise) of ``n`` OBSTACLE_DISTANCE beams; ``increment_f`` wins when
    non-zero."""
    inc = increment_f_deg if increment_f_deg else float(increment_deg)
    return tuple(math.radians(angle_offset_deg + i * inc) for i in range(n))


def decode_obstacle_distance(
    distances: list[int] | tuple[int, ...],
    increment_deg: int,
    increment_f_deg: float,
    angle_offset_deg: float,
    max_distance_cm: int,
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Ranges (m) and beam angles (rad, clockwise) of an OBSTACLE_DISTANCE message, as
    ``TelemetryDecoder`` folds them in (``obstacle_ranges``, ``beam_angles``)."""
    ranges = obstacle_ranges(distances, max_distance_cm)
    return ranges, beam_angles(len(ranges), increment_deg, increment_f_deg, angle_offset_deg)


class TelemetryDecoder:
    """Folds MAVLink messages from one vehicle into a ``Telemetry``.

    ``survivor_component`` names the component whose FOLLOW_TARGET is the
    survivor's position and velocity (``None``: no survivor stream);
    ``obstacle_component`` another component (a companion computer's lidar)
    whose OBSTACLE_DISTANCE is taken too.
    """

    def __init__(
        self,
        target_system: int,
        autopilot_component: int = 1,
        autopilot: Autopilot = Autopilot.PX4,
        survivor_component: int | None = None,
        obstacle_component: int | None = None,
    ) -> None:
        self.telemetry = Telemetry()
        self.obstacle_component = obstacle_component
        self.target_system = target_system
        self.autopilot_component = autopilot_component
        self.autopilot = autopilot
        self.survivor_component = survivor_component
        self._lidar_key: tuple = ()
        self._lidar_angles: tuple[float, ...] = ()
        self._handlers = {
            MSG_HEARTBEAT: self._heartbeat,
            MSG_SYS_STATUS: self._sys_status,
            MSG_ATTITUDE: self._attitude,
            MSG_LOCAL_POSITION_NED: self._local_position,
            MSG_GLOBAL_POSITION_INT: self._global_position,
            MSG_GPS_GLOBAL_ORIGIN: self._gps_global_origin,
            MSG_BATTERY_STATUS: self._battery_status,
            MSG_HOME_POSITION: self._home_position,
            MSG_EXTENDED_SYS_STATE: self._extended_sys_state,
            MSG_OBSTACLE_DISTANCE: self._obstacle_distance,
        }

    def handle(self, msg) -> bool:
        """Fold one message in; False when it is not from this vehicle's autopilot or survivor."""
        hdr = msg._header
        if hdr.srcSystem != self.target_system:
            return False
        comp = hdr.srcComponent
        if comp != self.autopilot_component:
            if comp == self.survivor_component and hdr.msgId == MSG_FOLLOW_TARGET:
                self._follow_target(msg)
                return True
            if comp == self.obstacle_component and hdr.msgId == MSG_OBSTACLE_DISTANCE:
                self._obstacle_distance(msg)
                return True
            return False
        handler = self._handlers.get(hdr.msgId)
        if handler is None:
            return False
        handler(msg)
        self.telemetry.messages += 1
        return True

    def _heartbeat(self, msg) -> None:
        t = self.telemetry
        t.base_mode = msg.base_mode
        t.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        if msg.custom_mode != t.custom_mode or not t.mode:
            t.mode = mode_name(self.autopilot, msg.custom_mode)
        t.custom_mode = msg.custom_mode
        t.system_status = msg.system_status
        t.heartbeats += 1

    def _sys_status(self, msg) -> None:
        t = self.telemetry
        if msg.battery_remaining >= 0:
            t.battery_remaining = msg.battery_remaining * 0.01
        if msg.voltage_battery != UINT16_MAX:
            t.battery_voltage_v = msg.voltage_battery * 1e-3
        if msg.current_battery >= 0:
            t.battery_current_a = msg.current_battery * 1e-2

    def _battery_status(self, msg) -> None:
        t = self.telemetry
        if msg.battery_remaining >= 0:
            t.battery_remaining = msg.battery_remaining * 0.01
        if msg.current_battery >= 0:
            t.battery_current_a = msg.current_battery * 1e-2

    def _attitude(self, msg) -> None:
        t = self.telemetry
        t.attitude = (msg.roll, msg.pitch, msg.yaw)
        t.body_rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        t.time_boot_ms = msg.time_boot_ms

    def _local_position(self, msg) -> None:
        t = self.telemetry
        t.position_ned = (msg.x, msg.y, msg.z)
        t.velocity_ned = (msg.vx, msg.vy, msg.vz)
        t.time_boot_ms = msg.time_boot_ms

    def _global_position(self, msg) -> None:
        t = self.telemetry
        t.lat_deg = msg.lat * 1e-7
        t.lon_deg = msg.lon * 1e-7
        t.alt_amsl_m = msg.alt * 1e-3
        t.relative_alt_m = msg.relative_alt * 1e-3
        t.home_alt_amsl_m = (msg.alt - msg.relative_alt) * 1e-3

    def _gps_global_origin(self, msg) -> None:
        t = self.telemetry
        t.origin_lat_deg = msg.latitude * 1e-7
        t.origin_lon_deg = msg.longitude * 1e-7
        t.origin_alt_m = msg.altitude * 1e-3
        if not math.isnan(t.survivor_lat_deg):
            self._survivor_to_ned()

    def _follow_target(self, msg) -> None:
        t = self.telemetry
        t.survivor_lat_deg = msg.lat * 1e-7
        t.survivor_lon_deg = msg.lon * 1e-7
        t.survivor_alt_m = msg.alt
        v = msg.vel
        t.survivor_velocity_ned = (v[0], v[1], v[2])
        t.survivor_time_boot_ms = msg.timestamp
        if not math.isnan(t.origin_lat_deg):
            self._survivor_to_ned()

    def _survivor_to_ned(self) -> None:
        t = self.telemetry
        t.survivor_position_ned = geo_to_ned(
            t.survivor_lat_deg,
            t.survivor_lon_deg,
            t.survivor_alt_m,
            t.origin_lat_deg,
            t.origin_lon_deg,
            t.origin_alt_m,
        )

    def _home_position(self, msg) -> None:
        t = self.telemetry
        t.home_alt_amsl_m = msg.altitude * 1e-3
        t.home_lat_deg = msg.latitude * 1e-7
        t.home_lon_deg = msg.longitude * 1e-7
        t.home_position_ned = (msg.x, msg.y, msg.z)

    def _extended_sys_state(self, msg) -> None:
        self.telemetry.landed_state = msg.landed_state

    def _obstacle_distance(self, msg) -> None:
        t = self.telemetry
        ranges = obstacle_ranges(msg.distances, msg.max_distance)
        t.lidar_ranges_m = ranges
        key = (len(ranges), msg.increment, msg.increment_f, msg.angle_offset)
        if key != self._lidar_key:
            self._lidar_angles = beam_angles(*key)
            self._lidar_key = key
        t.lidar_angles_rad = self._lidar_angles
        t.lidar_frame = msg.frame
        t.lidar_min_m = msg.min_distance * 0.01
        t.lidar_max_m = msg.max_distance * 0.01
        t.lidar_time_usec = msg.time_usec
