"""MANUAL_CONTROL sticks flown as PX4 flies them in POSCTL and ALTCTL: as velocity commands.

PX4's position mode turns the pitch/roll sticks into a horizontal velocity in
the heading frame (up to MPC_VEL_MANUAL), the throttle stick into a climb or
descent rate around its centre (up to MPC_Z_VEL_MAX_UP / _DN) and the yaw
stick into a yaw rate (up to MPC_MAN_Y_MAX); centred sticks hold the position
and altitude. Altitude mode is the same here, except that centred sticks stop
(velocity 0) instead of locking the horizontal position. No MAVLink here but
MANUAL_CONTROL's scaling (x, y, r in -1000..1000, z in 0..1000).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..state import Setpoint, VehicleState

MAX_MANUAL_SPEED_M_S = 10.0  # PX4 MPC_VEL_MANUAL
MAX_MANUAL_YAW_RATE = math.radians(150.0)  # PX4 MPC_MAN_Y_MAX
DEADBAND = 0.1  # PX4 MPC_HOLD_DZ: sticks this close to centre hold
STICK_TIMEOUT_S = 0.5  # PX4 COM_RC_LOSS_T: no MANUAL_CONTROL this long = manual control lost
LOCK_SPEED_M_S = 0.5
"""Centred sticks brake (velocity 0) and lock the position once slower than this, as PX4."""


@dataclass(frozen=True)
class Sticks:
    """Normalised sticks: forward, right, throttle (0..1, 0.5 centre), yaw (all -1..1 else)."""

    forward: float
    right: float
    throttle: float
    yaw: float
    time_s: float

    @classmethod
    def from_message(cls, x: int, y: int, z: int, r: int, time_s: float) -> Sticks:
        """MANUAL_CONTROL's fields; INT16_MAX ("invalid") reads as centred."""

        def axis(v: int, centre: float = 0.0) -> float:
            return centre if v == 0x7FFF else max(-1.0, min(1.0, v / 1000.0))

        return cls(axis(x), axis(y), axis(z, 0.5), axis(r), time_s)


class StickFlight:
    """The setpoint of the sticks in a velocity stick mode, with the holds of centred sticks."""

    def __init__(self) -> None:
        self.sticks: Sticks | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the holds (a new mode or a new episode)."""
        self._xy: tuple[float, float] | None = None
        self._z: float | None = None
        self._yaw: float | None = None

    def fresh(self, now_s: float) -> bool:
        """Sticks arrived within the manual-control timeout."""
        s = self.sticks
        return s is not None and now_s - s.time_s <= STICK_TIMEOUT_S

    def setpoint(
        self, st: VehicleState, max_climb: float, max_descent: float, hold_position: bool
    ) -> Setpoint:
        """What the sticks fly now (``hold_position``: POSCTL's position lock when centred)."""
        s = self.sticks
        if s is None:
            s = Sticks(0.0, 0.0, 0.5, 0.0, st.time_s)
        x, y, z = st.position
        heading = st.euler[2]
        fwd, right = _dead(s.forward), _dead(s.right)
        vx = vy = vz = math.nan
        px = py = pz = math.nan
        vh = math.hypot(st.velocity[0], st.velocity[1])
        if fwd or right or not hold_position or (self._xy is None and vh > LOCK_SPEED_M_S):
            self._xy = None
            c, sn = math.cos(heading), math.sin(heading)
            speed = MAX_MANUAL_SPEED_M_S
            # heading frame -> ENU: forward along the heading, right 90 degrees clockwise
            vx = speed * (fwd * c + right * sn)
            vy = speed * (fwd * sn - right * c)
        else:
            if self._xy is None:
                self._xy = (x, y)
            px, py = self._xy
        climb = _dead(2.0 * (s.throttle - 0.5))
        if climb or (self._z is None and abs(st.velocity[2]) > LOCK_SPEED_M_S):
            self._z = None
            vz = climb * (max_climb if climb > 0 else max_descent)
        else:
            if self._z is None:
                self._z = z
            pz = self._z
        yaw_stick = _dead(s.yaw)
        if yaw_stick:
            self._yaw = None
            # yaw stick right = clockwise from above = negative ENU yaw rate
            return Setpoint(
                x=px, y=py, z=pz, vx=vx, vy=vy, vz=vz, yaw_rate=-yaw_stick * MAX_MANUAL_YAW_RATE
            )
        if self._yaw is None:
            self._yaw = heading
        return Setpoint(x=px, y=py, z=pz, vx=vx, vy=vy, vz=vz, yaw=self._yaw)


def _dead(v: float) -> float:
    """Zero inside the deadband, rescaled outside it so full deflection stays 1."""
    if abs(v) <= DEADBAND:
        return 0.0
    return math.copysign((abs(v) - DEADBAND) / (1.0 - DEADBAND), v)
