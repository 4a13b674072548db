"""Reposition, home, orbit, region of interest, flight termination: the commander's actions.

``GuidedActions`` is the part of ``commander.Commander`` that repositions the
vehicle (DO_REPOSITION), sets home (DO_SET_HOME), starts an orbit
(MAV_CMD_DO_ORBIT), points the vehicle at a region of interest
(DO_SET_ROI_*) and terminates a flight (DO_FLIGHTTERMINATION). Positions come
in the local NED frame (origin at the boot point, ``frames.LocalFrame``) and
go to the simulator in world ENU through it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from ..frames import yaw_enu_to_ned, yaw_ned_to_enu
from ..state import Setpoint, VehicleState
from .command_reply import ACCEPTED, DENIED, UNSUPPORTED
from .flavour import Behaviour, FlightMode
from .manual_control import Sticks
from .orbit import (
    DEFAULT_RADIUS_M,
    DEFAULT_SPEED_M_S,
    MAX_RADIUS_M,
    MIN_RADIUS_M,
    YAW_BEHAVIOURS,
    YAW_TO_CENTRE,
    Orbit,
)

if TYPE_CHECKING:
    from .commander import Commander

CRITICAL = mavlink.MAV_SEVERITY_CRITICAL

ROI_MIN_DISTANCE_M = 1.0
"""Closer than this (horizontally) to the ROI, the heading is kept instead of spinning."""

Result = tuple[int, str]

_ACTION_WORDS = {
    "warn": "warning only",
    "hold": "holding position",
    "land": "landing",
    "descend": "descending",
    "rtl": "returning to launch",
    "terminate": "terminating the flight",
    "disarm": "disarming",
}


class GuidedActions:
    """Orbit, ROI and termination of a ``Commander`` (its base class)."""

    terminated: bool
    failsafe_hook: Callable[[str, str], None] | None

    def orbit(
        self: Commander,
        radius: float,
        speed: float,
        yaw_behaviour: float,
        north: float,
        east: float,
        down: float,
    ) -> Result:
        """MAV_CMD_DO_ORBIT; NaN keeps the running orbit's value, or the default / here."""
        f = self.flavour
        if f.orbit_mode is None:
            return UNSUPPORTED, f"no orbit in {f.name}"
        st = self.sim.state
        if not self.armed or st.on_ground or self.terminated:
            return self._refuse("Orbit denied: not flying")
        now = self.nav.orbit if self.mode.behaviour is Behaviour.ORBIT else None
        if not math.isfinite(radius):
            radius = now.radius if now is not None else DEFAULT_RADIUS_M
        if not MIN_RADIUS_M <= abs(radius) <= MAX_RADIUS_M:
            return DENIED, f"radius {radius:g} m outside {MIN_RADIUS_M:g}..{MAX_RADIUS_M:g}"
        if not math.isfinite(speed) or speed == 0.0:
            speed = now.speed if now is not None else DEFAULT_SPEED_M_S
        if not math.isfinite(yaw_behaviour):
            yaw_behaviour = now.yaw_behaviour if now is not None else YAW_TO_CENTRE
        if yaw_behaviour not in YAW_BEHAVIOURS:
            return DENIED, f"yaw behaviour {yaw_behaviour:g} unknown"
        frame = self.nav.frame
        n0, e0, d0 = frame.ned(*st.position)
        if now is not None:
            n0, e0, d0 = frame.ned(now.cx, now.cy, now.z)
        n = north if math.isfinite(north) else n0
        e = east if math.isfinite(east) else e0
        d = down if math.isfinite(down) else d0
        if not self.nav.in_range(n, e, d):
            return DENIED, "orbit centre out of range"
        cx, cy, cz = frame.enu(n, e, d)
        self.nav.orbit = Orbit(
            cx,
            cy,
            cz,
            radius,
            abs(speed),
            int(yaw_behaviour),
            now.initial_yaw if now is not None else st.euler[2],
        )
        if now is None:
            self._enter(f.mode(f.orbit_mode))
        self.failsafe = False
        self.notify(mavlink.MAV_SEVERITY_INFO, f"Orbit: radius {radius:.1f} m at {speed:.1f} m/s")
        return ACCEPTED, ""

    def set_roi(self: Commander, north: float, east: float, down: float) -> Result:
        """DO_SET_ROI_LOCATION (NaN north/east: no ROI, as DO_SET_ROI_NONE)."""
        if not (math.isfinite(north) and math.isfinite(east)):
            self.nav.roi = None
            return ACCEPTED, ""
        if not self.nav.in_range(north, east, down if math.isfinite(down) else 0.0):
            return DENIED, "region of interest out of range"
        self.nav.roi = self.nav.frame.enu(north, east, down if math.isfinite(down) else 0.0)
        return ACCEPTED, ""

    def facing_roi(self: Commander, sp: Setpoint) -> Setpoint:
        """``sp`` with its heading towards the region of interest, in the modes that do that."""
        roi = self.nav.roi
        if roi is None or self.mode.behaviour not in self.flavour.roi_behaviours:
            return sp
        x, y, _ = self.sim.state.position
        dx, dy = roi[0] - x, roi[1] - y
        if math.hypot(dx, dy) < ROI_MIN_DISTANCE_M:
            return sp
        return replace(sp, yaw=math.atan2(dy, dx), yaw_rate=math.nan)

    def terminate(self: Commander, param1: float) -> Result:
        """MAV_CMD_DO_FLIGHTTERMINATION: motors off at once; the vehicle falls."""
        if not param1 > 0.5:
            return DENIED, "param1 must be 1 to terminate"
        if not self.armed:
            return DENIED, "not armed"
        f = self.flavour
        self.notify(mavlink.MAV_SEVERITY_EMERGENCY, "Flight termination active")
        if f.termination_mode is None:
            return self.disarm(force=True, reason="flight termination")
        self.sim.disarm()
        self.terminated = True
        self.nav.takeoff = None
        self._enter(f.mode(f.termination_mode))
        return ACCEPTED, ""

    def take_failsafe(self: Commander, action: str, cause: str) -> None:
        """A failsafe's action (``FailsafeResponse.actions``) for a detected failure."""
        if action == "none":
            return
        f = self.flavour
        self.notify(CRITICAL, f"Failsafe: {cause}, {_ACTION_WORDS.get(action, action)}")
        if action != "warn" and self.armed and not self.terminated:
            if action == "terminate":
                self.terminate(1.0)
            elif action == "disarm":
                self.disarm(force=True, reason=f"failsafe ({cause})")
            elif action in ("land", "descend"):
                self.land()
            elif action == "rtl":
                self._enter(f.mode(f.rtl_mode))
            else:
                self._enter(f.mode(f.hold_mode))
            self.failsafe = self.armed
        if self.failsafe_hook is not None:
            self.failsafe_hook(action, cause)

    def reposition(
        self: Commander, north: float, east: float, down: float, yaw_ned: float
    ) -> Result:
        """MAV_CMD_DO_REPOSITION: fly to and hold a point (NaN keeps that coordinate)."""
        if not self.armed or self.sim.state.on_ground:
            return self._refuse("Reposition denied: not flying")
        st = self.sim.state
        n0, e0, d0 = self.nav.frame.ned(*st.position)
        n = north if math.isfinite(north) else n0
        e = east if math.isfinite(east) else e0
        d = down if math.isfinite(down) else d0
        if not self.nav.in_range(n, e, d):
            return DENIED, "position out of range"
        yaw = yaw_ned if math.isfinite(yaw_ned) else yaw_enu_to_ned(st.euler[2])
        x, y, z = self.nav.frame.enu(n, e, d)
        sp = Setpoint.hold(x, y, z, yaw_ned_to_enu(yaw))
        f = self.flavour
        if f.hold_on_setpoint_loss:
            self._enter(f.mode(f.hold_mode))
            self.nav.hold = sp
        else:
            self._enter(f.mode(f.offboard_mode))
            self.nav.fly(sp, st.time_s)
        self.nav.goto = True  # there at MPC_XY_CRUISE / WPNAV_SPEED
        self.failsafe = False
        return ACCEPTED, ""

    def set_home(self: Commander, north: float, east: float, down: float) -> Result:
        """MAV_CMD_DO_SET_HOME (NaN: the current position)."""
        if not all(math.isfinite(v) for v in (north, east, down)):
            north, east, down = self.nav.frame.ned(*self.sim.state.position)
        if not self.nav.in_range(north, east, down):
            return DENIED, "position out of range"
        self.home_ned = (north, east, down)
        return ACCEPTED, ""

    # -- MANUAL_CONTROL --------------------------------------------------------------------
    def manual_control(self: Commander, x: int, y: int, z: int, r: int) -> None:
        """MANUAL_CONTROL: the sticks, flown in the flavour's velocity stick modes."""
        self.sticks.sticks = Sticks.from_message(x, y, z, r, self.sim.time_s)

    def stick_refusal(self: Commander, mode: FlightMode) -> str:
        """Why the sticks cannot fly ``mode`` now ("" when they can)."""
        if mode.name not in dict(self.flavour.stick_modes):
            return f"no stick input for {mode.name} here, switch to an autonomous mode"
        if not self.sticks.fresh(self.sim.time_s):
            return "no manual control input (MANUAL_CONTROL)"
        return ""

    def manual_refusal(self: Commander, mode: FlightMode, arming: bool = False) -> str:
        """Why ``mode`` (a stick mode) cannot be flown now ("" when it can): by the sticks
        (MANUAL_CONTROL), or by the simulated RC at rest on the ground (ArduCopter)."""
        if mode.name in dict(self.flavour.stick_modes):
            return self.stick_refusal(mode)
        rc = self.flavour.rc
        if rc is not None and rc.throttle_low and (arming or self.sim.state.on_ground):
            return ""
        if rc is not None and not arming:
            return "RC throttle low in flight"
        return self.stick_refusal(mode)

    def stick_setpoint(self: Commander) -> Setpoint | None:
        """What the sticks fly in a velocity stick mode (None in the other stick modes)."""
        lock = dict(self.flavour.stick_modes).get(self.mode.name)
        if lock is None:
            return None
        s = self.s
        return self.sticks.setpoint(self.sim.state, s["max_climb_m_s"], s["max_descent_m_s"], lock)

    def check_stick_loss(self: Commander, st: VehicleState) -> None:
        """Manual control lost in a stick mode: hold position (PX4 would return, NAV_RCL_ACT)."""
        if self.mode.name not in dict(self.flavour.stick_modes) or self.sticks.fresh(st.time_s):
            return  # ArduCopter's RC at rest flies no stick mode: nothing to lose
        f = self.flavour
        self._enter(f.mode(f.hold_mode))
        self.failsafe = True
        self.notify(CRITICAL, "Failsafe: manual control lost, holding position")
