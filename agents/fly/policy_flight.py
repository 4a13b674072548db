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

Progress goes to stdout; errors and warnings (the vehicle's own among them) to
stderr. Exit status: 0 arrived (at an operator's point: at that point), 1 refused or
failed (a MAVLink or vehicle error, or a failure the vehicle showed in flight: a crash,
a motor or the GPS unhealthy, the battery critical, the position or the range sensor
frozen; see ``fly_health``), 2 bad arguments, a bad policy file or an endpoint that
cannot be opened or sends no HEARTBEAT (as ``evaluate``), 3 flown but not arrived
(held for a limit or a stale stream, or the vehicle left OFFBOARD), 130 / 143
interrupted by SIGINT / SIGTERM (held).
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from agents.env.mission_info import load_mission_info
from agents.env.observation import observation_size, observe
from agents.fly.fly_area import AreaFrame, area_frame, policy_ranges
from agents.fly.fly_config import (
    _UNHEALTHY_IGNORED,
    ALTITUDE_GAIN,
    ALTITUDE_TOLERANCE_M,
    EXIT_ARRIVED,
    EXIT_FAILED,
    EXIT_NOT_ARRIVED,
    FENCE_DECEL_MPS2,
    MAX_CLIMB_MPS,
    RANGE_SENSOR_NEEDED,
    SPEED_TOLERANCE_MPS,
    STANDOFF_MISS_M,
    STANDOFF_TIME_S,
    FlyConfig,
    FlyError,
)
from agents.fly.fly_health import FlightHealth
from agents.fly.fly_survivor import HandPoint, SurvivorWatch
from agents.link.mavlink_client import (
    ConditionTimeout,
    HeartbeatTimeout,
    MavlinkClient,
    MavlinkError,
    VelocitySetpoint,
)
from agents.link.mavlink_modes import Autopilot
from agents.link.streams import StreamNeed, StreamWatch
from agents.link.vehicle_telemetry import Telemetry


class Flight:
    """One ``fly`` run on one connected client."""

    def __init__(
        self,
        cfg: FlyConfig,
        out: Callable[[str], None] = print,
        err: Callable[[str], None] | None = None,
    ) -> None:
        """``out`` takes the progress lines, ``err`` errors and warnings (``out`` if None)."""
        self.cfg = cfg
        self.say = out
        self.warn = out if err is None else err
        self.info = load_mission_info(cfg.mission)
        info = self.info
        self.agent = None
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
        self.periods = 1
        """Control periods each action is held for, as the policy was trained (its card)."""
        self.signal_received: int | None = None
        self.client: MavlinkClient | None = None
        self.frame: AreaFrame | None = None
        self.survivor_ne: tuple[float, float] | None = None
        self.survivor_source = ""
        self.hand: HandPoint | None = None
        self.survivor_watch = SurvivorWatch()
        self.sys_status = None
        self.airborne = False

    def _load_policy(self) -> None:
        """The policy, once the endpoint is open (so a busy port is said at once, not after
        torch has loaded); ValueError when it does not fit the mission."""
        from agents.learn.policy_io import card_periods, load_policy

        self.agent, card = load_policy(self.cfg.policy)
        self.periods = card_periods(card)
        if self.cfg.max_time_s is None:
            self.max_time = self.info.max_steps * self.periods * self.dt
        n = observation_size(self.info)
        if self.agent.obs_dim != n:
            raise ValueError(
                f"{self.cfg.policy}: the policy takes {self.agent.obs_dim} observations, "
                f"mission {self.info.name} gives {n}"
            )

    # -- the flight ----------------------------------------------------------------------
    def _clock(self) -> float:
        if self.cfg.lockstep:
            return self.client.live_telemetry.time_s
        return time.monotonic()

    def _on_signal(self, signum: int, frame) -> None:
        self.signal_received = signum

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
                self._load_policy()
                try:
                    code = self._fly()
                except HeartbeatTimeout:
                    if self.signal_received is not None:
                        return self._interrupted()
                    raise  # nothing answers on the endpoint: exit 2, as evaluate
                except MavlinkError as exc:
                    if self.signal_received is not None:
                        return self._interrupted()
                    self.warn(f"fly: {exc}")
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
            self.warn(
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
        if self.survivor_ne is not None:
            self.hand = HandPoint(self.survivor_source, self._clock(), self.info.arrival_radius_m)
            self.say(self.hand.start_line())
        return self._takeoff_and_fly()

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
        self.say(
            f"fly: in {c.telemetry.mode}, flying the policy (an action every "
            f"{self.periods * self.dt:g} s, the setpoint every {self.dt:g} s)"
        )
        self.health = FlightHealth(c, self._clock, lambda: self.sys_status)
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
        held = 0
        while True:
            if self.signal_received is not None:
                return None
            stale = self.watch.stale()
            if stale:
                text = ", ".join(f"{n.name} ({n.why}) for {a:.2f} s" for n, a in stale)
                self._hold(f"stale telemetry: no {text}")
                return EXIT_NOT_ARRIVED
            for line in self.health.news():
                self.warn(line)
            failure = self.health.failure(t, sp)
            if failure is not None:
                return self.health.stop(failure, self.warn, self._hold)
            if not c.in_mode("OFFBOARD"):
                said = self.health.explain(self.warn)
                said = f"; the vehicle said: {said}" if said else ""
                self.say(f"fly: the vehicle left OFFBOARD (now {t.mode}{said}): the agent stops")
                return EXIT_NOT_ARRIVED
            view = self.policy_view(t)
            distance = math.hypot(*view.survivor_offset_ned()[:2])
            speed = t.horizontal_speed
            ranges, _ = policy_ranges(t, info)
            for line in self._survivor_news(t):
                (self.warn if line.startswith("fly: warning:") else self.say)(line)
            if self._clock() >= next_report:
                next_report += 1.0
                self._progress(t, distance, speed, float(ranges.min()))
            if distance <= info.arrival_radius_m and speed < info.arrival_speed_mps:
                return self._finish(t, distance, speed)
            why = self._limit(t, speed, float(ranges.min()), start)
            if why:
                self._hold(why)
                return EXIT_NOT_ARRIVED
            if sp is None or held == 0:  # a new action; between, the setpoint streams on
                obs = observe(view, info, ranges)
                sp = self.setpoint(t, self.agent.act(obs, explore=False))
            held = (held + 1) % self.periods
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

    def _survivor_news(self, t: Telemetry) -> list[str]:
        """Lines when the survivor moves, runs or stops, or an operator's point may be stale."""
        uav = (t.position_ned[0], t.position_ned[1])
        seen = None
        if math.isfinite(t.survivor_lat_deg):
            seen = self.frame.to_local(t.survivor_lat_deg, t.survivor_lon_deg)
        if self.hand is not None:
            return self.hand.update(self._clock(), self.survivor_ne, seen)
        (sn, se), vel = self._survivor(t)
        return self.survivor_watch.update((sn, se), vel, uav)

    def _progress(self, t: Telemetry, distance: float, speed: float, obstacle: float) -> None:
        battery = t.battery_remaining
        an, ae = self.frame.to_area(*t.position_ned[:2])
        self.say(
            f"fly: t {t.time_s:6.1f} s  survivor {distance:6.1f} m  speed {speed:4.1f} m/s  "
            f"obstacle {obstacle:5.1f} m  battery {battery:4.0%}  {t.mode}  "
            f"at {an:+6.1f} N {ae:+6.1f} E of the area centre"
        )

    # -- before arming: streams measured, vehicle healthy, area and survivor known --------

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
        self.frame = area_frame(
            c.telemetry, self.info.half_size_m, self.cfg.area_centre, self.info.home[:2]
        )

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

    # -- the end: the standoff beside the survivor, hold, land or RTL, interrupts ---------

    def _finish(self, t: Telemetry, distance: float, speed: float) -> int:
        c, how = self.client, self.cfg.finish
        if self.hand is not None:
            self.say(self.hand.arrival_line(self._clock(), distance, speed))
        else:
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
        self._hold("at the operator's point" if self.hand is not None else "arrived")
        t = c.telemetry
        (sn, se), _ = self._survivor(t)
        gap = math.hypot(t.position_ned[0] - sn, t.position_ned[1] - se)
        whom = "the operator's survivor point" if self.hand is not None else "the survivor"
        self.say(f"fly: holding {gap:.1f} m from {whom} ({t.mode})")
        if gap > self.cfg.standoff_m + STANDOFF_MISS_M:
            self.warn(
                f"fly: warning: the standoff of {self.cfg.standoff_m:g} m was not reached; "
                "the reported position (or the survivor's) may be wrong"
            )

    def _hold(self, why: str) -> None:
        c = self.client
        try:
            c.hold()
            self._wait(lambda t: c.in_mode("HOLD"), 3.0, "HOLD", interruptible=False)
            self.say(f"fly: {why}: holding ({c.telemetry.mode})")
        except MavlinkError as exc:
            self.warn(f"fly: {why}: HOLD failed: {exc}")

    def _interrupted(self) -> int:
        name = signal.Signals(self.signal_received).name
        if not (self.airborne and self.client.telemetry.armed):
            self.say(f"fly: {name} before arming: stopped, nothing was flown")
        elif self.cfg.on_interrupt == "rtl":
            try:
                self.client.return_to_launch()
                self.say(f"fly: {name}: returning to launch ({self.client.telemetry.mode})")
            except MavlinkError as exc:
                self.warn(f"fly: {name}: RTL failed: {exc}")
        else:
            self._hold(name)
        return 128 + self.signal_received
