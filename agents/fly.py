"""``uav-sar-agent fly``: fly a trained policy on any MAVLink multicopter, on telemetry alone.

Connect, wait until the vehicle is healthy, ask for the streams the policy
needs and measure them, find the survivor (FOLLOW_TARGET or the operator) and
the mission area (the frame the policy was trained in), arm, take off to the
mission altitude, enter OFFBOARD (GUIDED on ArduCopter) and fly the policy at
its control rate until it arrives beside the survivor; then hold (or land /
return). Nothing here needs the simulator's world-control component. The agent
holds the vehicle itself when a stream goes stale, when the vehicle would leave
the mission area, when its altitude or speed leaves the limits, when time runs
out, and on SIGINT / SIGTERM (or returns to launch, with a flag).

Exit status: 0 arrived, 1 refused or failed (a MAVLink or vehicle error), 2 bad
arguments, 3 flown but not arrived (held for a limit or a stale stream, or the
vehicle left OFFBOARD), 130 / 143 interrupted by SIGINT / SIGTERM (held).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from .mavlink_client import (
    ConditionTimeout,
    MavlinkClient,
    MavlinkError,
    VelocitySetpoint,
)
from .mavlink_modes import Autopilot
from .mission_info import MissionInfo, load_mission_info
from .observation import observation_size, observe
from .streams import StreamNeed, StreamWatch
from .telemetry import EARTH_RADIUS_M, Telemetry, geo_to_ned

EXIT_ARRIVED = 0
EXIT_FAILED = 1
EXIT_NOT_ARRIVED = 3
SURVIVOR_COMPONENT = mavlink.MAV_COMP_ID_USER2
FENCE_DECEL_MPS2 = 5.0
"""Braking assumed by the agent's geofence: the stopping point v^2 / 2a must stay inside."""
ALTITUDE_TOLERANCE_M = 3.0
SPEED_TOLERANCE_MPS = 5.0
LOCKSTEP_STEP_TIMEOUT_S = 10.0
"""A lockstep simulator on a loaded machine may take seconds for a step; no vehicle is at risk."""
STANDOFF_TIME_S = 10.0
"""At most this long (vehicle time) to reach the standoff point before holding."""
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


@dataclass(frozen=True)
class AreaFrame:
    """The mission area in the vehicle's local NED frame, and geodetic -> local.

    ``ref_*`` is a point known both geodetically and locally (the local origin
    from GPS_GLOBAL_ORIGIN, or home from HOME_POSITION); ``centre_ne`` the
    centre of the area, local NED; ``source`` says where the centre came from.
    """

    ref_lat_deg: float
    ref_lon_deg: float
    ref_ne: tuple[float, float]
    centre_ne: tuple[float, float]
    half_size_m: tuple[float, float]
    source: str

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = geo_to_ned(lat_deg, lon_deg, 0.0, self.ref_lat_deg, self.ref_lon_deg, 0.0)
        return n + self.ref_ne[0], e + self.ref_ne[1]

    def to_geo(self, n: float, e: float) -> tuple[float, float]:
        """Local NED north, east -> latitude, longitude (the inverse of ``to_local``)."""
        lat = self.ref_lat_deg + math.degrees((n - self.ref_ne[0]) / EARTH_RADIUS_M)
        r_lon = EARTH_RADIUS_M * math.cos(math.radians(self.ref_lat_deg))
        return lat, self.ref_lon_deg + math.degrees((e - self.ref_ne[1]) / r_lon)

    def to_area(self, n: float, e: float) -> tuple[float, float]:
        return n - self.centre_ne[0], e - self.centre_ne[1]

    def inside(self, n: float, e: float, margin_m: float = 0.0) -> bool:
        an, ae = self.to_area(n, e)
        hn, he = self.half_size_m[1], self.half_size_m[0]
        return abs(an) <= hn - margin_m and abs(ae) <= he - margin_m


def area_frame(
    t: Telemetry, half_size_m: tuple[float, float], centre: tuple[float, float] | None
) -> AreaFrame:
    """The area about ``centre`` (lat, lon), or GPS_GLOBAL_ORIGIN, or HOME_POSITION."""
    if math.isfinite(t.origin_lat_deg):
        ref = (t.origin_lat_deg, t.origin_lon_deg, (0.0, 0.0))
        default = ((0.0, 0.0), "GPS_GLOBAL_ORIGIN")
    elif math.isfinite(t.home_lat_deg) and math.isfinite(t.home_position_ned[0]):
        home_ne = (t.home_position_ned[0], t.home_position_ned[1])
        ref = (t.home_lat_deg, t.home_lon_deg, home_ne)
        default = (home_ne, "HOME_POSITION (the vehicle sent no GPS_GLOBAL_ORIGIN)")
    else:
        raise FlyError(
            "the vehicle sent neither GPS_GLOBAL_ORIGIN nor HOME_POSITION: "
            "no geodetic frame for the mission area and the survivor"
        )
    frame = AreaFrame(ref[0], ref[1], ref[2], default[0], half_size_m, default[1])
    if centre is None:
        return frame
    c = frame.to_local(*centre)
    return AreaFrame(
        ref[0], ref[1], ref[2], c, half_size_m, f"--area-centre {centre[0]:.7f},{centre[1]:.7f}"
    )


def policy_ranges(t: Telemetry, info: MissionInfo) -> tuple[np.ndarray, int]:
    """The lidar as the policy was trained on it: ``info.lidar_beams`` sectors from the nose,
    clockwise, each the nearest return in it (m, nothing seen = the lidar range).

    A sensor with the same beams is taken as it is; any other layout (other
    spacing, offset or a north-referenced frame) is binned into the sectors.
    Returns the ranges and the number of sectors no valid beam covered.
    """
    n = info.lidar_beams
    rmax = info.lidar_range_m
    r = np.asarray(t.lidar_ranges_m, dtype=np.float64)
    if r.size == 0:
        return np.full(n, rmax), n
    spacing = 2.0 * math.pi / n
    a = np.asarray(t.lidar_angles_rad, dtype=np.float64)
    if t.lidar_frame not in (mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_FRAME_BODY_NED):
        a = a - t.yaw
    k = np.round(a / spacing).astype(np.int64) % n
    exact = r.size == n and np.allclose(np.mod(a, 2.0 * math.pi), np.arange(n) * spacing)
    valid = ~np.isnan(r)
    ranges = np.full(n, np.inf)
    covered = np.zeros(n, dtype=bool)
    if exact:
        ranges = np.where(valid, r, np.inf)
        covered = valid
    else:
        np.minimum.at(ranges, k[valid], r[valid])
        covered[k[valid]] = True
    ranges = np.minimum(ranges, rmax)
    return ranges, int(n - covered.sum())


def parse_pair(text: str, option: str, what: str) -> tuple[float, float]:
    """``"49.61,6.13"`` -> (49.61, 6.13); a one-line ValueError naming the option otherwise."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"{option}: expected {what}, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{option}: expected finite numbers, got {text!r}")
    return a, b


def parse_lat_lon(text: str, option: str) -> tuple[float, float]:
    lat, lon = parse_pair(text, option, "LAT,LON in degrees")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f"{option}: latitude must be in [-90, 90], longitude in [-180, 180]")
    return lat, lon


class Flight:
    """One ``fly`` run on one connected client."""

    def __init__(self, cfg: FlyConfig, out: Callable[[str], None] = print) -> None:
        from .policy_io import load_policy

        self.cfg = cfg
        self.say = out
        self.info = load_mission_info(cfg.mission)
        info = self.info
        self.agent, self.card = load_policy(cfg.policy)
        if self.agent.obs_dim != observation_size(info):
            raise ValueError(
                f"{cfg.policy}: the policy takes {self.agent.obs_dim} observations, "
                f"mission {info.name} gives {observation_size(info)}"
            )
        self.altitude = info.altitude_m if cfg.altitude_m is None else cfg.altitude_m
        if not 1.0 <= self.altitude <= 120.0:
            raise ValueError(f"--altitude: {self.altitude:g} m is outside 1-120 m")
        self.speed_cap = info.max_speed_mps if cfg.max_speed_mps is None else cfg.max_speed_mps
        if not 0.0 < self.speed_cap <= info.max_speed_mps:
            raise ValueError(
                f"--max-speed: {self.speed_cap:g} m/s must be above 0 and at most the "
                f"mission's {info.max_speed_mps:g} m/s"
            )
        if cfg.finish not in ("hold", "land", "rtl") or cfg.on_interrupt not in ("hold", "rtl"):
            raise ValueError("finish must be hold, land or rtl; on_interrupt hold or rtl")
        if not 0.0 < cfg.standoff_m <= info.arrival_radius_m:
            raise ValueError(
                f"--standoff: {cfg.standoff_m:g} m must be above 0 and at most the "
                f"mission's safe distance {info.arrival_radius_m:g} m"
            )
        if cfg.survivor_geo is not None and cfg.survivor_ne is not None:
            raise ValueError("give the survivor once: --survivor or --survivor-ne")
        self.dt = 1.0 / info.control_hz
        self.max_time = info.max_steps * self.dt if cfg.max_time_s is None else cfg.max_time_s
        if not self.max_time > 0.0:
            raise ValueError(f"--max-time must be positive, got {self.max_time:g}")
        self.max_turn = math.radians(cfg.max_turn_deg)
        self.signal_received: int | None = None
        self.client: MavlinkClient | None = None
        self.frame: AreaFrame | None = None
        self.survivor_ne: tuple[float, float] | None = None
        self.survivor_source = ""
        self.sys_status = None
        self.airborne = False

    # -- helpers -------------------------------------------------------------------------
    def _clock(self) -> float:
        if self.cfg.lockstep:
            return self.client.live_telemetry.time_s
        return time.monotonic()

    def _needs(self) -> list[StreamNeed]:
        c = self.info.control_hz
        stale = self.cfg.stale_s
        m = mavlink
        needs = [
            StreamNeed(m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 2 * c, 0.8 * c, stale, "position"),
            StreamNeed(m.MAVLINK_MSG_ID_ATTITUDE, 2 * c, 0.8 * c, stale, "heading"),
            StreamNeed(
                m.MAVLINK_MSG_ID_OBSTACLE_DISTANCE,
                c if self.cfg.obstacle_component is None else 0.0,
                0.8 * c,
                stale,
                "the lidar",
                self.cfg.obstacle_component,
            ),
            StreamNeed(m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5.0, 1.0, None, "home altitude"),
            StreamNeed(m.MAVLINK_MSG_ID_SYS_STATUS, 2.0, 0.5, None, "health, battery"),
            StreamNeed(m.MAVLINK_MSG_ID_BATTERY_STATUS, 2.0, 0.0, None, "battery"),
            StreamNeed(m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0, 0.5, None, "landed state"),
            StreamNeed(m.MAVLINK_MSG_ID_HOME_POSITION, 0.5, 0.0, None, "home"),
            StreamNeed(m.MAVLINK_MSG_ID_HEARTBEAT, 0.0, 0.5, 3.0, "mode, armed"),
        ]
        if self.cfg.survivor_geo is None and self.cfg.survivor_ne is None:
            needs.append(
                StreamNeed(
                    m.MAVLINK_MSG_ID_FOLLOW_TARGET,
                    0.0,
                    0.0,
                    max(2.0, stale),
                    "the survivor",
                    self.cfg.survivor_component,
                )
            )
        return needs

    def _wait(
        self,
        condition: Callable[[Telemetry], bool],
        timeout_s: float,
        what: str,
        interruptible: bool = True,
    ) -> Telemetry:
        """Wait for ``condition`` (or, if ``interruptible``, a signal) for ``timeout_s``
        on the flight clock.

        In lockstep that is vehicle time (the waits step the clock), with a wall
        clock backstop; raises ``ConditionTimeout`` naming ``what``.
        """
        start = self._clock()

        def stop() -> bool:
            return interruptible and self.signal_received is not None

        t = self.client.wait_until(
            lambda t: condition(t) or stop() or self._clock() - start > timeout_s,
            timeout_s * 10.0 + 10.0,
            what,
        )
        if not condition(t) and not stop():
            raise ConditionTimeout(
                f"{what}: not reached within {timeout_s:g} s (mode {t.mode}, armed {t.armed}, "
                f"landed state {t.landed_state})"
            )
        return t

    def _on_signal(self, signum: int, frame) -> None:
        self.signal_received = signum

    # -- phases ---------------------------------------------------------------------------
    def run(self) -> int:
        cfg = self.cfg
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            with MavlinkClient(
                cfg.endpoint,
                lockstep=cfg.lockstep,
                survivor_component=cfg.survivor_component,
                obstacle_component=cfg.obstacle_component,
            ) as client:
                self.client = client
                if cfg.lockstep:
                    client.step_timeout_s = LOCKSTEP_STEP_TIMEOUT_S
                try:
                    code = self._fly()
                except MavlinkError as exc:
                    if self.signal_received is not None:
                        return self._interrupted()
                    self.say(f"fly: {exc}")
                    if self.airborne and client.telemetry.armed:
                        self._hold("after the error")
                    return EXIT_FAILED
                if code is None:
                    return self._interrupted()
                return code
        finally:
            for s, h in previous.items():
                signal.signal(s, h)

    def _fly(self) -> int | None:
        cfg, c = self.cfg, self.client
        where = c.local_address
        self.say(
            f"fly: waiting for an autopilot HEARTBEAT on {cfg.endpoint}"
            + (f" (udp port {where[1]})" if where else "")
        )
        ap = c.connect(cfg.connect_timeout_s)
        self.say(f"fly: connected to {ap.name} system {c.target_system} on {cfg.endpoint}")
        c.add_listener(mavlink.MAVLINK_MSG_ID_SYS_STATUS, self._keep_sys_status)
        watch = StreamWatch(c, self._needs(), self._clock)
        self.watch = watch
        refused = {k: v for k, v in watch.request().items() if v != "MAV_RESULT_ACCEPTED"}
        for name, result in refused.items():
            self.say(f"fly: SET_MESSAGE_INTERVAL {name}: {result} (its measured rate decides)")
        for msg_id in (
            mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION,
        ):
            c.request_message(msg_id)
        rates = watch.measure(1.0)
        if self.signal_received is not None:
            return None
        self._check_streams(watch, rates)
        self._check_health()
        self._find_frame()
        if self.signal_received is not None:
            return None
        self._find_survivor()
        t = c.telemetry
        ranges, uncovered = policy_ranges(t, self.info)
        if uncovered:
            raise FlyError(
                f"OBSTACLE_DISTANCE covers {self.info.lidar_beams - uncovered} of "
                f"{self.info.lidar_beams} sectors; {RANGE_SENSOR_NEEDED}"
            )
        if t.lidar_max_m < self.info.lidar_range_m:
            self.say(
                f"fly: warning: the range sensor reaches {t.lidar_max_m:g} m, "
                f"the policy was trained with {self.info.lidar_range_m:g} m"
            )
        self._check_start(t)
        self.say(
            f"fly: policy {cfg.policy}, mission "
            f"{self.info.name}: area {2 * self.info.half_size_m[0]:g} x "
            f"{2 * self.info.half_size_m[1]:g} m about {self.frame.source}; survivor from "
            f"{self.survivor_source}; altitude {self.altitude:g} m, "
            f"speed cap {self.speed_cap:g} m/s"
        )
        return self._takeoff_and_fly()

    def _keep_sys_status(self, msg) -> None:
        if msg._header.srcComponent == self.client.target_component:
            self.sys_status = msg

    def _check_streams(self, watch: StreamWatch, rates: dict[int, float]) -> None:
        short = watch.shortfalls(rates)
        od = mavlink.MAVLINK_MSG_ID_OBSTACLE_DISTANCE
        for need, _ in short:
            if need.msg_id == od and watch.counts[od] == 0:
                raise FlyError(f"no OBSTACLE_DISTANCE from the vehicle: {RANGE_SENSOR_NEEDED}")
        if short:
            text = ", ".join(
                f"{n.name} {r:.1f} Hz (needs {n.min_hz:g} Hz for {n.why})" for n, r in short
            )
            raise FlyError(f"telemetry too slow or missing: {text}; not arming")

    def _check_health(self) -> None:
        t = self.client.telemetry
        if t.armed:
            raise FlyError("the vehicle is already armed: fly starts on the ground, disarmed")
        if t.system_status in (
            mavlink.MAV_STATE_CRITICAL,
            mavlink.MAV_STATE_EMERGENCY,
        ):
            raise FlyError(f"the vehicle reports system status {t.system_status} (not healthy)")
        s = self.sys_status
        if s is not None:
            bad = (
                s.onboard_control_sensors_present
                & s.onboard_control_sensors_enabled
                & ~s.onboard_control_sensors_health
                & ~_UNHEALTHY_IGNORED
            )
            if bad:
                names = [
                    e.name.removeprefix("MAV_SYS_STATUS_").removeprefix("SENSOR_")
                    for bit, e in mavlink.enums["MAV_SYS_STATUS_SENSOR"].items()
                    if bit & bad and bit & (bit - 1) == 0
                ]
                raise FlyError(f"unhealthy on the vehicle: {', '.join(names)}; not arming")
        if not t.battery_remaining >= self.cfg.min_battery:
            raise FlyError(
                f"battery {t.battery_remaining:.0%} is below the {self.cfg.min_battery:.0%} "
                "needed to start"
            )

    def _find_frame(self) -> None:
        c = self.client
        try:
            self._wait(lambda t: math.isfinite(t.origin_lat_deg), 3.0, "GPS_GLOBAL_ORIGIN")
        except MavlinkError:
            self._wait(lambda t: math.isfinite(t.home_lat_deg), 3.0, "HOME_POSITION")
        self.frame = area_frame(c.telemetry, self.info.half_size_m, self.cfg.area_centre)

    def _find_survivor(self) -> None:
        cfg, t = self.cfg, self.client.telemetry
        if cfg.survivor_geo is not None:
            self.survivor_ne = self.frame.to_local(*cfg.survivor_geo)
            self.survivor_source = f"--survivor {cfg.survivor_geo[0]:.7f},{cfg.survivor_geo[1]:.7f}"
        elif cfg.survivor_ne is not None:
            if not math.isfinite(t.home_position_ned[0]):
                raise FlyError(
                    "--survivor-ne is relative to home: the vehicle sent no HOME_POSITION"
                )
            self.survivor_ne = (
                t.home_position_ned[0] + cfg.survivor_ne[0],
                t.home_position_ned[1] + cfg.survivor_ne[1],
            )
            self.survivor_source = f"--survivor-ne {cfg.survivor_ne[0]:g},{cfg.survivor_ne[1]:g}"
        else:
            try:
                self._wait(lambda t: math.isfinite(t.survivor_lat_deg), 3.0, "FOLLOW_TARGET")
            except MavlinkError:
                raise FlyError(
                    f"no survivor: no FOLLOW_TARGET from component {cfg.survivor_component}; "
                    "give --survivor LAT,LON or --survivor-ne N,E (metres from home)"
                ) from None
            self.survivor_source = f"FOLLOW_TARGET (component {cfg.survivor_component})"

    def _survivor(self, t: Telemetry) -> tuple[tuple[float, float], tuple[float, float]]:
        """Survivor position (local NED) and velocity."""
        if self.survivor_ne is not None:
            return self.survivor_ne, (0.0, 0.0)
        v = t.survivor_velocity_ned
        return self.frame.to_local(t.survivor_lat_deg, t.survivor_lon_deg), (v[0], v[1])

    def _check_start(self, t: Telemetry) -> None:
        n, e, _ = t.position_ned
        if not self.frame.inside(n, e, self.cfg.fence_margin_m):
            an, ae = self.frame.to_area(n, e)
            raise FlyError(
                f"the vehicle is {an:.1f} m N, {ae:.1f} m E of the area centre "
                f"({self.frame.source}): outside the mission area"
            )
        (sn, se), _ = self._survivor(t)
        if not self.frame.inside(sn, se):
            raise FlyError("the survivor is outside the mission area")

    def policy_view(self, t: Telemetry) -> Telemetry:
        """The telemetry as the policy knows it: positions about the area centre."""
        v = t.copy()
        cn, ce = self.frame.centre_ne
        n, e, d = t.position_ned
        v.position_ned = (n - cn, e - ce, d)
        (sn, se), (svn, sve) = self._survivor(t)
        v.survivor_position_ned = (sn - cn, se - ce, 0.0)
        v.survivor_velocity_ned = (svn, sve, 0.0)
        return v

    def setpoint(self, t: Telemetry, action: np.ndarray) -> VelocitySetpoint:
        """The policy's action as the training environment turns it into a setpoint."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        speed = float(np.clip(self.info.max_speed_mps * a[0], -self.speed_cap, self.speed_cap))
        yaw = t.yaw + a[1] * self.max_turn
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        return self._velocity(t, speed * math.cos(yaw), speed * math.sin(yaw), yaw)

    def _velocity(self, t: Telemetry, vn: float, ve: float, yaw: float) -> VelocitySetpoint:
        if self.client.autopilot is Autopilot.ARDUPILOT:
            vd = ALTITUDE_GAIN * (-self.altitude - t.position_ned[2])
            vd = max(-MAX_CLIMB_MPS, min(MAX_CLIMB_MPS, vd))
            return VelocitySetpoint(vn, ve, vd=vd, yaw=yaw)
        return VelocitySetpoint(vn, ve, vd=math.nan, yaw=yaw, down=-self.altitude)

    def _takeoff_and_fly(self) -> int | None:
        c = self.client
        if self.signal_received is not None:
            return None
        self.say(f"fly: arming and taking off to {self.altitude:g} m")
        self.airborne = True
        c.takeoff(self.altitude, wait=False)
        self._wait(
            lambda t: t.in_air and t.altitude_m >= self.altitude - 0.5,
            60.0,
            f"takeoff to {self.altitude:g} m",
        )
        if self.signal_received is not None:
            return None
        t = c.telemetry
        c.start_offboard(self._velocity(t, 0.0, 0.0, t.yaw))
        self._wait(lambda t: c.in_mode("OFFBOARD"), 3.0, "OFFBOARD")
        self.say(f"fly: in {c.telemetry.mode}, flying the policy")
        return self._loop()

    def _next_frame(self, sp: VelocitySetpoint | None, after_s: float) -> Telemetry | None:
        """Send ``sp`` and return the telemetry one control period later (None: stale)."""
        c = self.client
        if c.lockstep:
            return c.step(sp) if sp is not None else c.telemetry
        if sp is not None:
            c.send_setpoint(sp)
        live = c.live_telemetry
        while live.time_s < after_s - 1e-3:
            c.poll(0.02)
            if self.signal_received is not None or self.watch.stale():
                return None
        return c.telemetry

    def _loop(self) -> int | None:
        c, info = self.client, self.info
        t = c.telemetry
        start = t.time_s
        next_report = self._clock()
        sp = None
        while True:
            if self.signal_received is not None:
                return None
            stale = self.watch.stale()
            if stale:
                text = ", ".join(f"{n.name} ({n.why}) for {a:.2f} s" for n, a in stale)
                self._hold(f"stale telemetry: no {text}")
                return EXIT_NOT_ARRIVED
            if not c.in_mode("OFFBOARD"):
                self.say(f"fly: the vehicle left OFFBOARD (now {t.mode}): the agent stops")
                return EXIT_NOT_ARRIVED
            view = self.policy_view(t)
            distance = math.hypot(*view.survivor_offset_ned()[:2])
            speed = t.horizontal_speed
            ranges, _ = policy_ranges(t, info)
            if self._clock() >= next_report:
                next_report += 1.0
                self._progress(t, distance, speed, float(ranges.min()))
            if distance <= info.arrival_radius_m and speed < info.arrival_speed_mps:
                return self._finish(t, distance, speed)
            why = self._limit(t, speed, float(ranges.min()), start)
            if why:
                self._hold(why)
                return EXIT_NOT_ARRIVED
            obs = observe(view, info, ranges)
            sp = self.setpoint(t, self.agent.act(obs, explore=False))
            nxt = self._next_frame(sp, t.time_s + self.dt)
            if nxt is not None:
                t = nxt

    def _limit(self, t: Telemetry, speed: float, obstacle: float, start: float) -> str:
        """Why the agent must hold now ("" when all is well)."""
        if obstacle < self.cfg.min_clearance_m:
            return (
                f"obstacle {obstacle:.2f} m away, closer than {self.cfg.min_clearance_m:g} m "
                "(a collision, or about to be)"
            )
        n, e, _ = t.position_ned
        vn, ve, _ = t.velocity_ned
        stop = speed * speed / (2.0 * FENCE_DECEL_MPS2)
        ahead_n = n + (vn / speed * stop if speed > 0.1 else 0.0)
        ahead_e = e + (ve / speed * stop if speed > 0.1 else 0.0)
        if not self.frame.inside(ahead_n, ahead_e, self.cfg.fence_margin_m):
            an, ae = self.frame.to_area(n, e)
            return (
                f"geofence: at {an:.1f} m N, {ae:.1f} m E of the area centre, moving at "
                f"{speed:.1f} m/s, it would stop outside the mission area"
            )
        if abs(t.altitude_m - self.altitude) > ALTITUDE_TOLERANCE_M:
            return (
                f"altitude {t.altitude_m:.1f} m outside "
                f"{self.altitude:g} +- {ALTITUDE_TOLERANCE_M:g} m"
            )
        if speed > self.speed_cap + SPEED_TOLERANCE_MPS:
            return f"speed {speed:.1f} m/s above the cap {self.speed_cap:g} m/s"
        if t.time_s - start >= self.max_time:
            return f"time limit: {self.max_time:g} s without reaching the survivor"
        return ""

    def _progress(self, t: Telemetry, distance: float, speed: float, obstacle: float) -> None:
        battery = t.battery_remaining
        self.say(
            f"fly: t {t.time_s:6.1f} s  survivor {distance:6.1f} m  speed {speed:4.1f} m/s  "
            f"obstacle {obstacle:5.1f} m  battery {battery:4.0%}  {t.mode}  "
            f"area {self.frame.source.split(' ')[0]}"
        )

    def _finish(self, t: Telemetry, distance: float, speed: float) -> int:
        c, how = self.client, self.cfg.finish
        self.say(
            f"fly: arrived: {distance:.1f} m from the survivor at {speed:.1f} m/s "
            f"(safe distance {self.info.arrival_radius_m:g} m)"
        )
        if how == "land":
            self.say("fly: landing")
            c.land(wait=True, timeout_s=120.0)
            self.say("fly: landed")
        elif how == "rtl":
            c.return_to_launch()
            self.say(f"fly: returning to launch ({c.telemetry.mode})")
        else:
            self._standoff(t)
        return EXIT_ARRIVED

    def _standoff(self, t: Telemetry) -> None:
        """Fly to ``standoff_m`` from the survivor, on the side the vehicle is (position
        setpoints that follow the survivor, facing it), then hold."""
        c = self.client
        (sn, se), _ = self._survivor(t)
        n, e, _ = t.position_ned
        dn, de = n - sn, e - se
        if math.hypot(dn, de) < 0.1:
            dn, de = -t.velocity_ned[0], -t.velocity_ned[1]
        d = math.hypot(dn, de)
        if d < 1e-6:
            dn, de, d = 1.0, 0.0, 1.0
        r = self.cfg.standoff_m
        un, ue = dn / d, de / d
        start = self._clock()
        while self._clock() - start < STANDOFF_TIME_S and self.signal_received is None:
            (sn, se), _ = self._survivor(t)
            pn, pe = sn + un * r, se + ue * r
            near = math.hypot(t.position_ned[0] - pn, t.position_ned[1] - pe) < 0.5
            if near and t.horizontal_speed < 0.3:
                break
            sp = VelocitySetpoint(
                0.0, 0.0, 0.0, yaw=math.atan2(-ue, -un), north=pn, east=pe, down=-self.altitude
            )
            nxt = self._next_frame(sp, t.time_s + self.dt)
            if nxt is None:
                break
            t = nxt
        self._hold("arrived")
        t = c.telemetry
        (sn, se), _ = self._survivor(t)
        gap = math.hypot(t.position_ned[0] - sn, t.position_ned[1] - se)
        self.say(f"fly: holding {gap:.1f} m from the survivor ({t.mode})")

    def _hold(self, why: str) -> None:
        c = self.client
        try:
            c.hold()
            self._wait(lambda t: c.in_mode("HOLD"), 3.0, "HOLD", interruptible=False)
            self.say(f"fly: {why}: holding ({c.telemetry.mode})")
        except MavlinkError as exc:
            self.say(f"fly: {why}: HOLD failed: {exc}")

    def _interrupted(self) -> int:
        name = signal.Signals(self.signal_received).name
        if not (self.airborne and self.client.telemetry.armed):
            self.say(f"fly: {name} before arming: stopped, nothing was flown")
        elif self.cfg.on_interrupt == "rtl":
            try:
                self.client.return_to_launch()
                self.say(f"fly: {name}: returning to launch ({self.client.telemetry.mode})")
            except MavlinkError as exc:
                self.say(f"fly: {name}: RTL failed: {exc}")
        else:
            self._hold(name)
        return 128 + self.signal_received


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The ``fly`` subcommand of ``uav-sar-agent``."""
    f = sub.add_parser(
        "fly",
        help="fly a policy on a MAVLink vehicle (PX4 or ArduPilot) to the survivor",
        description=__doc__.split("\n\n")[0],
    )
    f.add_argument("policy", help="policy.pt or checkpoint.pt (agents/policies/ahp_td3.pt)")
    f.add_argument(
        "--endpoint",
        required=True,
        help="udpin:0.0.0.0:14540 (PX4), udpin:0.0.0.0:14550, tcp:127.0.0.1:5760 (ArduPilot)",
    )
    f.add_argument("--mission", default="e2", help="the mission the policy flies (area, altitude)")
    f.add_argument("--survivor", metavar="LAT,LON", default=None, help="survivor position")
    f.add_argument(
        "--survivor-ne", metavar="N,E", default=None, help="survivor, metres north, east of home"
    )
    f.add_argument(
        "--survivor-component",
        type=int,
        default=SURVIVOR_COMPONENT,
        help="component whose FOLLOW_TARGET is the survivor (26)",
    )
    f.add_argument(
        "--obstacle-component",
        type=int,
        default=None,
        help="component of a companion lidar sending OBSTACLE_DISTANCE (default: the autopilot)",
    )
    f.add_argument(
        "--area-centre",
        metavar="LAT,LON",
        default=None,
        help="centre of the mission area (default: the vehicle's GPS_GLOBAL_ORIGIN)",
    )
    f.add_argument("--altitude", type=float, default=None, help="m above home (mission's)")
    f.add_argument("--max-speed", type=float, default=None, help="m/s cap (mission's maximum)")
    f.add_argument("--max-time", type=float, default=None, help="s of policy flight (mission's)")
    f.add_argument("--fence-margin", type=float, default=2.0, help="m inside the area edge (2)")
    f.add_argument("--standoff", type=float, default=3.0, help="m from the survivor to hold at (3)")
    f.add_argument(
        "--min-clearance",
        type=float,
        default=0.6,
        help="m: hold when the range sensor sees anything nearer (0.6)",
    )
    f.add_argument("--min-battery", type=float, default=0.3, help="to start, 0..1 (0.3)")
    finish = f.add_mutually_exclusive_group()
    finish.add_argument("--land", action="store_true", help="land beside the survivor")
    finish.add_argument("--rtl", action="store_true", help="return to launch after arriving")
    f.add_argument(
        "--rtl-on-interrupt", action="store_true", help="SIGINT/SIGTERM: RTL instead of hold"
    )
    f.add_argument(
        "--lockstep",
        action="store_true",
        help="this project's simulator in lockstep only: one control period per setpoint",
    )
    f.add_argument("--connect-timeout", type=float, default=30.0, help="s (30)")
    f.set_defaults(func=run_from_args)


def run_from_args(args: argparse.Namespace) -> int:
    """``uav-sar-agent fly``: build the configuration (ValueError on bad input) and fly."""
    if args.survivor is not None and args.survivor_ne is not None:
        raise ValueError("give the survivor once: --survivor LAT,LON or --survivor-ne N,E")
    for name in ("fence_margin", "connect_timeout", "min_clearance"):
        if not getattr(args, name) >= 0:
            raise ValueError(f"--{name.replace('_', '-')} must not be negative")
    if not 0.0 <= args.min_battery <= 1.0:
        raise ValueError(f"--min-battery must be in [0, 1], got {args.min_battery:g}")
    cfg = FlyConfig(
        policy=args.policy,
        endpoint=args.endpoint,
        mission=args.mission,
        lockstep=args.lockstep,
        altitude_m=args.altitude,
        max_speed_mps=args.max_speed,
        survivor_geo=parse_lat_lon(args.survivor, "--survivor") if args.survivor else None,
        survivor_ne=(
            parse_pair(args.survivor_ne, "--survivor-ne", "N,E in metres")
            if args.survivor_ne
            else None
        ),
        area_centre=(
            parse_lat_lon(args.area_centre, "--area-centre") if args.area_centre else None
        ),
        finish="land" if args.land else "rtl" if args.rtl else "hold",
        on_interrupt="rtl" if args.rtl_on_interrupt else "hold",
        max_time_s=args.max_time,
        fence_margin_m=args.fence_margin,
        standoff_m=args.standoff,
        min_clearance_m=args.min_clearance,
        min_battery=args.min_battery,
        connect_timeout_s=args.connect_timeout,
        survivor_component=args.survivor_component,
        obstacle_component=args.obstacle_component,
    )
    return Flight(cfg, lambda line: print(line, flush=True)).run()


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.fly POLICY --endpoint ...`` (the same as ``uav-sar-agent fly``)."""
    from .cli import main as cli_main

    return cli_main(["fly", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())
