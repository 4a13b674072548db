"""Before ``fly`` arms: streams measured, vehicle healthy, area and survivor known."""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from agents.fly.fly_area import area_frame
from agents.fly.fly_config import (
    _UNHEALTHY_IGNORED,
    RANGE_SENSOR_NEEDED,
    FlyError,
)
from agents.link.mavlink_client import (
    ConditionTimeout,
    MavlinkError,
)
from agents.link.streams import StreamNeed, StreamWatch
from agents.link.vehicle_telemetry import Telemetry


class Preflight:
    """The checks of a ``Flight`` before it arms (part of ``Flight``)."""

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
