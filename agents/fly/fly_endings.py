"""How a ``fly`` run ends: the standoff beside the survivor, hold, land or RTL, interrupts."""

from __future__ import annotations

import math
import signal

from agents.fly.fly_config import (
    EXIT_ARRIVED,
    STANDOFF_MISS_M,
    STANDOFF_TIME_S,
)
from agents.link.mavlink_client import (
    MavlinkError,
    VelocitySetpoint,
)
from agents.link.vehicle_telemetry import Telemetry


class Endings:
    """The end of a ``Flight`` (part of ``Flight``)."""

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
