"""Attitude messages: SET_ATTITUDE_TARGET in, the quaternion of ATTITUDE_QUATERNION out.

Quaternions on MAVLink are [w, x, y, z] of the FRD body in NED. The simulator
wants an ``AttitudeTarget`` (a FLU-body-to-ENU rotation matrix, FLU rates and
a collective thrust); the frame change goes through ``frames`` on Euler
angles, the quaternion algebra (ZYX Euler angles, as MAVLink uses) is here.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from ..frames import euler_enu_to_ned, euler_ned_to_enu, flu_to_frd
from ..state import AttitudeTarget
from .setpoints import SetpointError

IGNORE_ROLL_RATE, IGNORE_PITCH_RATE, IGNORE_YAW_RATE = 1, 2, 4
IGNORE_THRUST = 64
IGNORE_ATTITUDE = 128
IGNORE_RATES = IGNORE_ROLL_RATE | IGNORE_PITCH_RATE | IGNORE_YAW_RATE


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """[w, x, y, z] of the rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quaternion(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) of a unit quaternion [w, x, y, z]."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotation_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """Rz(yaw) Ry(pitch) Rx(roll), row-major."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )


def ned_quaternion(euler_enu: tuple[float, float, float]) -> tuple[float, ...]:
    """[w, x, y, z] of the FRD body in NED from the simulator's ENU/FLU Euler angles."""
    return quaternion_from_euler(*euler_enu_to_ned(*euler_enu))


def thrust_fraction(command: float, model_factor: float) -> float:
    """The share of the rotors' maximum thrust a normalised thrust command (0..1) gives.

    The autopilot turns the command into a motor signal s with its thrust model
    (PX4's THR_MDL_FAC, ArduCopter's MOT_THST_EXPO: f s^2 + (1 - f) s = command), and
    the rotors, whose speed follows the signal as in PX4 SITL's Gazebo motor model,
    give s^2 of their maximum. With PX4's default (0) the command is the signal, and
    a quadrotor hovering at 36 % of its maximum thrust needs a command of 0.6.
    """
    u = 0.0 if command <= 0.0 else 1.0 if command >= 1.0 else command
    f = 0.0 if model_factor <= 0.0 else 1.0 if model_factor >= 1.0 else model_factor
    s = u if f == 0.0 else (-(1.0 - f) + math.sqrt((1.0 - f) ** 2 + 4.0 * f * u)) / (2.0 * f)
    return s * s


def decode_attitude_target(
    msg: mavlink.MAVLink_set_attitude_target_message,
    max_yaw_rate: float,
    thrust_model_factor: float = 0.0,
) -> AttitudeTarget:
    """SET_ATTITUDE_TARGET -> ``AttitudeTarget``; raises ``SetpointError`` when refused.

    The thrust goes through ``thrust_fraction`` with ``thrust_model_factor``.

    An attitude with thrust flies the attitude loop (a given yaw rate is a
    feed-forward); with the attitude ignored, the given body rates (an ignored
    one is 0) and thrust fly the rate loop. The thrust must be given (0..1).
    """
    mask = msg.type_mask
    if mask & IGNORE_THRUST:
        raise SetpointError("attitude targets need a thrust (type_mask bit 64 set)")
    if mask & IGNORE_ATTITUDE and mask & IGNORE_RATES == IGNORE_RATES:
        raise SetpointError("attitude target gives neither an attitude nor body rates")
    thrust = msg.thrust
    if not math.isfinite(thrust):
        raise SetpointError(f"thrust is {thrust!r}")
    rates_frd = []
    for bit, value in (
        (IGNORE_ROLL_RATE, msg.body_roll_rate),
        (IGNORE_PITCH_RATE, msg.body_pitch_rate),
        (IGNORE_YAW_RATE, msg.body_yaw_rate),
    ):
        if mask & bit:
            rates_frd.append(math.nan)
        elif not math.isfinite(value):
            raise SetpointError(f"body rate is {value!r}")
        else:
            rates_frd.append(value)
    r_yaw = rates_frd[2]
    if not math.isnan(r_yaw):
        rates_frd[2] = max(-max_yaw_rate, min(max_yaw_rate, r_yaw))
    rates = flu_to_frd(*rates_frd)
    rotation = None
    if not mask & IGNORE_ATTITUDE:
        w, x, y, z = msg.q
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not math.isfinite(norm) or norm < 0.5:
            raise SetpointError("attitude quaternion is not a rotation")
        euler_ned = euler_from_quaternion(w / norm, x / norm, y / norm, z / norm)
        rotation = rotation_from_euler(*euler_ned_to_enu(*euler_ned))
    return AttitudeTarget(rotation, rates, thrust_fraction(thrust, thrust_model_factor))
