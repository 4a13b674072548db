"""Telemetry messages: each stream's message, built once and refilled from the simulator.

``TelemetryMessages`` (a part of ``telemetry.TelemetryStreams``) fills and sends one
message per stream (HEARTBEAT, SYS_STATUS, ..., LOCAL_POSITION_NED) from what a
``VehicleView`` shows: the simulator, the commander, the failures, the geofence and
the geodetic origin. Times are the simulator clock.
"""

from __future__ import annotations

import math
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from sar_common.mavlink_wire import PacketScanner

from ..frames import LocalFrame, enu_to_ned, euler_enu_to_ned, flu_to_frd
from ..sim import Simulator
from .commander import Commander
from .failures import Failures
from .flavour import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED, Flavour
from .geo import GeoOrigin
from .geofence import Geofence
from .vehicle_config import VehicleConfig


class VehicleView(Protocol):
    """What the telemetry reports on: the vehicle's parts and state, read-only."""

    cfg: VehicleConfig
    sim: Simulator
    flavour: Flavour
    autopilot: Commander
    failures: Failures
    fence: Geofence
    decoder: PacketScanner
    geo: GeoOrigin
    load_permille: float

    @property
    def frame(self) -> LocalFrame: ...

    @property
    def max_rotor_speed(self) -> float: ...

    def send(self, msg: mavlink.MAVLink_message, component: int = ...) -> None: ...


UINT8_MAX = 0xFF
UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF
_TWO_PI = 2.0 * math.pi

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_PROXIMITY
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)
"""What the vehicle has: IMU, compass, barometer, GPS, the lidar (PROXIMITY), estimator, battery."""
CONTROLLERS = (
    mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
BATTERY = mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
GEOFENCE = mavlink.MAV_SYS_STATUS_GEOFENCE
PROXIMITY = mavlink.MAV_SYS_STATUS_SENSOR_PROXIMITY
GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS
MOTOR_OUTPUTS = mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
RC_RECEIVER = mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
"""The mission area is a geofence: unhealthy while the vehicle is outside it."""

FOLLOW_TARGET_POS = 1
FOLLOW_TARGET_VEL = 2
SURVIVOR_ENABLED = 1
SURVIVOR_FLEEING = 2
SURVIVOR_FAILED = 4


def _int(v: float, lo: int, hi: int, nan: int = 0) -> int:
    """Round into an integer field's range (NaN -> ``nan``)."""
    if math.isnan(v):
        return nan
    if v <= lo:
        return lo
    if v >= hi:
        return hi
    return int(round(v))


class TelemetryMessages:
    """The pre-built message of every stream and how each is filled and sent.

    ``absent`` names the optional streams the vehicle does not have (SYS_STATUS leaves
    their sensors out)."""

    def __init__(self, vehicle: VehicleView, absent: frozenset[str]) -> None:
        self.v = vehicle
        self.absent = absent
        f = vehicle.flavour
        self._heartbeat = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, f.autopilot, 0, 0, 0, 3
        )
        self._sys_status = mavlink.MAVLink_sys_status_message(*([0] * 13))
        self._ext_state = mavlink.MAVLink_extended_sys_state_message(
            mavlink.MAV_VTOL_STATE_UNDEFINED, 0
        )
        self._gps_raw = mavlink.MAVLink_gps_raw_int_message(
            0, mavlink.GPS_FIX_TYPE_3D_FIX, 0, 0, 0, 100, 100, 0, 0, 12, 0, 300, 500, 100, 0, 0
        )
        self._vfr_hud = mavlink.MAVLink_vfr_hud_message(0.0, 0.0, 0, 0, 0.0, 0.0)
        self._home = mavlink.MAVLink_home_position_message(
            0, 0, 0, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0
        )
        self._origin = mavlink.MAVLink_gps_global_origin_message(0, 0, 0, 0)
        self._battery = mavlink.MAVLink_battery_status_message(
            0,
            mavlink.MAV_BATTERY_FUNCTION_ALL,
            mavlink.MAV_BATTERY_TYPE_LIPO,
            INT16_MAX,
            [UINT16_MAX] * 10,
            -1,
            -1,
            -1,
            -1,
            0,
            mavlink.MAV_BATTERY_CHARGE_STATE_OK,
            [0, 0, 0, 0],
            mavlink.MAV_BATTERY_MODE_UNKNOWN,
            0,
        )
        self._attitude = mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._global = mavlink.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0)
        self._local = mavlink.MAVLink_local_position_ned_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._obstacle = mavlink.MAVLink_obstacle_distance_message(
            0,
            mavlink.MAV_DISTANCE_SENSOR_LASER,
            [UINT16_MAX] * 72,
            0,
            vehicle.cfg.limits.min_obstacle_distance_cm,
            0,
            0.0,
            0.0,
            mavlink.MAV_FRAME_BODY_FRD,
        )
        self._obstacle_key: tuple = ()
        self._follow = mavlink.MAVLink_follow_target_message(
            0,
            FOLLOW_TARGET_POS | FOLLOW_TARGET_VEL,
            0,
            0,
            0.0,
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            0,
        )
        rc = f.rc.channels if f.rc is not None else ()
        pwm = [*rc, *([UINT16_MAX] * (18 - len(rc)))]
        self._rc = mavlink.MAVLink_rc_channels_message(0, len(rc), *pwm, UINT8_MAX)

    # -- builders ---------------------------------------------------------------------------
    def send_heartbeat(self) -> None:
        ap = self.v.autopilot
        m = self._heartbeat
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | ap.mode.base_flags
        if ap.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        m.base_mode = base
        m.custom_mode = ap.mode.custom_mode
        m.system_status = ap.system_status
        self.v.send(m)

    def send_sys_status(self) -> None:
        v = self.v
        ap = v.autopilot
        bat = v.sim.state.battery
        sensors = SENSORS & ~PROXIMITY if "OBSTACLE_DISTANCE" in self.absent else SENSORS
        if v.flavour.rc is not None:
            sensors |= RC_RECEIVER
        present = sensors | CONTROLLERS | PREARM | GEOFENCE
        enabled = sensors | PREARM | GEOFENCE | (CONTROLLERS if ap.armed else 0)
        health = sensors | CONTROLLERS | GEOFENCE
        if bat.remaining <= 0.0:
            health &= ~BATTERY
        x, y, _ = v.sim.state.position
        xmin, xmax, ymin, ymax = v.sim.layout.area
        if not (xmin <= x <= xmax and ymin <= y <= ymax) or v.fence.breached:
            health &= ~GEOFENCE
        faults = v.failures
        if faults.gps == "off":
            health &= ~GPS
        if faults.lidar == "off":
            health &= ~PROXIMITY
        if min(faults.motors) == 0.0:
            health &= ~MOTOR_OUTPUTS
        if not ap.arm_check():
            health |= PREARM
        m = self._sys_status
        m.onboard_control_sensors_present = present
        m.onboard_control_sensors_enabled = enabled
        m.onboard_control_sensors_health = health
        m.load = _int(v.load_permille, 0, 1000)
        m.voltage_battery = _int(bat.voltage_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX)
        m.current_battery = _int(bat.current_a * 100.0, -1, INT16_MAX, -1)
        m.battery_remaining = _int(bat.remaining * 100.0, 0, 100, -1)
        d = v.decoder
        m.errors_comm = _int(d.bad_crc + d.garbage_bytes, 0, UINT16_MAX)
        v.send(m)

    def send_extended_sys_state(self) -> None:
        self._ext_state.landed_state = self.v.autopilot.landed_state
        self.v.send(self._ext_state)

    def send_gps_raw_int(self) -> None:
        v = self.v
        st = v.sim.state
        n, e, d, vn, ve, _ = self._position(st)
        m = self._gps_raw
        m.time_usec = _int(st.time_s * 1e6, 0, 2**63)
        off = v.failures.gps == "off"
        m.fix_type = mavlink.GPS_FIX_TYPE_NO_FIX if off else mavlink.GPS_FIX_TYPE_3D_FIX
        m.satellites_visible = 0 if off else 12
        m.lat, m.lon = v.geo.to_global_e7(n, e)
        m.alt = _int((v.geo.alt_m - d) * 1000.0, -(2**31), 2**31 - 1)
        m.vel = _int(math.hypot(vn, ve) * 100.0, 0, UINT16_MAX - 1, UINT16_MAX)
        cog = math.atan2(ve, vn) % _TWO_PI
        m.cog = _int(math.degrees(cog) * 100.0, 0, 35999, UINT16_MAX)
        v.send(m)

    def send_vfr_hud(self) -> None:
        v = self.v
        st = v.sim.state
        m = self._vfr_hud
        m.groundspeed = m.airspeed = st.horizontal_speed
        yaw = euler_enu_to_ned(*st.euler)[2] % _TWO_PI
        m.heading = _int(math.degrees(yaw), 0, 359)
        w_max = v.max_rotor_speed
        if st.armed and w_max > 0:
            mean = sum(st.rotor_speeds) / 4.0
            m.throttle = _int(100.0 * mean / w_max, 0, 100)
        else:
            m.throttle = 0
        m.alt = v.geo.alt_m + st.position[2]
        m.climb = st.velocity[2]
        v.send(m)

    def send_home_position(self) -> None:
        v = self.v
        n, e, d = v.autopilot.home_ned
        m = self._home
        m.latitude, m.longitude = v.geo.to_global_e7(n, e)
        m.altitude = _int((v.geo.alt_m - d) * 1000.0, -(2**31), 2**31 - 1)
        m.x, m.y, m.z = n, e, d
        m.time_usec = _int(v.sim.state.time_s * 1e6, 0, 2**63)
        v.send(m)

    def send_gps_global_origin(self) -> None:
        v = self.v
        m = self._origin
        m.latitude, m.longitude, m.altitude = v.geo.lat_e7, v.geo.lon_e7, v.geo.alt_mm
        m.time_usec = _int(v.sim.state.time_s * 1e6, 0, 2**63)
        v.send(m)

    def send_battery_status(self) -> None:
        v = self.v
        bat = v.sim.state.battery
        m = self._battery
        mv = _int(bat.voltage_v * 1000.0, 0, 2 * (UINT16_MAX - 1), UINT16_MAX)
        cells = m.voltages
        if mv > UINT16_MAX - 1:
            cells[0], cells[1] = UINT16_MAX - 1, mv - (UINT16_MAX - 1)
        else:
            cells[0], cells[1] = mv, UINT16_MAX
        m.current_battery = _int(bat.current_a * 100.0, -1, INT16_MAX, -1)
        volts = bat.voltage_v if bat.voltage_v > 1.0 else 1.0
        m.current_consumed = _int(bat.energy_used_j / volts / 3.6, 0, 2**31 - 1, -1)
        m.energy_consumed = _int(bat.energy_used_j / 100.0, 0, 2**31 - 1, -1)
        m.battery_remaining = _int(bat.remaining * 100.0, 0, 100, -1)
        left_j = bat.remaining * bat.capacity_j
        m.time_remaining = _int(left_j / bat.power_w, 0, 2**31 - 1) if bat.power_w > 0 else 0
        r = bat.remaining
        if r <= 0.0:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_FAILED
        elif r <= 0.05:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
        elif r <= 0.07:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
        elif r <= 0.15:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
        else:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_OK
        m.charge_state = state
        v.send(m)

    def send_attitude(self) -> None:
        st = self.v.sim.state
        m = self._attitude
        m.time_boot_ms = _int(st.time_s * 1000.0, 0, 2**32 - 1)
        m.roll, m.pitch, m.yaw = euler_enu_to_ned(*st.euler)
        m.rollspeed, m.pitchspeed, m.yawspeed = flu_to_frd(*st.body_rates)
        self.v.send(m)

    def _position(self, st) -> tuple[float, ...]:
        """North, east, down and NED velocity as reported: the truth, or a GPS failure's."""
        v = self.v
        if v.failures.position_fault:
            return v.failures.position(st)
        return (*v.frame.ned(*st.position), *enu_to_ned(*st.velocity))

    def send_global_position_int(self) -> None:
        v = self.v
        st = v.sim.state
        n, e, d, vn, ve, vd = self._position(st)
        m = self._global
        m.time_boot_ms = _int(st.time_s * 1000.0, 0, 2**32 - 1)
        m.lat, m.lon = v.geo.to_global_e7(n, e)
        m.alt = _int((v.geo.alt_m - d) * 1000.0, -(2**31), 2**31 - 1)
        m.relative_alt = _int((v.autopilot.home_ned[2] - d) * 1000.0, -(2**31), 2**31 - 1)
        m.vx = _int(vn * 100.0, -INT16_MAX, INT16_MAX)
        m.vy = _int(ve * 100.0, -INT16_MAX, INT16_MAX)
        m.vz = _int(vd * 100.0, -INT16_MAX, INT16_MAX)
        yaw = euler_enu_to_ned(*st.euler)[2] % _TWO_PI
        m.hdg = _int(math.degrees(yaw) * 100.0, 0, 35999, UINT16_MAX)
        v.send(m)

    def send_local_position_ned(self) -> None:
        st = self.v.sim.state
        m = self._local
        m.time_boot_ms = _int(st.time_s * 1000.0, 0, 2**32 - 1)
        if self.v.failures.position_fault:
            m.x, m.y, m.z, m.vx, m.vy, m.vz = self.v.failures.position(st)
        else:
            m.x, m.y, m.z = self.v.frame.ned(*st.position)
            m.vx, m.vy, m.vz = enu_to_ned(*st.velocity)
        self.v.send(m)

    def send_obstacle_distance(self) -> None:
        scan = self.v.sim.state.lidar
        faults = self.v.failures
        if faults.lidar != "ok":
            scan = faults.scan(scan)
            if scan is None:
                return  # the sensor is off: no message, as from a dead driver
        m = self._obstacle
        ranges = scan.ranges_m
        n = len(ranges)
        key = (n, scan.angle_increment_rad, scan.range_max_m)
        if key != self._obstacle_key:
            self._configure_obstacle(n, scan.angle_increment_rad, scan.range_max_m)
            self._obstacle_key = key
        group = self._obstacle_group
        if group > 1:
            ranges = [min(ranges[i : i + group]) for i in range(0, n, group)]
        r_max = self._obstacle_range_m
        none_seen = m.max_distance + 1
        lo = m.min_distance
        m.distances[: len(ranges)] = [
            UINT16_MAX
            if math.isnan(r)
            else (none_seen if r >= r_max else (cm if (cm := int(r * 100.0 + 0.5)) > lo else lo))
            for r in ranges
        ]
        m.time_usec = _int(scan.time_s * 1e6, 0, 2**63)
        self.v.send(m)

    def _configure_obstacle(self, n: int, increment_rad: float, range_max_m: float) -> None:
        m = self._obstacle
        group = max(1, -(-n // 72))
        self._obstacle_group = group
        inc_deg = math.degrees(increment_rad) * group
        m.increment = _int(inc_deg, 1, 255)
        m.increment_f = inc_deg
        m.angle_offset = 0.0
        m.max_distance = _int(range_max_m * 100.0, m.min_distance + 1, UINT16_MAX - 2)
        self._obstacle_range_m = range_max_m
        m.distances = [UINT16_MAX] * 72

    def send_follow_target(self) -> None:
        v = self.v
        if v.sim.mission.human.hidden:
            return  # a search mission: the agent finds the survivor with its camera
        st = v.sim.state
        sv = st.survivor
        n, e, d = v.frame.ned(*sv.position)
        m = self._follow
        m.timestamp = _int(st.time_s * 1000.0, 0, 2**63)
        m.lat, m.lon = v.geo.to_global_e7(n, e)
        m.alt = v.geo.alt_m - d
        m.vel[0], m.vel[1], m.vel[2] = enu_to_ned(*sv.velocity)
        m.custom_state = (
            (SURVIVOR_ENABLED if sv.enabled else 0)
            | (SURVIVOR_FLEEING if sv.fleeing else 0)
            | (SURVIVOR_FAILED if sv.failed else 0)
        )
        v.send(m, v.cfg.survivor_component)

    def send_rc_channels(self) -> None:
        """The simulated RC at rest (``Flavour.rc``); rssi unknown."""
        m = self._rc
        m.time_boot_ms = _int(self.v.sim.state.time_s * 1000.0, 0, 2**32 - 1)
        self.v.send(m)
