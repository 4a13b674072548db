"""Flying a PX4 or ArduPilot multicopter: streams, modes, arming, takeoff, offboard, landing."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping

from pymavlink.dialects.v20 import common as mavlink

from agents.link.lockstep import FrameStepper
from agents.link.mavlink_commands import CommandChannel
from agents.link.mavlink_connection import MavlinkConnection
from agents.link.mavlink_errors import CommandRejected, ConditionTimeout, result_name
from agents.link.mavlink_modes import Autopilot, is_mode, set_mode_params
from agents.link.setpoint import VelocitySetpoint
from agents.link.vehicle_telemetry import (
    MSG_ATTITUDE,
    MSG_BATTERY_STATUS,
    MSG_EXTENDED_SYS_STATE,
    MSG_GLOBAL_POSITION_INT,
    MSG_GPS_GLOBAL_ORIGIN,
    MSG_HOME_POSITION,
    MSG_LOCAL_POSITION_NED,
    MSG_OBSTACLE_DISTANCE,
    MSG_SYS_STATUS,
    Telemetry,
)

NAN = math.nan
MAV_CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
MAV_CMD_DO_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
MAV_CMD_COMPONENT_ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE
MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
FORCE_DISARM_MAGIC = 21196.0
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms in flight (PX4, ArduPilot)."""
ALTITUDE_REACHED_M = 0.5
"""How close to its altitude a takeoff counts as done."""
WAIT_POLL_S = 0.02
"""The longest single read of a real-time ``wait_until``."""

DEFAULT_STREAM_RATES_HZ: dict[int, float] = {
    MSG_LOCAL_POSITION_NED: 20.0,
    MSG_ATTITUDE: 20.0,
    MSG_GLOBAL_POSITION_INT: 5.0,
    MSG_OBSTACLE_DISTANCE: 10.0,
    MSG_EXTENDED_SYS_STATE: 2.0,
    MSG_SYS_STATUS: 2.0,
    MSG_BATTERY_STATUS: 1.0,
    MSG_HOME_POSITION: 0.5,
}


class FlightActions:
    """What a ground station does with a vehicle: streams, modes, arming, takeoff,
    offboard, landing. Given the vehicle's connection, its command channel and its
    frame stepper (waits in lockstep step the vehicle's clock)."""

    def __init__(
        self, connection: MavlinkConnection, commands: CommandChannel, frames: FrameStepper
    ) -> None:
        self.connection = connection
        self.commands = commands
        self.frames = frames

    def request_message_intervals(
        self, rates_hz: Mapping[int, float], strict: bool = False
    ) -> dict[int, str]:
        """SET_MESSAGE_INTERVAL for each message id (rate 0 stops it).

        Returns each message's result name; with ``strict`` a rejection raises.
        """
        results: dict[int, str] = {}
        for msg_id, rate in rates_hz.items():
            interval_us = -1.0 if rate <= 0 else 1e6 / rate
            try:
                self.commands.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), interval_us)
                results[msg_id] = result_name(MAV_RESULT_ACCEPTED)
            except CommandRejected as err:
                if strict:
                    raise
                results[msg_id] = err.result_name
        return results

    def request_default_streams(self, rate_scale: float = 1.0) -> dict[int, str]:
        """Ask for the telemetry the snapshot uses at ``DEFAULT_STREAM_RATES_HZ``.

        Also requests GPS_GLOBAL_ORIGIN once (MAV_CMD_REQUEST_MESSAGE), which
        the survivor's position needs and which vehicles send rarely.
        """
        results = self.request_message_intervals(
            {k: v * rate_scale for k, v in DEFAULT_STREAM_RATES_HZ.items()}
        )
        try:
            self.commands.command_long(MAV_CMD_REQUEST_MESSAGE, float(MSG_GPS_GLOBAL_ORIGIN))
            results[MSG_GPS_GLOBAL_ORIGIN] = result_name(MAV_RESULT_ACCEPTED)
        except CommandRejected as err:
            results[MSG_GPS_GLOBAL_ORIGIN] = err.result_name
        return results

    def set_mode(self, mode: str) -> None:
        """Switch to a generic mode (OFFBOARD, HOLD, TAKEOFF, LAND, LOITER, ...) by DO_SET_MODE."""
        t = self.connection.require().telemetry
        p2, p3 = set_mode_params(self.connection.autopilot, mode)
        flags = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if t.armed:
            flags |= MAV_MODE_FLAG_SAFETY_ARMED
        self.commands.command_long(MAV_CMD_DO_SET_MODE, float(flags), p2, p3)

    def in_mode(self, mode: str) -> bool:
        """Whether the last HEARTBEAT reported this generic mode."""
        t = self.connection.require().telemetry
        return t.heartbeats > 0 and is_mode(self.connection.autopilot, t.custom_mode, mode)

    def arm(self) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(1)."""
        self.commands.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def disarm(self, force: bool = False) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(0); ``force`` disarms in the air."""
        magic = FORCE_DISARM_MAGIC if force else 0.0
        self.commands.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, magic)

    def takeoff(
        self,
        altitude_m: float,
        wait: bool = True,
        timeout_s: float = 30.0,
        tick: Callable[[], None] | None = None,
        home_timeout_s: float = 5.0,
    ) -> None:
        """Arm if needed and climb to ``altitude_m`` above home (MAV_CMD_NAV_TAKEOFF).

        PX4 takes the altitude AMSL in param7: home comes from HOME_POSITION or
        GLOBAL_POSITION_INT, waited for up to ``home_timeout_s`` (see
        ``home_altitude_amsl``), so param7 is never NaN. ArduPilot takes it
        relative to home and must be in GUIDED first. With ``wait`` it returns
        once the vehicle is in the air within 0.5 m of the altitude.
        """
        d = self.connection.require()
        if not math.isfinite(altitude_m) or altitude_m <= 0.0:
            raise ValueError(
                f"takeoff altitude must be a positive number of metres, got {altitude_m!r}"
            )
        command = self.commands.command_long
        if self.connection.autopilot is Autopilot.ARDUPILOT:
            if not self.in_mode("GUIDED"):
                self.set_mode("GUIDED")
            if not d.telemetry.armed:
                self.arm()
            command(MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, NAN, NAN, NAN, altitude_m)
        else:
            home = self.home_altitude_amsl(home_timeout_s, tick)
            if not d.telemetry.armed:
                self.arm()
            command(MAV_CMD_NAV_TAKEOFF, NAN, 0.0, 0.0, NAN, NAN, NAN, home + altitude_m)
        if wait:
            self.wait_until(
                lambda t: t.in_air and t.altitude_m >= altitude_m - ALTITUDE_REACHED_M,
                timeout_s,
                f"takeoff to {altitude_m:g} m",
                tick,
            )

    def home_altitude_amsl(
        self, timeout_s: float = 5.0, tick: Callable[[], None] | None = None
    ) -> float:
        """Home altitude AMSL (m), from HOME_POSITION or GLOBAL_POSITION_INT.

        When neither has come yet it asks for HOME_POSITION (MAV_CMD_REQUEST_MESSAGE)
        and waits up to ``timeout_s``; then, on the ground, the present altitude
        AMSL stands in for home. Raises ``ConditionTimeout`` when no altitude at
        all is known, rather than let a NaN through.
        """
        t = self.connection.require().telemetry
        if math.isnan(t.home_alt_amsl_m):
            try:
                self.commands.command_long(MAV_CMD_REQUEST_MESSAGE, float(MSG_HOME_POSITION))
            except CommandRejected:
                pass
            try:
                self.wait_until(
                    lambda t: not math.isnan(t.home_alt_amsl_m), timeout_s, "HOME_POSITION", tick
                )
            except ConditionTimeout:
                if not (t.on_ground and math.isfinite(t.alt_amsl_m)):
                    raise ConditionTimeout(
                        f"no HOME_POSITION or GLOBAL_POSITION_INT from the vehicle on "
                        f"{self.connection.endpoint} within {timeout_s:g} s: "
                        "no altitude to take off from"
                    ) from None
                return t.alt_amsl_m
        return t.home_alt_amsl_m

    def wait_until(
        self,
        condition: Callable[[Telemetry], bool],
        timeout_s: float,
        what: str,
        tick: Callable[[], None] | None = None,
    ) -> Telemetry:
        """Read telemetry until ``condition`` holds; raise ``ConditionTimeout`` naming ``what``.

        ``tick`` is called between reads; in lockstep it defaults to one
        ``step`` holding still (zero velocity, current yaw), since the vehicle's
        clock moves only with setpoints.
        """
        conn = self.connection
        t = conn.require().telemetry
        if tick is None and self.frames.lockstep:
            tick = self.frames.hold_tick
        deadline = time.monotonic() + timeout_s
        while not condition(t):
            if time.monotonic() >= deadline:
                raise ConditionTimeout(
                    f"{what}: not reached within {timeout_s:g} s on {conn.endpoint} "
                    f"(mode {t.mode}, armed {t.armed}, landed state {t.landed_state})"
                )
            if tick is not None:
                tick()
                conn.poll(0.0)
            else:
                conn.poll(WAIT_POLL_S)
        return t.copy()

    def start_offboard(
        self,
        sp: VelocitySetpoint,
        prestream_s: float = 0.5,
        rate_hz: float = 20.0,
    ) -> None:
        """Stream ``sp`` for ``prestream_s`` then switch to OFFBOARD (PX4) / GUIDED (ArduPilot).

        PX4 refuses OFFBOARD unless setpoints already stream. In lockstep the
        pre-stream is ``prestream_s * rate_hz`` steps (vehicle time) and the
        call returns right after the switch; in real time it is wall-clock
        time and one more setpoint follows the switch.
        """
        self.connection.require()
        frames = self.frames
        n = max(1, int(round(prestream_s * rate_hz)))
        for _ in range(n):
            if frames.lockstep:
                frames.step(sp)
            else:
                frames.send_setpoint(sp)
                self.connection.listen(1.0 / rate_hz)
        self.set_mode("OFFBOARD")
        if not frames.lockstep:
            frames.send_setpoint(sp)

    def hold(self) -> None:
        """Stop and hold position (PX4 AUTO.LOITER, ArduCopter BRAKE)."""
        self.set_mode("HOLD")

    def return_to_launch(self) -> None:
        """Switch to RTL (PX4 AUTO.RTL, ArduCopter RTL)."""
        self.set_mode("RTL")

    def land(
        self, wait: bool = True, timeout_s: float = 60.0, tick: Callable[[], None] | None = None
    ) -> None:
        """Switch to LAND; with ``wait`` return once the landed state is ON_GROUND."""
        self.set_mode("LAND")
        if wait:
            self.wait_until(lambda t: t.on_ground, timeout_s, "landing", tick)
