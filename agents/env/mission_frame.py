"""The mission's frame on the agent side: positions about the mission's geodetic reference.

An autopilot reports positions in its local frame, whose origin is where it
booted (PX4, ArduPilot, and this project's simulator alike) and which it names
in GPS_GLOBAL_ORIGIN. The agent observes in the mission's frame: NED about the
mission's ``[home]`` point, the centre of the area. ``MissionFrame`` converts a
telemetry snapshot: the local origin's offset comes from GPS_GLOBAL_ORIGIN (or,
without it, from HOME_POSITION's latitude and longitude minus its local x, y),
the survivor straight from its latitude and longitude.

A vehicle that takes SET_GPS_GLOBAL_ORIGIN (PX4, ArduPilot before its origin
is set, the simulator always) can be asked to put its local origin at the
mission's reference (``origin_message``): its local frame is then the
mission's, bit for bit, and the conversion adds zeros.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from agents.link.vehicle_telemetry import Telemetry, geo_to_ned


class MissionFrame:
    """Maps a vehicle's local NED frame into the mission's NED frame.

    ``lat_deg``, ``lon_deg``, ``alt_m`` are the mission's reference point (its
    ``[home]``), taken to the degE7 grid MAVLink carries positions on.
    """

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.lat_deg = round(lat_deg * 1e7) * 1e-7
        self.lon_deg = round(lon_deg * 1e7) * 1e-7
        self.alt_m = round(alt_m * 1000.0) * 1e-3

    def origin_message(self, target_system: int) -> mavlink.MAVLink_set_gps_global_origin_message:
        """SET_GPS_GLOBAL_ORIGIN asking the vehicle for the mission's reference as its origin."""
        return mavlink.MAVLink_set_gps_global_origin_message(
            target_system,
            round(self.lat_deg * 1e7),
            round(self.lon_deg * 1e7),
            round(self.alt_m * 1000.0),
            0,
        )

    def _about_mission(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        return geo_to_ned(lat, lon, alt, self.lat_deg, self.lon_deg, self.alt_m)

    def offset(self, tel: Telemetry) -> tuple[float, float, float]:
        """Where the vehicle's local origin is in the mission's frame (NaN: not known yet)."""
        if not math.isnan(tel.origin_lat_deg):
            return self._about_mission(tel.origin_lat_deg, tel.origin_lon_deg, tel.origin_alt_m)
        hn, he, hd = tel.home_position_ned
        if math.isnan(tel.home_lat_deg) or math.isnan(hn):
            return (math.nan, math.nan, math.nan)
        n, e, d = self._about_mission(tel.home_lat_deg, tel.home_lon_deg, tel.home_alt_amsl_m)
        return n - hn, e - he, d - hd

    def view(self, tel: Telemetry) -> Telemetry:
        """A copy of ``tel`` with its positions (vehicle, home, survivor) in the mission's frame."""
        return self.convert(tel.copy())

    def convert(self, tel: Telemetry) -> Telemetry:
        """``view`` in place, for a snapshot the caller owns (what ``step`` returns)."""
        on, oe, od = self.offset(tel)
        n, e, d = tel.position_ned
        hn, he, hd = tel.home_position_ned
        survivor = tel.survivor_position_ned
        if not math.isnan(tel.survivor_lat_deg):
            survivor = self._about_mission(
                tel.survivor_lat_deg, tel.survivor_lon_deg, tel.survivor_alt_m
            )
        tel.position_ned = (n + on, e + oe, d + od)
        tel.home_position_ned = (hn + on, he + oe, hd + od)
        tel.survivor_position_ned = survivor
        return tel
