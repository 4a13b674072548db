"""COMMAND_LONG / COMMAND_INT handling of the autopilot component, each answered by COMMAND_ACK.

A command becomes a ``Command`` (both encodings alike), goes to its handler,
and the ``Reply`` becomes the ACK. Handlers run the command; the ACK says
ACCEPTED, or why not, with the result codes the flavour uses. Work that must
follow the ACK on the wire (a requested message, a telemetry frame) is in
``Reply.after``. Commands the vehicle does not know are UNSUPPORTED.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from .command_reply import (
    ACCEPTED,
    DENIED,
    GLOBAL_AMSL,
    GLOBAL_RELATIVE,
    UNSUPPORTED,
    UNSUPPORTED_FRAME,
    Command,
    Reply,
)
from .commander import Commander
from .failures import Failures
from .flavour import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Behaviour
from .geo import GeoOrigin
from .mission_flight import MissionFlight
from .telemetry_streams import TelemetryStreams

FORCE_MAGIC = 21196
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces arming or disarming."""

_INT32_MAX_DEG = (2**31 - 1) * 1e-7
"""COMMAND_INT's "not given" x / y, as ``Command.from_int`` scales it."""


class CommandHandler:
    """Runs the autopilot's commands: on the commander, the mission flight, the failures
    and the telemetry streams (message intervals and requested messages).

    ``geo`` gives the vehicle's current ``GeoOrigin``; ``send_autopilot_version`` sends
    AUTOPILOT_VERSION; ``lockstep``: the frame marker's interval cannot be changed.
    """

    def __init__(
        self,
        commander: Commander,
        mission_flight: MissionFlight,
        failures: Failures,
        telemetry: TelemetryStreams,
        geo: Callable[[], GeoOrigin],
        send_autopilot_version: Callable[[], None],
        lockstep: bool,
    ) -> None:
        self.ap = commander
        self.mission_flight = mission_flight
        self.failures = failures
        self.telemetry = telemetry
        self.geo = geo
        self.send_autopilot_version = send_autopilot_version
        self.lockstep = lockstep
        c = mavlink
        self._handlers: dict[int, Callable[[Command], Reply]] = {
            c.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            c.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            c.MAV_CMD_NAV_LAND: self._land,
            c.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._rtl,
            c.MAV_CMD_DO_SET_MODE: self._set_mode,
            c.MAV_CMD_DO_REPOSITION: self._reposition,
            c.MAV_CMD_DO_SET_HOME: self._set_home,
            c.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            c.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            c.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            c.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_interval,
            c.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._capabilities,
            c.MAV_CMD_MISSION_START: self._mission_start,
            c.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            c.MAV_CMD_DO_ORBIT: self._orbit,
            c.MAV_CMD_DO_SET_ROI_LOCATION: self._roi_location,
            c.MAV_CMD_DO_SET_ROI_NONE: self._roi_none,
            c.MAV_CMD_DO_SET_ROI: self._roi,
            c.MAV_CMD_DO_FLIGHTTERMINATION: self._terminate,
            c.MAV_CMD_REQUEST_PROTOCOL_VERSION: self._protocol_version,
            c.MAV_CMD_GET_HOME_POSITION: self._home_position,
            c.MAV_CMD_INJECT_FAILURE: self._inject_failure,
        }

    def handle(self, cmd: Command) -> Reply:
        """The reply to one command addressed to the autopilot."""
        handler = self._handlers.get(cmd.command)
        if handler is None:
            return Reply(UNSUPPORTED, "unsupported command")
        return handler(cmd)

    # -- flight ------------------------------------------------------------------------
    def _arm_disarm(self, cmd: Command) -> Reply:
        force = math.isfinite(cmd.p2) and round(cmd.p2) == FORCE_MAGIC
        ap = self.ap
        if cmd.p1 == 1.0:
            return Reply(*ap.arm(force))
        if cmd.p1 == 0.0:
            return Reply(*ap.disarm(force))
        return Reply(DENIED, f"param1 {cmd.p1!r} is neither 0 (disarm) nor 1 (arm)")

    def _takeoff(self, cmd: Command) -> Reply:
        ap = self.ap
        alt = cmd.p7
        if cmd.is_int:
            if cmd.frame in GLOBAL_AMSL:
                amsl = True
            elif cmd.frame in GLOBAL_RELATIVE:
                amsl = False
            else:
                return Reply(UNSUPPORTED_FRAME, f"frame {cmd.frame} not supported for takeoff")
        else:
            amsl = ap.flavour.takeoff_altitude_amsl
            if not amsl and math.isfinite(alt) and alt <= 0.0:
                alt = math.nan
        rel = alt - ap.home_amsl_m() if amsl else alt
        if amsl and math.isfinite(rel) and rel < 0.5:
            # PX4 takes an AMSL altitude at or below home (as ground stations written for
            # ArduPilot's relative altitude send) as "use the default takeoff altitude"
            rel = math.nan
        return Reply(*ap.takeoff(rel))

    def _land(self, cmd: Command) -> Reply:
        return Reply(*self.ap.land())

    def _rtl(self, cmd: Command) -> Reply:
        return Reply(*self.ap.return_to_launch())

    def _set_mode(self, cmd: Command) -> Reply:
        ap = self.ap
        if not math.isfinite(cmd.p1) or not int(cmd.p1) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Reply(DENIED, "only custom modes (base mode flag 1) are supported")
        mode = ap.flavour.mode_from_command(cmd.p2, cmd.p3)
        if mode is None:
            return Reply(DENIED, f"no mode {cmd.p2:g}/{cmd.p3:g} in {ap.flavour.name}")
        return Reply(*ap.set_mode(mode))

    def _reposition(self, cmd: Command) -> Reply:
        point = self._local_point(cmd, int32_unset=False)
        if isinstance(point, Reply):
            return point
        ap = self.ap
        if cmd.p1 > 0 and math.isfinite(cmd.p1):
            ap.s["cruise_speed_m_s"] = cmd.p1
        yaw = math.radians(cmd.p4) if math.isfinite(cmd.p4) else math.nan
        return Reply(*ap.reposition(*point, yaw))

    def _local_point(
        self, cmd: Command, amsl: bool = False, int32_unset: bool = True
    ) -> tuple[float, float, float] | Reply:
        """p5/p6/p7 (lat, lon, alt in the command's frame) as local NED; NaN where not given.

        ``int32_unset``: COMMAND_INT's INT32_MAX for x/y means "not given", as NaN
        does in COMMAND_LONG (else it is a coordinate, out of range).
        ``amsl``: the altitude is AMSL whatever the global frame says."""
        geo = self.geo()
        frame = cmd.frame
        if cmd.is_int and frame not in GLOBAL_AMSL | GLOBAL_RELATIVE:
            return Reply(UNSUPPORTED_FRAME, f"frame {frame} not supported")
        lat, lon, alt = cmd.p5, cmd.p6, cmd.p7
        if int32_unset and cmd.is_int and (lat == _INT32_MAX_DEG or lon == _INT32_MAX_DEG):
            lat = lon = math.nan
        n = e = d = math.nan
        if math.isfinite(lat) and math.isfinite(lon):
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                return Reply(DENIED, "latitude or longitude out of range")
            n, e, _ = geo.to_local(lat, lon, geo.alt_m)
        if math.isfinite(alt):
            relative = cmd.is_int and frame in GLOBAL_RELATIVE and not amsl
            d = self.ap.home_ned[2] - alt if relative else geo.alt_m - alt
        return n, e, d

    def _orbit(self, cmd: Command) -> Reply:
        # PX4 reads DO_ORBIT's altitude as AMSL in any global frame; MAVSDK's do_orbit sends
        # its absolute altitude in MAV_FRAME_GLOBAL_RELATIVE_ALT
        point = self._local_point(cmd, amsl=True)
        if isinstance(point, Reply):
            return point
        return Reply(*self.ap.orbit(cmd.p1, cmd.p2, cmd.p3, *point))

    def _roi_location(self, cmd: Command) -> Reply:
        point = self._local_point(cmd)
        if isinstance(point, Reply):
            return point
        if not (math.isfinite(point[0]) and math.isfinite(point[1])):
            return Reply(DENIED, "DO_SET_ROI_LOCATION needs latitude and longitude")
        return Reply(*self.ap.set_roi(*point))

    def _roi_none(self, cmd: Command) -> Reply:
        return Reply(*self.ap.set_roi(math.nan, math.nan, math.nan))

    def _roi(self, cmd: Command) -> Reply:
        """The older MAV_CMD_DO_SET_ROI: p1 MAV_ROI_NONE or MAV_ROI_LOCATION only."""
        if cmd.p1 == mavlink.MAV_ROI_NONE:
            return self._roi_none(cmd)
        if cmd.p1 == mavlink.MAV_ROI_LOCATION:
            return self._roi_location(cmd)
        return Reply(UNSUPPORTED, f"ROI mode {cmd.p1:g} not supported (no mission, no target)")

    def _terminate(self, cmd: Command) -> Reply:
        return Reply(*self.ap.terminate(cmd.p1))

    def _inject_failure(self, cmd: Command) -> Reply:
        return Reply(*self.failures.inject_command(cmd.p1, cmd.p2, cmd.p3))

    def _protocol_version(self, cmd: Command) -> Reply:
        if cmd.p1 != 1.0:
            return Reply(ACCEPTED)
        return Reply(ACCEPTED, after=self.telemetry.send_protocol_version)

    def _home_position(self, cmd: Command) -> Reply:
        return Reply(ACCEPTED, after=self.telemetry.send_home_position)

    def _set_home(self, cmd: Command) -> Reply:
        if cmd.p1 == 1.0:
            return Reply(*self.ap.set_home(math.nan, math.nan, math.nan))
        if not all(math.isfinite(x) for x in (cmd.p5, cmd.p6, cmd.p7)):
            return Reply(DENIED, "DO_SET_HOME needs latitude, longitude and altitude")
        n, e, d = self.geo().to_local(cmd.p5, cmd.p6, cmd.p7)
        return Reply(*self.ap.set_home(n, e, d))

    def _change_speed(self, cmd: Command) -> Reply:
        speed = cmd.p2
        if not math.isfinite(speed) or speed == -1.0:
            return Reply(ACCEPTED)
        if not 0.0 < speed <= self.ap.s["max_speed_m_s"]:
            return Reply(DENIED, f"speed {speed!r} out of range")
        self.ap.s["cruise_speed_m_s"] = speed
        return Reply(ACCEPTED)

    def _mission_start(self, cmd: Command) -> Reply:
        ap = self.ap
        if why := ap.nav.mission_refusal():
            ap.notify(mavlink.MAV_SEVERITY_CRITICAL, f"Mission start denied: {why}")
            return Reply(DENIED, why)
        flight = self.mission_flight
        if math.isfinite(cmd.p1) and cmd.p1 >= flight.first:
            if not flight.set_current(int(cmd.p1)):
                return Reply(DENIED, f"no mission item {cmd.p1:g}")
        if ap.mode.behaviour is Behaviour.MISSION:
            flight.enter()
            return Reply(ACCEPTED)
        mode = next(m for m in ap.flavour.modes if m.behaviour is Behaviour.MISSION)
        return Reply(*ap.set_mode(mode))

    def _set_mission_current(self, cmd: Command) -> Reply:
        flight = self.mission_flight
        if cmd.p1 == -1.0:
            return Reply(ACCEPTED, after=flight.send_current)
        seq = int(cmd.p1) if math.isfinite(cmd.p1) else -2
        if not flight.first <= seq < len(flight.items):
            return Reply(DENIED, f"no mission item {cmd.p1!r}")
        return Reply(ACCEPTED, after=lambda: flight.set_current(seq))

    # -- messages ----------------------------------------------------------------------
    def _msg_id(self, value: float) -> int:
        if not math.isfinite(value) or value < 0 or value > 0xFFFFFF or value != int(value):
            return -1
        return int(value)

    def _request_message(self, cmd: Command) -> Reply:
        msg_id = self._msg_id(cmd.p1)
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return Reply(ACCEPTED, after=self.send_autopilot_version)
        if msg_id == mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            wanted = self._msg_id(cmd.p2)
            if wanted < 0 or wanted > 0xFFFF:
                return Reply(DENIED, f"message id {cmd.p2!r} invalid")
            return Reply(ACCEPTED, after=lambda: self.telemetry.send_interval(wanted))
        stream = self.telemetry.by_id.get(msg_id)
        if stream is None:
            return Reply(DENIED, f"message {cmd.p1:g} cannot be requested")
        return Reply(ACCEPTED, after=stream.send_once)

    def _set_interval(self, cmd: Command) -> Reply:
        msg_id = self._msg_id(cmd.p1)
        if msg_id not in self.telemetry.by_id:
            return Reply(DENIED, f"message {cmd.p1:g} is not a stream of this vehicle")
        if self.lockstep and msg_id == self.telemetry.FRAME_MARKER and cmd.p2 != 0:
            return Reply(DENIED, "LOCAL_POSITION_NED closes every lockstep frame")
        if not self.telemetry.set_interval(msg_id, cmd.p2):
            return Reply(DENIED, f"interval {cmd.p2!r} invalid")
        return Reply(ACCEPTED)

    def _get_interval(self, cmd: Command) -> Reply:
        msg_id = self._msg_id(cmd.p1)
        if msg_id < 0 or msg_id > 0xFFFF:
            return Reply(DENIED, f"message id {cmd.p1!r} invalid")
        return Reply(ACCEPTED, after=lambda: self.telemetry.send_interval(msg_id))

    def _capabilities(self, cmd: Command) -> Reply:
        if cmd.p1 != 1.0:
            return Reply(ACCEPTED)
        return Reply(ACCEPTED, after=self.send_autopilot_version)
