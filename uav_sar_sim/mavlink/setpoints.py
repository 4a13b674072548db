"""Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT -> the simulator's Setpoint.

Checks what PX4 checks (frame, type_mask, finite values) and a little more
(position range, no force targets), clamps velocities to the vehicle's
limits, and converts NED to the simulator's ENU through ``frames``.
Accelerations are feed-forwards to the velocity loop, or the command itself on
an axis with neither position nor velocity (MAVSDK ``set_acceleration_ned``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from ..frames import LocalFrame, flu_to_frd, ned_to_enu, yaw_ned_to_enu
from ..state import Setpoint
from .geo import GeoOrigin

IGNORE_X, IGNORE_Y, IGNORE_Z = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_AX, IGNORE_AY, IGNORE_AZ = 64, 128, 256
IGNORE_ACCEL = IGNORE_AX | IGNORE_AY | IGNORE_AZ
FORCE_SET = 512
IGNORE_YAW, IGNORE_YAW_RATE = 1024, 2048
IGNORE_POSITION = IGNORE_X | IGNORE_Y | IGNORE_Z
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ

LOCAL_FRAMES = {
    mavlink.MAV_FRAME_LOCAL_NED: "LOCAL_NED",
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED",
    mavlink.MAV_FRAME_BODY_NED: "BODY_NED",
    mavlink.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED",
}
_OFFSET_FRAMES = {mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED}
_BODY_FRAMES = {mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED}

# altitude reference of each frame SET_POSITION_TARGET_GLOBAL_INT accepts
GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL: "amsl",
    mavlink.MAV_FRAME_GLOBAL_INT: "amsl",
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: "home",
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "home",
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: "terrain",
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "terrain",
}


class SetpointError(ValueError):
    """A setpoint the vehicle refuses; the message says why."""


@dataclass
class SetpointLimits:
    """Clamps and ranges for offboard setpoints (SI; vertical speeds positive)."""

    max_speed_m_s: float
    max_climb_m_s: float
    max_descent_m_s: float
    max_yaw_rate_rad_s: float
    max_position_m: float
    max_altitude_m: float


def _check_mask(mask: int) -> None:
    if mask & FORCE_SET:
        raise SetpointError("force setpoints (type_mask bit 512) are not supported")
    if (
        mask & IGNORE_POSITION == IGNORE_POSITION
        and mask & IGNORE_VELOCITY == IGNORE_VELOCITY
        and mask & IGNORE_ACCEL == IGNORE_ACCEL
    ):
        raise SetpointError("type_mask gives neither a position, a velocity nor an acceleration")


def _accel(msg, mask: int) -> tuple[float, float, float]:
    """The acceleration the mask gives (NED, m/s^2; NaN where ignored)."""
    nan = math.nan
    return (
        _finite("afx", msg.afx) if not mask & IGNORE_AX else nan,
        _finite("afy", msg.afy) if not mask & IGNORE_AY else nan,
        _finite("afz", msg.afz) if not mask & IGNORE_AZ else nan,
    )


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise SetpointError(f"{name} is {value!r}")
    return value


def _clamp_velocity(
    vn: float, ve: float, vd: float, limits: SetpointLimits
) -> tuple[float, float, float]:
    h_n = 0.0 if math.isnan(vn) else vn
    h_e = 0.0 if math.isnan(ve) else ve
    big = max(abs(h_n), abs(h_e))
    if big > 0.0:
        norm = math.hypot(h_n / big, h_e / big) * big
        vmax = limits.max_speed_m_s
        if norm > vmax:
            k = vmax / norm
            vn = vn * k if not math.isnan(vn) else vn
            ve = ve * k if not math.isnan(ve) else ve
    if not math.isnan(vd):
        vd = min(max(vd, -limits.max_climb_m_s), limits.max_descent_m_s)
    return vn, ve, vd


def _finish(
    mask: int,
    n: float,
    e: float,
    d: float,
    vn: float,
    ve: float,
    vd: float,
    yaw: float,
    yaw_rate: float,
    limits: SetpointLimits,
    local: LocalFrame | None,
    accel: tuple[float, float, float],
) -> tuple[Setpoint, bool]:
    lim = limits
    an, ae, ad = accel
    max_pos = lim.max_position_m
    if (not math.isnan(n) and abs(n) > max_pos) or (not math.isnan(e) and abs(e) > max_pos):
        raise SetpointError("position out of range")
    if not math.isnan(d) and abs(d) > lim.max_altitude_m:
        raise SetpointError("altitude out of range")
    vn, ve, vd = _clamp_velocity(vn, ve, vd, lim)
    if math.isnan(n) and math.isnan(vn) and math.isnan(an):
        vn = 0.0
    if math.isnan(e) and math.isnan(ve) and math.isnan(ae):
        ve = 0.0
    if math.isnan(d) and math.isnan(vd) and math.isnan(ad):
        vd = 0.0
    if not mask & IGNORE_YAW:
        yaw_enu = yaw_ned_to_enu(_finite("yaw", yaw))
        rate_enu = math.nan
    elif not mask & IGNORE_YAW_RATE:
        r = min(max(_finite("yaw_rate", yaw_rate), -lim.max_yaw_rate_rad_s), lim.max_yaw_rate_rad_s)
        yaw_enu = math.nan
        rate_enu = flu_to_frd(0.0, 0.0, r)[2]
    else:
        yaw_enu, rate_enu = math.nan, 0.0
    x, y, z = ned_to_enu(n, e, d) if local is None else local.enu(n, e, d)
    vx, vy, vz = ned_to_enu(vn, ve, vd)
    ax, ay, az = ned_to_enu(an, ae, ad)
    sp = Setpoint(
        x=x, y=y, z=z, vx=vx, vy=vy, vz=vz, yaw=yaw_enu, yaw_rate=rate_enu, ax=ax, ay=ay, az=az
    )
    return sp, math.isnan(n) and math.isnan(e)


def decode_local_ned(
    msg: mavlink.MAVLink_set_position_target_local_ned_message,
    position_ned: tuple[float, float, float],
    yaw_ned: float,
    limits: SetpointLimits,
    local: LocalFrame | None = None,
) -> tuple[Setpoint, bool]:
    """SET_POSITION_TARGET_LOCAL_NED -> (ENU Setpoint, horizontal velocity only).

    Positions are in ``local`` (the local frame; None: the world's) and offset
    frames add the vehicle's current position there; body frames rotate by its
    heading. Raises ``SetpointError`` for what the vehicle refuses.
    """
    mask = msg.type_mask
    _check_mask(mask)
    frame = msg.coordinate_frame
    if frame not in LOCAL_FRAMES:
        raise SetpointError(f"coordinate frame {frame} is not supported")
    nan = math.nan
    n = _finite("x", msg.x) if not mask & IGNORE_X else nan
    e = _finite("y", msg.y) if not mask & IGNORE_Y else nan
    d = _finite("z", msg.z) if not mask & IGNORE_Z else nan
    vn = _finite("vx", msg.vx) if not mask & IGNORE_VX else nan
    ve = _finite("vy", msg.vy) if not mask & IGNORE_VY else nan
    vd = _finite("vz", msg.vz) if not mask & IGNORE_VZ else nan
    an, ae, ad = _accel(msg, mask)
    if frame != mavlink.MAV_FRAME_LOCAL_NED:
        c, s = math.cos(yaw_ned), math.sin(yaw_ned)
        if frame in _BODY_FRAMES and (not math.isnan(an) or not math.isnan(ae)):
            f, r = (0.0 if math.isnan(an) else an), (0.0 if math.isnan(ae) else ae)
            an, ae = f * c - r * s, f * s + r * c
        if frame in _BODY_FRAMES and (not math.isnan(vn) or not math.isnan(ve)):
            f, r = (0.0 if math.isnan(vn) else vn), (0.0 if math.isnan(ve) else ve)
            vn, ve = f * c - r * s, f * s + r * c
        if frame in _OFFSET_FRAMES:
            if not math.isnan(n) or not math.isnan(e):
                f, r = (0.0 if math.isnan(n) else n), (0.0 if math.isnan(e) else e)
                if frame in _BODY_FRAMES:
                    f, r = f * c - r * s, f * s + r * c
                n, e = position_ned[0] + f, position_ned[1] + r
            if not math.isnan(d):
                d = position_ned[2] + d
    accel = (an, ae, ad)
    return _finish(mask, n, e, d, vn, ve, vd, msg.yaw, msg.yaw_rate, limits, local, accel)


def decode_global_int(
    msg: mavlink.MAVLink_set_position_target_global_int_message,
    geo: GeoOrigin,
    home_down_m: float,
    limits: SetpointLimits,
) -> tuple[Setpoint, bool]:
    """SET_POSITION_TARGET_GLOBAL_INT -> (ENU Setpoint, horizontal velocity only).

    Latitude and longitude go together; the altitude is AMSL, above home or
    above the (flat) terrain as the frame says.
    """
    mask = msg.type_mask
    _check_mask(mask)
    frame = msg.coordinate_frame
    ref = GLOBAL_FRAMES.get(frame)
    if ref is None:
        raise SetpointError(f"coordinate frame {frame} is not supported")
    nan = math.nan
    if (mask & IGNORE_X) != (mask & IGNORE_Y) >> 1:
        raise SetpointError("latitude and longitude must be given together")
    n = e = d = nan
    if not mask & IGNORE_X:
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise SetpointError("latitude or longitude out of range")
        n, e, _ = geo.to_local(lat, lon, geo.alt_m)
    if not mask & IGNORE_Z:
        alt = _finite("alt", msg.alt)
        if ref == "amsl":
            d = geo.alt_m - alt
        elif ref == "home":
            d = home_down_m - alt
        else:
            d = -alt
    vn = _finite("vx", msg.vx) if not mask & IGNORE_VX else nan
    ve = _finite("vy", msg.vy) if not mask & IGNORE_VY else nan
    vd = _finite("vz", msg.vz) if not mask & IGNORE_VZ else nan
    accel = _accel(msg, mask)
    return _finish(mask, n, e, d, vn, ve, vd, msg.yaw, msg.yaw_rate, limits, geo.frame, accel)
