"""Orbit: fly a circle around a centre, as PX4's orbit mode does for MAV_CMD_DO_ORBIT.

``Orbit`` turns the vehicle's state into the setpoint of one control period: a
tangential velocity of the commanded speed, a radial velocity that pulls the
vehicle onto the circle, the centre's altitude and the heading the yaw
behaviour asks for. It is flown by the ordinary position/velocity controller;
no MAVLink here beyond the ORBIT_YAW_BEHAVIOUR numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..state import Setpoint, VehicleState

YAW_TO_CENTRE = 0  # ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER (PX4's default)
YAW_INITIAL = 1  # ORBIT_YAW_BEHAVIOUR_HOLD_INITIAL_HEADING
YAW_UNCONTROLLED = 2  # ORBIT_YAW_BEHAVIOUR_UNCONTROLLED
YAW_TANGENT = 3  # ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TANGENT_TO_CIRCLE
YAW_RC = 4  # ORBIT_YAW_BEHAVIOUR_RC_CONTROLLED: no sticks here, flown as UNCONTROLLED
YAW_BEHAVIOURS = (YAW_TO_CENTRE, YAW_INITIAL, YAW_UNCONTROLLED, YAW_TANGENT, YAW_RC)

DEFAULT_RADIUS_M = 10.0
DEFAULT_SPEED_M_S = 1.0
"""PX4 orbits at 1 m/s unless told otherwise (its orbit-mode documentation)."""
MIN_RADIUS_M = 1.0
MAX_RADIUS_M = 1000.0
"""PX4's radius range (MC_ORBIT_RAD_MAX is 1000 m)."""
MAX_CENTRIPETAL_M_S2 = 2.0
"""Speed is reduced so that v**2 / r stays below this (a gentle, trackable circle)."""
RADIAL_GAIN = 2.0
"""1/s: radial velocity per metre off the circle."""
RADIAL_INTEGRAL_GAIN = 0.5
"""1/s^2: the integral term that removes the velocity loop's steady lag in the turn."""
MAX_RADIAL_INTEGRAL_M_S = 2.0


@dataclass
class Orbit:
    """A circle in the simulator's ENU frame.

    ``radius`` is signed as in MAVLink: positive clockwise seen from above,
    negative counter-clockwise. ``speed`` is the tangential speed (m/s, > 0).
    ``initial_yaw`` is the ENU heading when the orbit started. ``radial_i``
    is the integral of the radius error (m/s of radial velocity).
    """

    cx: float
    cy: float
    z: float
    radius: float
    speed: float
    yaw_behaviour: int
    initial_yaw: float
    radial_i: float = field(default=0.0, compare=False)

    def limited_speed(self, max_speed: float) -> float:
        """The tangential speed flown: the commanded one within the speed and turn limits."""
        r = abs(self.radius)
        return min(self.speed, max_speed, math.sqrt(MAX_CENTRIPETAL_M_S2 * r))

    def setpoint(self, st: VehicleState, max_speed: float, dt: float) -> Setpoint:
        """What to fly for the next ``dt`` seconds from the vehicle's state ``st``."""
        x, y, _ = st.position
        dx, dy = x - self.cx, y - self.cy
        dist = math.hypot(dx, dy)
        if dist < 1e-6:
            ux, uy = math.cos(st.euler[2] + math.pi), math.sin(st.euler[2] + math.pi)
        else:
            ux, uy = dx / dist, dy / dist
        r = abs(self.radius)
        # clockwise seen from above is clockwise in ENU too: tangent = outward x up
        sense = 1.0 if self.radius > 0 else -1.0
        tx, ty = sense * uy, -sense * ux
        v = self.limited_speed(max_speed)
        error = r - dist
        if abs(error) < 0.5 * r:  # on the circle: integrate, not while still approaching
            lim = MAX_RADIAL_INTEGRAL_M_S
            self.radial_i = max(-lim, min(lim, self.radial_i + RADIAL_INTEGRAL_GAIN * error * dt))
        radial = max(-max_speed, min(max_speed, RADIAL_GAIN * error + self.radial_i))
        vx = v * tx + radial * ux
        vy = v * ty + radial * uy
        # centripetal feed-forward, so the velocity loop does not lag the turning vector
        a_in = v * v / max(dist, MIN_RADIUS_M)
        b = self.yaw_behaviour
        if b == YAW_TO_CENTRE:
            yaw, rate = math.atan2(-uy, -ux), math.nan
        elif b == YAW_TANGENT:
            yaw, rate = math.atan2(ty, tx), math.nan
        elif b == YAW_INITIAL:
            yaw, rate = self.initial_yaw, math.nan
        else:
            yaw, rate = math.nan, 0.0
        return Setpoint(
            vx=vx, vy=vy, z=self.z, yaw=yaw, yaw_rate=rate, ax=-a_in * ux, ay=-a_in * uy
        )
