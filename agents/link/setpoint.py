"""The setpoint the agent side sends: SET_POSITION_TARGET_LOCAL_NED's fields, NED, SI."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

NAN = math.nan

_IGNORE_X = mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
_IGNORE_Y = mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
_IGNORE_Z = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
_IGNORE_VZ = mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
_IGNORE_ACCEL = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
_IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_IGNORE_YAW_RATE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
TYPE_MASK_VELOCITY_YAW = _IGNORE_X | _IGNORE_Y | _IGNORE_Z | _IGNORE_ACCEL | _IGNORE_YAW_RATE
assert TYPE_MASK_VELOCITY_YAW == 0x09C7


@dataclass(frozen=True, slots=True)
class VelocitySetpoint:
    """NED velocity (m/s) and yaw (rad, clockwise from north); NaN leaves a field out.

    ``down`` (m, NED z) given instead of ``vd`` asks the vehicle to hold that
    altitude while flying the horizontal velocity (PX4 and this project's
    simulator honour it per axis; ArduPilot takes positions only as a whole,
    so keep ``down`` NaN there and command ``vd``). ``north`` and ``east`` (m,
    local NED) with ``down`` make it a position setpoint (velocities then feed
    forward; give all three for ArduPilot).
    """

    vn: float
    ve: float
    vd: float = 0.0
    yaw: float = NAN
    yaw_rate: float = NAN
    down: float = NAN
    north: float = NAN
    east: float = NAN

    def type_mask(self) -> int:
        """POSITION_TARGET_TYPEMASK of the fields given (0x09C7 for velocity + yaw)."""
        mask = _IGNORE_ACCEL
        if math.isnan(self.north):
            mask |= _IGNORE_X
        if math.isnan(self.east):
            mask |= _IGNORE_Y
        if math.isnan(self.down):
            mask |= _IGNORE_Z
        if math.isnan(self.vd):
            mask |= _IGNORE_VZ
        if math.isnan(self.yaw):
            mask |= _IGNORE_YAW
        if math.isnan(self.yaw_rate):
            mask |= _IGNORE_YAW_RATE
        return mask
