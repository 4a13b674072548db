"""The frame the policy was trained in: the mission area in the vehicle's local NED frame,
and the lidar as the policy's sectors."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from agents.env.mission_info import MissionInfo
from agents.fly.fly_config import FlyError
from agents.link.vehicle_telemetry import EARTH_RADIUS_M, Telemetry, geo_to_ned


@dataclass(frozen=True)
class AreaFrame:
    """The mission area in the vehicle's local NED frame, and geodetic -> local.

    ``ref_*`` is a point known both geodetically and locally (the local origin
    from GPS_GLOBAL_ORIGIN, or home from HOME_POSITION); ``centre_ne`` the
    centre of the area, local NED; ``source`` says where the centre came from.
    """

    ref_lat_deg: float
    ref_lon_deg: float
    ref_ne: tuple[float, float]
    centre_ne: tuple[float, float]
    half_size_m: tuple[float, float]
    source: str

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = geo_to_ned(lat_deg, lon_deg, 0.0, self.ref_lat_deg, self.ref_lon_deg, 0.0)
        return n + self.ref_ne[0], e + self.ref_ne[1]

    def to_geo(self, n: float, e: float) -> tuple[float, float]:
        """Local NED north, east -> latitude, longitude (the inverse of ``to_local``)."""
        lat = self.ref_lat_deg + math.degrees((n - self.ref_ne[0]) / EARTH_RADIUS_M)
        r_lon = EARTH_RADIUS_M * math.cos(math.radians(self.ref_lat_deg))
        return lat, self.ref_lon_deg + math.degrees((e - self.ref_ne[1]) / r_lon)

    def to_area(self, n: float, e: float) -> tuple[float, float]:
        return n - self.centre_ne[0], e - self.centre_ne[1]

    def inside(self, n: float, e: float, margin_m: float = 0.0) -> bool:
        an, ae = self.to_area(n, e)
        hn, he = self.half_size_m[1], self.half_size_m[0]
        return abs(an) <= hn - margin_m and abs(ae) <= he - margin_m


def area_frame(
    t: Telemetry,
    half_size_m: tuple[float, float],
    centre: tuple[float, float] | None,
    mission_home: tuple[float, float] | None = None,
) -> AreaFrame:
    """The area about ``centre`` (lat, lon), or the mission's own centre ``mission_home``
    when the vehicle's local origin lies inside that area (the vehicle is in the mission's
    world, as in this project's simulator, whose origin is the boot point), or
    GPS_GLOBAL_ORIGIN, or HOME_POSITION."""
    if math.isfinite(t.origin_lat_deg):
        ref = (t.origin_lat_deg, t.origin_lon_deg, (0.0, 0.0))
        default = ((0.0, 0.0), "GPS_GLOBAL_ORIGIN")
    elif math.isfinite(t.home_lat_deg) and math.isfinite(t.home_position_ned[0]):
        home_ne = (t.home_position_ned[0], t.home_position_ned[1])
        ref = (t.home_lat_deg, t.home_lon_deg, home_ne)
        default = (home_ne, "HOME_POSITION (the vehicle sent no GPS_GLOBAL_ORIGIN)")
    else:
        raise FlyError(
            "the vehicle sent neither GPS_GLOBAL_ORIGIN nor HOME_POSITION: "
            "no geodetic frame for the mission area and the survivor"
        )
    frame = AreaFrame(ref[0], ref[1], ref[2], default[0], half_size_m, default[1])
    if centre is None and mission_home is not None:
        at = AreaFrame(ref[0], ref[1], ref[2], frame.to_local(*mission_home), half_size_m, "")
        if at.inside(*ref[2]):
            return dataclasses.replace(at, source="the mission's [home]")
    if centre is None:
        return frame
    c = frame.to_local(*centre)
    return AreaFrame(
        ref[0], ref[1], ref[2], c, half_size_m, f"--area-centre {centre[0]:.7f},{centre[1]:.7f}"
    )


def policy_ranges(t: Telemetry, info: MissionInfo) -> tuple[np.ndarray, int]:
    """The lidar as the policy was trained on it: ``info.lidar_beams`` sectors from the nose,
    clockwise, each the nearest return in it (m, nothing seen = the lidar range).

    A sensor with the same beams is taken as it is; any other layout (other
    spacing, offset or a north-referenced frame) is binned into the sectors.
    Returns the ranges and the number of sectors no valid beam covered.
    """
    n = info.lidar_beams
    rmax = info.lidar_range_m
    r = np.asarray(t.lidar_ranges_m, dtype=np.float64)
    if r.size == 0:
        return np.full(n, rmax), n
    spacing = 2.0 * math.pi / n
    a = np.asarray(t.lidar_angles_rad, dtype=np.float64)
    if t.lidar_frame not in (mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_FRAME_BODY_NED):
        a = a - t.yaw
    k = np.round(a / spacing).astype(np.int64) % n
    exact = r.size == n and np.allclose(np.mod(a, 2.0 * math.pi), np.arange(n) * spacing)
    valid = ~np.isnan(r)
    ranges = np.full(n, np.inf)
    covered = np.zeros(n, dtype=bool)
    if exact:
        ranges = np.where(valid, r, np.inf)
        covered = valid
    else:
        np.minimum.at(ranges, k[valid], r[valid])
        covered[k[valid]] = True
    ranges = np.minimum(ranges, rmax)
    return ranges, int(n - covered.sum())
