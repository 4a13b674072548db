"""The autopilot's commander over the Simulator API: arming, modes, failsafes, auto-disarm,
and the guided actions: reposition (DO_REPOSITION), home (DO_SET_HOME), orbit
(MAV_CMD_DO_ORBIT), region of interest (DO_SET_ROI_*), flight termination
(DO_FLIGHTTERMINATION) and the sticks (MANUAL_CONTROL). Positions come in the local
NED frame (origin at the boot point, ``frames.LocalFrame``) and go to the simulator in
world ENU through it.

It knows nothing of MAVLink packets: commands arrive as method calls that
return a MAV_RESULT and a reason, and it speaks through ``notify(severity,
text)`` (sent as STATUSTEXT). What each mode flies is the ``Navigator``'s
(``navigation``). Every clock it uses is the simulation clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from ..frames import yaw_enu_to_ned, yaw_ned_to_enu
from ..state import AttitudeTarget, Setpoint, VehicleState
from .battery_levels import BATTERY_CRITICAL, TEXTS, battery_band
from .command_reply import ACCEPTED, DENIED, UNSUPPORTED
from .flavour import Behaviour, Flavour, FlightMode
from .manual_control import StickFlight, Sticks
from .navigation import Navigator, RtlPhase
from .orbit import (
    DEFAULT_RADIUS_M,
    DEFAULT_SPEED_M_S,
    MAX_RADIUS_M,
    MIN_RADIUS_M,
    YAW_BEHAVIOURS,
    YAW_TO_CENTRE,
    Orbit,
)
from .vehicle_config import Limits

if TYPE_CHECKING:
    from ..sim import Simulator

ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDING = mavlink.MAV_LANDED_STATE_LANDING

WARNING = mavlink.MAV_SEVERITY_WARNING
INFO = mavlink.MAV_SEVERITY_INFO
PX4_AUTOPILOT = mavlink.MAV_AUTOPILOT_PX4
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


class Commander:
    """PX4-like (or ArduCopter-like) mode logic driving one ``Simulator``.

    ``settings`` is the live dict of SI settings behind the parameters
    (``offboard_timeout_s``, ``takeoff_alt_m``, ...); PARAM_SET changes it.
    """

    def __init__(
        self,
        sim: Simulator,
        flavour: Flavour,
        settings: dict[str, float],
        limits: Limits,
        notify: Callable[[int, str], None],
        origin_alt_m: float = 0.0,
    ) -> None:
        self.sim = sim
        self.origin_alt_m = origin_alt_m
        self.flavour = flavour
        self.s = settings
        self.limits = limits
        self.notify = notify
        self.mode: FlightMode = flavour.mode(flavour.boot_mode)
        self.armed = False
        self.failsafe = False
        self.nav = Navigator(sim, settings, limits, notify)
        self.sticks = StickFlight()
        self.failsafe_hook: Callable[[str, str], None] | None = None
        self._applied: Setpoint | None = None
        self._reset_flight_state()

    # -- episode ----------------------------------------------------------------------
    def _reset_flight_state(self) -> None:
        self.nav.reset()
        self._took_off = False
        self._armed_at = 0.0
        self._ground_since: float | None = None
        self._battery_level = 0
        self.failsafe = False
        self.terminated = False
        self._takeoff_alt: float | None = None
        self._applied = None

    def on_reset(self, offboard: bool = False) -> None:
        """Take up a freshly reset episode: armed and hovering, or disarmed on the ground."""
        self._reset_flight_state()
        st = self.sim.state
        x, y, _ = st.position
        self.home_ned = self.nav.frame.ned(x, y, 0.0)
        self.armed = bool(self.sim.armed)
        self._armed_at = st.time_s
        f = self.flavour
        if self.armed:
            self._took_off = not st.on_ground
            name = f.offboard_mode if offboard else f.hold_mode
        else:
            name = f.boot_mode
        self._enter(f.mode(name))
        if offboard and self.armed:
            self.nav.fly(self.nav.hold_here(st), st.time_s)
        self._battery_level = battery_band(st.battery.remaining)

    @property
    def home_ned(self) -> tuple[float, float, float]:
        """Home in the local NED frame (m)."""
        return self.nav.home_ned

    @home_ned.setter
    def home_ned(self, value: tuple[float, float, float]) -> None:
        self.nav.home_ned = value

    @property
    def rtl_phase(self) -> RtlPhase:
        return self.nav.rtl_phase

    # -- what the vehicle reports -------------------------------------------------------
    @property
    def behaviour(self) -> Behaviour:
        return self.mode.behaviour

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE of the vehicle now."""
        on_ground = self.sim.state.on_ground
        if not self.armed:
            return ON_GROUND if on_ground else IN_AIR
        if self.nav.takeoff is not None:
            return TAKEOFF
        if self.nav.landing(self.mode.behaviour):
            return ON_GROUND if on_ground else LANDING
        return ON_GROUND if on_ground else IN_AIR

    @property
    def system_status(self) -> int:
        """MAV_STATE: STANDBY disarmed, ACTIVE armed, CRITICAL in a failsafe, EMERGENCY empty."""
        remaining = self.sim.state.battery.remaining
        if self.terminated:
            return mavlink.MAV_STATE_FLIGHT_TERMINATION
        if remaining <= 0.0:
            return mavlink.MAV_STATE_EMERGENCY
        if self.failsafe or (self.armed and remaining <= BATTERY_CRITICAL):
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def arm_check(self) -> str:
        """Why arming would be refused now ("" when it would be accepted)."""
        if self.armed:
            return ""
        st = self.sim.state
        if self.terminated:
            return "flight termination active, restart the vehicle (world-control reset)"
        prearm = self.s.get("arming_checks", 1.0) != 0.0  # ArduCopter ARMING_CHECK 0: skipped
        if prearm and st.battery.remaining <= BATTERY_CRITICAL:
            return "battery critical"
        if not st.on_ground:
            return "vehicle not on the ground"
        b = self.mode.behaviour
        if b is Behaviour.MANUAL and (why := self.manual_refusal(self.mode, arming=True)):
            return why
        ok_mission = self.flavour.arm_in_mission_mode and self.nav.mission_ready()
        if b in (Behaviour.LAND, Behaviour.RTL, Behaviour.ORBIT, Behaviour.FOLLOW) or (
            b is Behaviour.MISSION and not ok_mission
        ):
            return f"{self.mode.name} is not an armable mode"
        if b is Behaviour.OFFBOARD and self.flavour.offboard_needs_setpoints:
            if not self.setpoints_fresh():
                return "no offboard setpoints"
        return ""

    def setpoints_fresh(self) -> bool:
        """An offboard setpoint came within the setpoint timeout (COM_OF_LOSS_T / GUID_TIMEOUT)."""
        return self.nav.setpoints_fresh()

    # -- commands --------------------------------------------------------------------------
    def arm(self, force: bool = False) -> Result:
        """MAV_CMD_COMPONENT_ARM_DISARM(1); ``force`` skips the checks."""
        if self.armed:
            return ACCEPTED, ""
        reason = "" if force else self.arm_check()
        if reason:
            return self._refuse(f"Arming denied: {reason}")
        self.sim.arm()
        self.armed = True
        st = self.sim.state
        self._armed_at = st.time_s
        self._took_off = not st.on_ground
        self._ground_since = None
        b = self.mode.behaviour
        if b is Behaviour.HOLD:
            self.nav.hold = self.nav.hold_here(st)
        elif b is Behaviour.TAKEOFF and self.nav.takeoff is None:
            alt = self._takeoff_alt
            self.nav.start_takeoff(self.s["takeoff_alt_m"] if alt is None else alt)
        self.notify(INFO, "Armed by external command" + (" (forced)" if force else ""))
        return ACCEPTED, ""

    def disarm(self, force: bool = False, reason: str = "external command") -> Result:
        """MAV_CMD_COMPONENT_ARM_DISARM(0): refused in the air unless forced."""
        if not self.armed:
            return ACCEPTED, ""
        if not force and not self.sim.state.on_ground:
            return self._refuse("Disarming denied: not landed")
        self.sim.disarm()
        self.armed = False
        self.nav.takeoff = None
        self._ground_since = None
        self._takeoff_alt = None
        if self.mode.behaviour in (
            Behaviour.TAKEOFF,
            Behaviour.LAND,
            Behaviour.RTL,
            Behaviour.ORBIT,
            Behaviour.FOLLOW,
        ):
            self._enter(self.flavour.mode(self.flavour.hold_mode))
        self.failsafe = False
        self.notify(INFO, f"Disarmed by {reason}")
        return ACCEPTED, ""

    def set_mode(self, mode: FlightMode) -> Result:
        """A client's mode change (DO_SET_MODE / SET_MODE)."""
        b = mode.behaviour
        if self.terminated:
            return self._refuse("Mode change denied: flight termination active")
        if mode is self.mode:
            self.failsafe = False
            return ACCEPTED, ""
        if b in (Behaviour.ORBIT, Behaviour.TERMINATION):
            what = "MAV_CMD_DO_ORBIT" if b is Behaviour.ORBIT else "DO_FLIGHTTERMINATION"
            return self._refuse(f"Switching to {mode.name} is not possible: use {what}")
        if b is Behaviour.FOLLOW and (not self.armed or self.sim.state.on_ground):
            return self._refuse(f"Switching to {mode.name} is not possible: not flying")
        if b is Behaviour.MISSION and (why := self.nav.mission_refusal()):
            return self._refuse(f"Switching to {mode.name} is not possible: {why}")
        if b is Behaviour.MANUAL and self.armed and (why := self.manual_refusal(mode)):
            return self._refuse(f"Switching to {mode.name} is not possible: {why}")
        if b is Behaviour.OFFBOARD and self.flavour.offboard_needs_setpoints:
            if not self.setpoints_fresh():
                return self._refuse(f"Switching to {mode.name} is not possible: no setpoints")
        self.failsafe = False
        self._enter(mode)
        return ACCEPTED, ""

    def takeoff(self, rel_alt_m: float) -> Result:
        """MAV_CMD_NAV_TAKEOFF to ``rel_alt_m`` above home (NaN: the takeoff-altitude setting).

        Disarmed, PX4 switches to AUTO.TAKEOFF and climbs when armed; ArduCopter refuses."""
        f = self.flavour
        if self.terminated or (not self.armed and not f.takeoff_when_disarmed):
            return self._refuse("Takeoff denied: disarmed, arm first")
        if f.takeoff_only_in_offboard_mode:
            if self.mode.behaviour is not Behaviour.OFFBOARD:
                return self._refuse(
                    f"Takeoff denied: {self.mode.name}, switch to {f.offboard_mode}"
                )
            if not self.sim.state.on_ground:
                return self._refuse("Takeoff denied: already flying")
        rel = rel_alt_m if not math.isnan(rel_alt_m) else self.s["takeoff_alt_m"]
        if not 0.5 <= rel <= self.limits.max_altitude_m:
            self.notify(CRITICAL, f"Takeoff denied: {rel:.1f} m above home is out of range")
            return DENIED, "altitude out of range"
        if not self.armed:
            self._enter(f.mode(f.takeoff_mode))
            self._takeoff_alt = rel
        elif f.takeoff_only_in_offboard_mode:
            self.nav.start_takeoff(rel)
            self.nav.forget_setpoint()
        else:
            self._enter(f.mode(f.takeoff_mode), takeoff_alt=rel)
        self.notify(INFO, f"Takeoff to {rel:.1f} m above home")
        return ACCEPTED, ""

    def land(self) -> Result:
        """MAV_CMD_NAV_LAND: land where it is."""
        mode = self.flavour.mode(self.flavour.land_mode)
        if mode is not self.mode:
            self._enter(mode)
        self.failsafe = False
        return ACCEPTED, ""

    def return_to_launch(self) -> Result:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        return self.set_mode(self.flavour.mode(self.flavour.rtl_mode))

    def home_amsl_m(self) -> float:
        """Home altitude AMSL (the local origin is ``origin_alt_m`` AMSL)."""
        return self.origin_alt_m - self.home_ned[2]

    def offboard_setpoint(self, sp: Setpoint | AttitudeTarget, velocity_only: bool) -> None:
        """A checked setpoint (SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET): flown in OFFBOARD."""
        self.nav.fly(sp, self.sim.time_s, velocity_only)
        self.nav.sp_stopped = False

    # -- the clock -------------------------------------------------------------------------
    def before_step(self) -> None:
        """Give the simulator the setpoint the current mode flies."""
        if not self.armed:
            return
        b = self.mode.behaviour
        sp = self.stick_setpoint() if b is Behaviour.MANUAL else None
        if sp is None:  # not flown by the sticks (ArduCopter's RC at rest: it settles)
            sp = self.nav.setpoint(b)
        if sp is not None and self.nav.roi is not None:
            sp = self.facing_roi(sp)
        if sp is not None and sp is not self._applied:
            self.sim.set_setpoint(sp)
            self._applied = sp

    def after_step(self, st: VehicleState) -> None:
        """Mode transitions, failsafes and auto-disarm after one control period."""
        if not self.armed:
            return
        t = st.time_s
        on_ground = st.on_ground
        if self.terminated:
            if on_ground:
                self.disarm(force=True, reason="flight termination (on the ground)")
            return
        if not on_ground:
            self._took_off = True
            self._ground_since = None
        elif self._ground_since is None:
            self._ground_since = t
        self._check_battery(st.battery.remaining)
        b = self.mode.behaviour
        if self.nav.takeoff is not None:
            self._check_takeoff(st)
        elif b is Behaviour.OFFBOARD:
            self._check_setpoint_loss(st)
        elif b is Behaviour.RTL:
            self.nav.rtl_progress(st)
        elif b is Behaviour.MANUAL:
            self.check_stick_loss(st)
        if not on_ground or self.nav.takeoff is not None or not self.armed:
            return
        landing = self.nav.landing(self.mode.behaviour)
        if landing and self.flavour.disarm_on_touchdown_in_land:
            self.disarm(reason="landing")
        elif landing or self._took_off:
            limit = self.s["disarm_landed_s"]
            if limit > 0 and t - self._ground_since >= limit:  # type: ignore[operator]
                self.disarm(reason="landing")
        else:
            limit = self.s["disarm_preflight_s"]
            if limit > 0 and t - self._armed_at >= limit:
                self.disarm(reason="auto preflight disarming")

    # -- internals -------------------------------------------------------------------------
    def _refuse(self, text: str) -> Result:
        self.notify(CRITICAL, text)
        return self.flavour.refused, text

    def _enter(self, mode: FlightMode, takeoff_alt: float | None = None) -> None:
        self.mode = mode
        self.sticks.reset()
        self._takeoff_alt = None
        needs_setpoints = self.flavour.offboard_needs_setpoints
        self.nav.enter(mode.behaviour, self.armed, needs_setpoints, takeoff_alt)
        self.notify(INFO, f"Mode {mode.name}")

    def _check_takeoff(self, st: VehicleState) -> None:
        hold = self.nav.takeoff_reached(st)
        if hold is None:
            return
        f = self.flavour
        self.notify(INFO, "Takeoff complete")
        if f.mode_after_takeoff is not None and self.mode.behaviour is Behaviour.TAKEOFF:
            self._enter(f.mode(f.mode_after_takeoff))
            self.nav.hold = hold
        elif not self.setpoints_fresh():
            self.nav.fly(hold, st.time_s)

    def _check_setpoint_loss(self, st: VehicleState) -> None:
        nav = self.nav
        if nav.sp is None or self.setpoints_fresh():
            return
        f = self.flavour
        if f.hold_on_setpoint_loss:
            self._enter(f.mode(f.hold_mode))
            self.failsafe = True
            self.notify(CRITICAL, "Failsafe: offboard setpoints lost, holding position")
            if self.failsafe_hook is not None:
                self.failsafe_hook("hold", "offboard setpoints lost")
        elif nav.sp_velocity and not nav.sp_stopped:
            nav.sp = nav.hold_here(st)
            nav.sp_stopped = True
            self.notify(WARNING, f"{self.mode.name}: velocity setpoints timed out, stopping")

    def _check_battery(self, remaining: float) -> None:
        band = battery_band(remaining)
        if band > self._battery_level:
            self._battery_level = band
            self.notify(WARNING if band == 1 else CRITICAL, TEXTS[band])
            response = self.flavour.failsafe("battery")
            if band >= 2 and response is not None:
                action = response.action(self.s)
                if action == "rtl" and band == 3 and self.flavour.autopilot == PX4_AUTOPILOT:
                    action = "land"  # COM_LOW_BAT_ACT 3: return at critical, land at emergency
                self.take_failsafe(action, TEXTS[band].rstrip("!").lower())

    def crash(self, what: str) -> None:
        """A collision in flight ends it as a crash does: motors off, the vehicle falls."""
        if not self.armed:
            return
        self.notify(CRITICAL, f"Crash detected ({what}): motors off")
        self.disarm(force=True, reason="crash")

    # -- guided actions ----------------------------------------------------------------
    def orbit(
        self,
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

    def set_roi(self, north: float, east: float, down: float) -> Result:
        """DO_SET_ROI_LOCATION (NaN north/east: no ROI, as DO_SET_ROI_NONE)."""
        if not (math.isfinite(north) and math.isfinite(east)):
            self.nav.roi = None
            return ACCEPTED, ""
        if not self.nav.in_range(north, east, down if math.isfinite(down) else 0.0):
            return DENIED, "region of interest out of range"
        self.nav.roi = self.nav.frame.enu(north, east, down if math.isfinite(down) else 0.0)
        return ACCEPTED, ""

    def facing_roi(self, sp: Setpoint) -> Setpoint:
        """``sp`` with its heading towards the region of interest, in the modes that do that."""
        roi = self.nav.roi
        if roi is None or self.mode.behaviour not in self.flavour.roi_behaviours:
            return sp
        x, y, _ = self.sim.state.position
        dx, dy = roi[0] - x, roi[1] - y
        if math.hypot(dx, dy) < ROI_MIN_DISTANCE_M:
            return sp
        return replace(sp, yaw=math.atan2(dy, dx), yaw_rate=math.nan)

    def terminate(self, param1: float) -> Result:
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

    def take_failsafe(self, action: str, cause: str) -> None:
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

    def reposition(self, north: float, east: float, down: float, yaw_ned: float) -> Result:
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

    def set_home(self, north: float, east: float, down: float) -> Result:
        """MAV_CMD_DO_SET_HOME (NaN: the current position)."""
        if not all(math.isfinite(v) for v in (north, east, down)):
            north, east, down = self.nav.frame.ned(*self.sim.state.position)
        if not self.nav.in_range(north, east, down):
            return DENIED, "position out of range"
        self.home_ned = (north, east, down)
        return ACCEPTED, ""

    # -- MANUAL_CONTROL --------------------------------------------------------------------
    def manual_control(self, x: int, y: int, z: int, r: int) -> None:
        """MANUAL_CONTROL: the sticks, flown in the flavour's velocity stick modes."""
        self.sticks.sticks = Sticks.from_message(x, y, z, r, self.sim.time_s)

    def stick_refusal(self, mode: FlightMode) -> str:
        """Why the sticks cannot fly ``mode`` now ("" when they can)."""
        if mode.name not in dict(self.flavour.stick_modes):
            return f"no stick input for {mode.name} here, switch to an autonomous mode"
        if not self.sticks.fresh(self.sim.time_s):
            return "no manual control input (MANUAL_CONTROL)"
        return ""

    def manual_refusal(self, mode: FlightMode, arming: bool = False) -> str:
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

    def stick_setpoint(self) -> Setpoint | None:
        """What the sticks fly in a velocity stick mode (None in the other stick modes)."""
        lock = dict(self.flavour.stick_modes).get(self.mode.name)
        if lock is None:
            return None
        s = self.s
        return self.sticks.setpoint(self.sim.state, s["max_climb_m_s"], s["max_descent_m_s"], lock)

    def check_stick_loss(self, st: VehicleState) -> None:
        """Manual control lost in a stick mode: hold position (PX4 would return, NAV_RCL_ACT)."""
        if self.mode.name not in dict(self.flavour.stick_modes) or self.sticks.fresh(st.time_s):
            return  # ArduCopter's RC at rest flies no stick mode: nothing to lose
        f = self.flavour
        self._enter(f.mode(f.hold_mode))
        self.failsafe = True
        self.notify(CRITICAL, "Failsafe: manual control lost, holding position")
