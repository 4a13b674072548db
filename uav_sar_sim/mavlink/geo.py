"""Flat-earth mapping between the local NED frame and latitude, longitude and altitude.

The world is anchored at the mission's ``[home]`` latitude, longitude and
altitude AMSL (the world's NED 0, 0, 0, on the ground). The autopilot's local
frame (``frames.LocalFrame``) has its origin where the vehicle booted, as PX4
and ArduPilot have; ``GeoOrigin`` converts local coordinates, and
``GPS_GLOBAL_ORIGIN`` reports its ``lat_e7``/``lon_e7``/``alt_mm``. Over the
200 m world an equirectangular projection about the mission's point is exact
to well under a millimetre per metre; the formulas are in docs/protocol/links.md so
a client can invert them bit for bit.
"""

from __future__ import annotations

import math

from ..frames import LocalFrame

EARTH_RADIUS_M = 6378137.0
"""WGS-84 equatorial radius, the radius of the flat-earth projection."""


class GeoOrigin:
    """Geodetic position of the local origin and the conversions about it.

    ``lat_deg``, ``lon_deg``, ``alt_m`` anchor the world (the mission's home);
    ``frame`` says where the local origin sits in it (the world's own origin
    when None).
    """

    def __init__(
        self, lat_deg: float, lon_deg: float, alt_m: float, frame: LocalFrame | None = None
    ) -> None:
        self.ref_lat_deg = lat_deg
        self.ref_lon_deg = lon_deg
        self.ref_alt_m = alt_m
        self.frame = frame if frame is not None else LocalFrame()
        self._deg_per_m_lat = math.degrees(1.0 / EARTH_RADIUS_M)
        self._deg_per_m_lon = math.degrees(1.0 / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
        n0, e0, d0 = self.frame.origin_ned
        self.lat_deg = lat_deg + n0 * self._deg_per_m_lat
        self.lon_deg = lon_deg + e0 * self._deg_per_m_lon
        self.alt_m = alt_m - d0
        self.lat_e7 = round(self.lat_deg * 1e7)
        self.lon_e7 = round(self.lon_deg * 1e7)
        self.alt_mm = round(self.alt_m * 1000.0)

    def at_boot_point(self, north: float, east: float) -> GeoOrigin:
        """The local frame of a vehicle booting at world ``north``, ``east`` on the ground.

        The origin is moved to the nearest point of the degE7 grid (at most
        ~1 cm away), so that GPS_GLOBAL_ORIGIN, which carries degE7, names it
        exactly.
        """
        return self.at_e7(*self._world_e7(north, east))

    def at_e7(self, lat_e7: int, lon_e7: int) -> GeoOrigin:
        """The local frame whose origin is the degE7 point ``lat_e7``, ``lon_e7`` on the ground.

        The world's reference rounded to degE7 (what GPS_GLOBAL_ORIGIN said of
        it) stands for the reference itself: that origin is the world's frame
        exactly, with no offset.
        """
        ref_lat_e7, ref_lon_e7 = self._world_e7(0.0, 0.0)
        n0 = e0 = 0.0
        if lat_e7 != ref_lat_e7:
            n0 = (lat_e7 * 1e-7 - self.ref_lat_deg) / self._deg_per_m_lat
        if lon_e7 != ref_lon_e7:
            e0 = (lon_e7 * 1e-7 - self.ref_lon_deg) / self._deg_per_m_lon
        return GeoOrigin(
            self.ref_lat_deg, self.ref_lon_deg, self.ref_alt_m, LocalFrame((n0, e0, 0.0))
        )

    def _world_e7(self, north: float, east: float) -> tuple[int, int]:
        return (
            round((self.ref_lat_deg + north * self._deg_per_m_lat) * 1e7),
            round((self.ref_lon_deg + east * self._deg_per_m_lon) * 1e7),
        )

    def to_global(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """Local NED (m) -> latitude (deg), longitude (deg), altitude AMSL (m)."""
        n, e, d = self.frame.to_world_ned(north, east, down)
        return (
            self.ref_lat_deg + n * self._deg_per_m_lat,
            self.ref_lon_deg + e * self._deg_per_m_lon,
            self.ref_alt_m - d,
        )

    def to_global_e7(self, north: float, east: float) -> tuple[int, int]:
        """Local north, east (m) -> latitude, longitude in degE7 (as MAVLink carries them)."""
        f = self.frame
        return (
            round((self.ref_lat_deg + (north + f.north) * self._deg_per_m_lat) * 1e7),
            round((self.ref_lon_deg + (east + f.east) * self._deg_per_m_lon) * 1e7),
        )

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Latitude, longitude (deg), altitude AMSL (m) -> local NED (m)."""
        f = self.frame
        return (
            (lat_deg - self.ref_lat_deg) / self._deg_per_m_lat - f.north,
            (lon_deg - self.ref_lon_deg) / self._deg_per_m_lon - f.east,
            self.alt_m - alt_m,
        )
