"""The agent's observation (paper eq. 1) from a telemetry snapshot, scaled to [-1, 1].

Layout (90 values for a 72-beam lidar), NED on the wire as MAVLink carries it:

| index | value | scale |
|---|---|---|
| 0, 1 | position north, east | / half the area side |
| 2, 3 | velocity north, east | / max speed |
| 4, 5 | heading as sin, cos | - |
| 6 | battery state of charge | 0..1 |
| 7, 8 | survivor velocity north, east | / 4 m/s (a running person) |
| 9, 10 | survivor position north, east | / half the area side |
| 11, 12 | survivor relative to the UAV, forward and right of its heading | / area side |
| 13 | horizontal distance to the survivor | / area diagonal |
| 14, 15 | survivor forward and right again, near field | / 20 m, clipped |
| 16, 17 | velocity forward and right of the heading | / max speed |
| 18.. | lidar ranges, beam 0 forward then clockwise | / lidar range |

Indices 11-17 are not in eq. 1; they are the same information (positions and
heading) put where a small network finds it. 14-15 repeat 11-12 at a 20 m scale:
at the 200 m scale the last metres of an approach (arrival is within 3.5 m) differ
by about 0.01, too little for the policy to resolve. 16-17 are the velocity in
the frame the action steers in, so braking toward the survivor is one product away.
"""

from __future__ import annotations

import math

import numpy as np

from agents.env.mission_info import MissionInfo
from agents.link.vehicle_telemetry import Telemetry

SURVIVOR_SPEED_SCALE_MPS = 4.0
BASE_SIZE = 18
NEAR_FIELD_M = 20.0


def observation_size(info: MissionInfo) -> int:
    return BASE_SIZE + info.lidar_beams


def lidar_ranges(tel: Telemetry, info: MissionInfo) -> np.ndarray:
    """Beam ranges in metres, nothing-seen and unknown beams at the lidar's range."""
    r = np.array(tel.lidar_ranges_m, dtype=np.float64)
    if r.size != info.lidar_beams:
        return np.full(info.lidar_beams, info.lidar_range_m)
    # the minimum first, in place: inf becomes the range, NaN and -inf stay not finite
    np.minimum(r, info.lidar_range_m, out=r)
    r[~np.isfinite(r)] = info.lidar_range_m
    return r


def survivor_offset(tel: Telemetry) -> tuple[float, float]:
    """Survivor minus UAV, north and east (m)."""
    return (
        tel.survivor_position_ned[0] - tel.position_ned[0],
        tel.survivor_position_ned[1] - tel.position_ned[1],
    )


def observe(tel: Telemetry, info: MissionInfo, ranges: np.ndarray | None = None) -> np.ndarray:
    """The observation vector (float32, every entry in [-1, 1])."""
    hx, hy = info.half_size_m
    side = 2.0 * max(hx, hy)
    diag = 2.0 * math.hypot(hx, hy)
    vmax = info.max_speed_mps
    n, e, _ = tel.position_ned
    vn, ve, _ = tel.velocity_ned
    yaw = tel.yaw
    dn, de = survivor_offset(tel)
    c, s = math.cos(yaw), math.sin(yaw)
    fwd, right = c * dn + s * de, -s * dn + c * de
    svn, sve, _ = tel.survivor_velocity_ned
    battery = tel.battery_remaining
    if ranges is None:
        ranges = lidar_ranges(tel, info)
    obs = np.empty(BASE_SIZE + ranges.size)
    obs[:BASE_SIZE] = (
        n / hx,
        e / hy,
        vn / vmax,
        ve / vmax,
        s,
        c,
        1.0 if math.isnan(battery) else battery,
        svn / SURVIVOR_SPEED_SCALE_MPS,
        sve / SURVIVOR_SPEED_SCALE_MPS,
        tel.survivor_position_ned[0] / hx,
        tel.survivor_position_ned[1] / hy,
        fwd / side,
        right / side,
        math.hypot(dn, de) / diag,
        fwd / NEAR_FIELD_M,
        right / NEAR_FIELD_M,
        (c * vn + s * ve) / vmax,
        (-s * vn + c * ve) / vmax,
    )
    np.divide(ranges, info.lidar_range_m, out=obs[BASE_SIZE:])
    # NaN (nothing known) reads 0; +-inf is clipped to +-1 like any large value
    obs[np.isnan(obs)] = 0.0
    np.clip(obs, -1.0, 1.0, out=obs)
    return obs.astype(np.float32)
