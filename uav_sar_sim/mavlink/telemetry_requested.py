"""Telemetry that is off by default or sent only in some modes.

ATTITUDE_QUATERNION, SYSTEM_TIME and PROTOCOL_VERSION go out when requested
(MAV_CMD_REQUEST_MESSAGE, SET_MESSAGE_INTERVAL, REQUEST_PROTOCOL_VERSION);
ORBIT_EXECUTION_STATUS streams while the vehicle orbits. PROTOCOL_VERSION
(id 300) is not in pymavlink's common dialect, so its message is defined here
from the MAVLink definition.
"""

from __future__ import annotations

import struct
import time

from pymavlink.dialects.v20 import common as mavlink

from ..frames import flu_to_frd
from .attitude import ned_quaternion
from .flavour import Behaviour
from .telemetry_messages import VehicleView

MAVLINK_MSG_ID_PROTOCOL_VERSION = 300
MESSAGE_IDS = {"PROTOCOL_VERSION": MAVLINK_MSG_ID_PROTOCOL_VERSION}
"""Stream ids pymavlink's common dialect does not name."""


class ProtocolVersionMessage(mavlink.MAVLink_message):
    """PROTOCOL_VERSION (300): MAVLink versions spoken, and the definitions' hashes."""

    id = MAVLINK_MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = [
        "version",
        "min_version",
        "max_version",
        "spec_version_hash",
        "library_version_hash",
    ]
    ordered_fieldnames = fieldnames
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")

    def __init__(self, version: int, min_version: int, max_version: int) -> None:
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = [0] * 8
        self.library_version_hash = [0] * 8

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(
            self.version,
            self.min_version,
            self.max_version,
            *self.spec_version_hash,
            *self.library_version_hash,
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


class RequestedMessages:
    """Builders of the on-request and mode-dependent messages (a part of ``TelemetryStreams``)."""

    def __init__(self, vehicle: VehicleView) -> None:
        self.v = vehicle
        self._build_requested()

    def _build_requested(self) -> None:
        self._quaternion = mavlink.MAVLink_attitude_quaternion_message(
            0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0, 0.0, 0.0, 0.0]
        )
        self._system_time = mavlink.MAVLink_system_time_message(0, 0)
        self._orbit = mavlink.MAVLink_orbit_execution_status_message(
            0, 0.0, mavlink.MAV_FRAME_GLOBAL, 0, 0, 0.0
        )
        self._protocol = ProtocolVersionMessage(200, 100, 200)
        self._unix_at_boot = time.time()

    def restart_clock(self) -> None:
        """A new episode is a reboot: SYSTEM_TIME's boot time is now."""
        self._unix_at_boot = time.time()

    def send_attitude_quaternion(self) -> None:
        st = self.v.sim.state
        m = self._quaternion
        m.time_boot_ms = max(0, min(2**32 - 1, round(st.time_s * 1000.0)))
        m.q1, m.q2, m.q3, m.q4 = ned_quaternion(st.euler)
        m.rollspeed, m.pitchspeed, m.yawspeed = flu_to_frd(*st.body_rates)
        self.v.send(m)

    def send_system_time(self) -> None:
        """UNIX time = the wall clock at the episode's start + simulation time."""
        t = self.v.sim.state.time_s
        m = self._system_time
        m.time_boot_ms = max(0, min(2**32 - 1, round(t * 1000.0)))
        m.time_unix_usec = int((self._unix_at_boot + t) * 1e6)
        self.v.send(m)

    def send_orbit_execution_status(self) -> None:
        """The orbit being flown (nothing when not orbiting): radius, centre lat/lon/alt AMSL."""
        v = self.v
        ap = v.autopilot
        orbit = ap.nav.orbit
        if orbit is None or ap.mode.behaviour is not Behaviour.ORBIT:
            return
        n, e, d = v.frame.ned(orbit.cx, orbit.cy, orbit.z)
        m = self._orbit
        m.time_usec = max(0, int(v.sim.state.time_s * 1e6))
        m.radius = orbit.radius
        m.x, m.y = v.geo.to_global_e7(n, e)
        m.z = v.geo.alt_m - d
        v.send(m)

    def send_protocol_version(self) -> None:
        self.v.send(self._protocol)
