"""What ``fly`` watches on the vehicle while the policy flies: its words and its failures.

The vehicle's warnings (STATUSTEXT of severity WARNING or worse) go to the operator as
they come, so a failsafe is said when it is taken, not guessed from a mode change. A
failure the policy cannot fly through ends the flight with exit status 1: the vehicle
disarmed in the air (a crash), a motor or the GPS reported unhealthy in SYS_STATUS, the
battery at its critical level (BATTERY_STATUS charge state), the position frozen
(LOCAL_POSITION_NED repeating itself while the policy asks for speed: a stuck GPS, which
no autopilot reports) or the range sensor frozen (OBSTACLE_DISTANCE repeating a scan
that sees something while the vehicle moves). A motor, GPS or battery failure is
answered with LAND: a descent in place needs no position, and the vehicle will not fly
far on what is left; a frozen range sensor with a hold, since the position is good.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_client import MavlinkClient, MavlinkError, VelocitySetpoint
from agents.link.vehicle_telemetry import Telemetry

from .fly_config import EXIT_FAILED

FROZEN_S = 1.0
"""Position and velocity repeated exactly this long while commanding speed: frozen."""
FROZEN_MIN_SPEED_MPS = 1.0
"""The commanded horizontal speed above which a repeated position cannot be a hover."""
RECENT_S = 1.5
"""A vehicle's warning this recent explains what the agent sees now."""
_WATCHED = {
    mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS: "motor outputs",
    mavlink.MAV_SYS_STATUS_SENSOR_GPS: "GPS",
}
_CRITICAL = {
    mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL: "critical",
    mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY: "emergency",
    mavlink.MAV_BATTERY_CHARGE_STATE_FAILED: "failed",
}


@dataclass(frozen=True)
class VehicleFailure:
    """Why the flight ends, and what ``fly`` commands: "land", "hold" or "none"."""

    why: str
    action: str = "land"


class FlightHealth:
    """Watches one vehicle from the moment the policy starts flying."""

    def __init__(
        self,
        client: MavlinkClient,
        clock: Callable[[], float],
        sys_status: Callable[[], object | None],
    ) -> None:
        self.client = client
        self.clock = clock
        self.sys_status = sys_status
        self.texts_seen = client.statustext_count
        self.charge_state = mavlink.MAV_BATTERY_CHARGE_STATE_UNDEFINED
        self.last_said: tuple[float, str] | None = None
        self._position: tuple[float, ...] | None = None
        self._same_since = clock()
        self._commanded_since: float | None = None
        self._scan: tuple[int, ...] | None = None
        self._scan_since = clock()
        self._scan_sees = False
        self._moving_since: float | None = None
        status = sys_status()
        self.healthy_at_start = 0 if status is None else status.onboard_control_sensors_health
        client.add_listener(mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, self._battery)
        client.add_listener(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self._local_position)
        client.add_listener(mavlink.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, self._obstacle_distance)

    def _battery(self, msg) -> None:
        if msg._header.srcComponent == self.client.target_component:
            self.charge_state = msg.charge_state

    def _local_position(self, msg) -> None:
        if msg._header.srcComponent != self.client.target_component:
            return
        now = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if now != self._position:
            self._position = now
            self._same_since = self.clock()

    def _obstacle_distance(self, msg) -> None:
        scan = tuple(msg.distances)
        if scan != self._scan:
            self._scan = scan
            self._scan_since = self.clock()
            self._scan_sees = any(d <= msg.max_distance for d in scan)

    def _recent_text(self) -> str:
        said = self.last_said
        return said[1] if said is not None and time.monotonic() - said[0] <= RECENT_S else ""

    def news(self) -> list[str]:
        """The vehicle's warnings that came since the last call, one line each."""
        c = self.client
        n = min(c.statustext_count - self.texts_seen, len(c.statustexts))
        self.texts_seen = c.statustext_count
        if n <= 0:
            return []
        texts = [
            text
            for severity, text in list(c.statustexts)[-n:]
            if severity <= mavlink.MAV_SEVERITY_WARNING
        ]
        if texts:
            self.last_said = (time.monotonic(), texts[-1])
        return [f"fly: vehicle: {text}" for text in texts]

    def explain(self, warn: Callable[[str], None], wait_s: float = 0.5) -> str:
        """After a mode change the agent did not ask for: the vehicle's words about it.

        The last warning relayed within ``RECENT_S`` before (the HEARTBEAT that shows the
        new mode comes once a second), or else the first to come within ``wait_s`` after;
        relays what comes. "" if the vehicle said nothing."""
        now = time.monotonic()
        if self._recent_text():
            return self._recent_text()
        lines = self.news()
        while not lines and time.monotonic() < now + wait_s:
            self.client.poll(0.05)
            lines = self.news()
        for line in lines:
            warn(line)
        return self.last_said[1] if lines else ""

    def failure(self, t: Telemetry, sp: VelocitySetpoint | None) -> VehicleFailure | None:
        """The failure that ends the flight now, if any (``sp``: the last setpoint sent)."""
        if not t.armed:
            said = self._recent_text()
            said = f" (it said: {said})" if said else " (a crash?)"
            return VehicleFailure(f"the vehicle disarmed in the air{said}", "none")
        status = self.sys_status()
        if status is not None:
            lost = self.healthy_at_start & ~status.onboard_control_sensors_health
            names = [name for bit, name in _WATCHED.items() if lost & bit]
            if names:
                return VehicleFailure(f"{' and '.join(names)} reported unhealthy (SYS_STATUS)")
        if self.charge_state in _CRITICAL:
            return VehicleFailure(
                f"battery at its {_CRITICAL[self.charge_state]} level "
                f"({t.battery_remaining:.0%}, BATTERY_STATUS)"
            )
        now = self.clock()
        commanding = sp is not None and (sp.vn * sp.vn + sp.ve * sp.ve) ** 0.5 > (
            FROZEN_MIN_SPEED_MPS
        )
        if not commanding:
            self._commanded_since = None
        elif self._commanded_since is None:
            self._commanded_since = now
        if commanding and now - max(self._same_since, self._commanded_since) >= FROZEN_S:
            return VehicleFailure(
                f"position frozen: LOCAL_POSITION_NED unchanged for {now - self._same_since:.1f} s "
                f"while the policy asks for {(sp.vn * sp.vn + sp.ve * sp.ve) ** 0.5:.1f} m/s "
                "(a stuck GPS?)"
            )
        moving = t.horizontal_speed > FROZEN_MIN_SPEED_MPS
        if not moving:
            self._moving_since = None
        elif self._moving_since is None:
            self._moving_since = now
        if moving and self._scan_sees:
            if now - max(self._scan_since, self._moving_since) >= FROZEN_S:
                return VehicleFailure(
                    f"range sensor frozen: OBSTACLE_DISTANCE unchanged for "
                    f"{now - self._scan_since:.1f} s while moving at "
                    f"{t.horizontal_speed:.1f} m/s (a stuck lidar?)",
                    "hold",
                )
        return None

    def stop(
        self, failure: VehicleFailure, say: Callable[[str], None], hold: Callable[[str], None]
    ) -> int:
        """Say ``failure``, land or ``hold(why)`` if the vehicle is still armed; exit 1."""
        c = self.client
        if failure.action == "none" or not c.telemetry.armed:
            say(f"fly: {failure.why}: the agent stops")
            return EXIT_FAILED
        if failure.action == "hold":
            hold(failure.why)
            return EXIT_FAILED
        try:
            c.land(wait=False)
            say(f"fly: {failure.why}: landing in place ({c.telemetry.mode})")
        except MavlinkError as exc:
            say(f"fly: {failure.why}: LAND failed: {exc}")
        return EXIT_FAILED
