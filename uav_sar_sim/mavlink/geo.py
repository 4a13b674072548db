"""Flat-earth mapping between the local NED frame and latitude, longitude and altitude.

The local origin (ENU/NED 0, 0, 0 on the ground) sits at the mission's
``[home]`` latitude, longitude and altitude AMSL. Over the 200 m world an
equirectangular projection about that point is exact to well under a
millimetre per metre; the formulas are in docs/PROTOCOL.md so a client can
invert them bit for bit.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6378137.0
"""WGS-84 equatorial radius, the radius of the flat-earth projection."""


class GeoOrigin:
    """Geodetic position of the local origin and the conversions about it."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.lat_deg = lat_deg
        self.lon_deg = lon_deg
        self.alt_m = alt_m
        self._deg_per_m_lat = math.degrees(1.0 / EARTH_RADIUS_M)
        self._deg_per_m_lon = math.degrees(1.0 / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
        self.lat_e7 = round(lat_deg * 1e7)
        self.lon_e7 = round(lon_deg * 1e7)
        self.alt_mm = round(alt_m * 1000.0)

    def to_global(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """Local NED (m) -> latitude (deg), longitude (deg), altitude AMSL (m)."""
        return (
            self.lat_deg + north * self._deg_per_m_lat,
            self.lon_deg + east * self._deg_per_m_lon,
            self.alt_m - down,
        )

    def to_global_e7(self, north: float, east: float) -> tuple[int, int]:
        """Local north, east (m) -> latitude, longitude in degE7 (as MAVLink carries them)."""
        return (
            round((self.lat_deg + north * self._deg_per_m_lat) * 1e7),
            round((self.lon_deg + east * self._deg_per_m_lon) * 1e7),
        )

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Latitude, longitude (deg), altitude AMSL (m) -> local NED (m)."""
        return (
            (lat_deg - self.lat_deg) / self._deg_per_m_lat,
            (lon_deg - self.lon_deg) / self._deg_per_m_lon,
            self.alt_m - alt_m,
        )
