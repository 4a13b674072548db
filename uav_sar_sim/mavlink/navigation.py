"""Per-mode navigation: the setpoint each flight mode flies (takeoff, hold, offboard, land, RTL).

``Navigator`` holds what the modes need between control periods (the hold
point, the last offboard setpoint, the takeoff target, the landing point,
the RTL phase and altitude) and turns it into the ``Setpoint`` the simulator
flies. Which mode is active, arming and failsafes are the commander's
(``commander.Commander``); every clock here is the simulation clock.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

from pymavlink.dialects.v20 import common as mavlink

from ..frames import LocalFrame
from ..state import Setpoint, VehicleState
from .config import Limits
from .flavour import Behaviour
from .follow_target import FollowTarget
from .orbit import Orbit

if TYPE_CHECKING:
    from ..sim import Simulator

INFO = mavlink.MAV_SEVERITY_INFO


class MissionMode(Protocol):
    """The mission mode as the navigator flies it (``mission_flight.MissionFlight``)."""

    @property
    def landing(self) -> bool: ...

    def restart(self) -> None: ...

    def ready(self) -> bool: ...

    def too_far(self) -> str: ...

    def enter(self) -> None: ...

    def rally_points(self) -> list[tuple[float, float]]: ...

    def setpoint(self) -> Setpoint | None: ...


RTL_ARRIVED_M = 1.0
_RTL_POSITION_RANGE_M = 10.0
_MIN_SPEED = 0.1
_CLIMB_TO_POSITION_M = 1.0
"""A takeoff climbs at its speed until this far below its altitude, then settles on it."""


class RtlPhase(enum.Enum):
    """Where a return to launch is: climb to the return altitude, fly home, land."""

    NONE = "none"
    CLIMB = "climb"
    RETURN = "return"
    LAND = "land"


class Navigator:
    """The setpoints of the flight modes over one ``Simulator``.

    ``settings`` is the live dict of SI settings behind the parameters;
    ``notify(severity, text)`` reports RTL progress.
    """

    def __init__(
        self,
        sim: Simulator,
        settings: dict[str, float],
        limits: Limits,
        notify: Callable[[int, str], None],
    ) -> None:
        self.sim = sim
        self.s = settings
        self.limits = limits
        self.notify = notify
        self.home_ned = (0.0, 0.0, 0.0)
        self.frame = LocalFrame()
        self.mission: MissionMode | None = None
        self.follow = FollowTarget()
        self.origin_alt_m = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget every mode's state (a new episode)."""
        self.hold: Setpoint | None = None
        self.goto = False  # the hold point (or GUIDED target) is a reposition: cruise there
        self.sp: Setpoint | None = None
        self.sp_time = -math.inf
        self.sp_velocity = False
        self.sp_stopped = False
        self.takeoff: Setpoint | None = None
        self._climb: Setpoint | None = None
        self.land: tuple[float, float, float] | None = None
        self.land_sp: Setpoint | None = None
        self.rtl_phase = RtlPhase.NONE
        self.rtl_z = 0.0
        self.rtl_dest = (0.0, 0.0)
        if self.mission is not None:
            self.mission.restart()
        self.orbit: Orbit | None = None
        self.roi: tuple[float, float, float] | None = None
        self.follow.reset()

    # -- offboard setpoints ------------------------------------------------------------
    def setpoints_fresh(self) -> bool:
        """An offboard setpoint came within the setpoint timeout (COM_OF_LOSS_T / GUID_TIMEOUT)."""
        if self.sp is None:
            return False
        return self.sim.time_s - self.sp_time <= self.s["offboard_timeout_s"]

    def fly(self, sp: Setpoint, time_s: float, velocity_only: bool = False) -> None:
        """Fly ``sp`` in OFFBOARD/GUIDED as if it had come at ``time_s``."""
        self.sp, self.sp_time, self.sp_velocity = sp, time_s, velocity_only
        self.goto = False

    def forget_setpoint(self) -> None:
        self.sp, self.sp_time = None, -math.inf

    def in_range(self, n: float, e: float, d: float) -> bool:
        """A local NED point within the position and altitude limits."""
        lim = self.limits
        return (
            abs(n) <= lim.max_position_m
            and abs(e) <= lim.max_position_m
            and abs(d) <= lim.max_altitude_m
        )

    @staticmethod
    def hold_here(st: VehicleState) -> Setpoint:
        x, y, z = st.position
        return Setpoint.hold(x, y, z, st.euler[2])

    # -- modes --------------------------------------------------------------------------
    def landing(self, b: Behaviour) -> bool:
        """``b`` is descending to land (LAND, RTL's last phase, a mission's NAV_LAND)."""
        if b is Behaviour.MISSION:
            return self.mission is not None and self.mission.landing
        return b is Behaviour.LAND or (b is Behaviour.RTL and self.rtl_phase is RtlPhase.LAND)

    def mission_ready(self) -> bool:
        """There is an uploaded mission to fly."""
        return self.mission is not None and self.mission.ready()

    def mission_refusal(self) -> str:
        """Why the mission cannot be flown, as PX4 says it ("" when it can)."""
        if self.mission_ready():
            return ""
        return (self.mission.too_far() if self.mission is not None else "") or "no mission"

    def enter(
        self, b: Behaviour, armed: bool, needs_setpoints: bool, takeoff_alt: float | None
    ) -> None:
        """Set up what a mode of behaviour ``b`` flies from now."""
        st = self.sim.state
        self.takeoff = None
        self.goto = False
        self.land = None
        self.land_sp = None
        self.rtl_phase = RtlPhase.NONE
        if b in (Behaviour.HOLD, Behaviour.FOLLOW):
            self.hold = self.hold_here(st)
        elif b is Behaviour.OFFBOARD:
            if not needs_setpoints and not self.setpoints_fresh():
                self.fly(self.hold_here(st), st.time_s)
        elif b is Behaviour.TAKEOFF:
            if armed:
                self.start_takeoff(self.s["takeoff_alt_m"] if takeoff_alt is None else takeoff_alt)
        elif b in (Behaviour.LAND, Behaviour.MANUAL):
            x, y, _ = st.position
            self.land = (x, y, st.euler[2])
        elif b is Behaviour.RTL:
            self.rtl_phase = RtlPhase.CLIMB
            home_up = -self.home_ned[2]
            self.rtl_z = max(st.position[2], home_up + self.s["rtl_alt_m"])
            x, y, _ = st.position
            self.land = (x, y, st.euler[2])
            self.rtl_dest = self._rtl_destination(x, y)
        elif b is Behaviour.MISSION and self.mission is not None:
            self.mission.enter()

    def _rtl_destination(self, x: float, y: float) -> tuple[float, float]:
        """Home or the nearest rally point, whichever is closer (PX4's RTL_TYPE 0)."""
        hx, hy, _ = self.frame.enu(*self.home_ned)
        places = [(hx, hy)] + (self.mission.rally_points() if self.mission is not None else [])
        return min(places, key=lambda p: math.hypot(p[0] - x, p[1] - y))

    def start_takeoff(self, rel_alt: float) -> None:
        st = self.sim.state
        x, y, z = st.position
        target = max(-self.home_ned[2] + rel_alt, z)
        self.takeoff = Setpoint.position(x, y, target, st.euler[2])
        self._climb = Setpoint(
            x=x, y=y, vz=max(self.s["takeoff_speed_m_s"], _MIN_SPEED), yaw=st.euler[2]
        )

    def takeoff_reached(self, st: VehicleState) -> Setpoint | None:
        """The hold point at the takeoff altitude once reached (the takeoff is then over)."""
        sp = self.takeoff
        if sp is None or st.position[2] < sp.z - self.limits.takeoff_tolerance_m:
            return None
        self.takeoff = None
        return Setpoint.hold(sp.x, sp.y, sp.z, sp.yaw)

    def setpoint(self, b: Behaviour) -> Setpoint | None:
        """What a mode of behaviour ``b`` flies now (None: no setpoint)."""
        if self.takeoff is not None:
            if self.sim.state.position[2] < self.takeoff.z - _CLIMB_TO_POSITION_M:
                return self._climb  # at MPC_TKO_SPEED / WPNAV_SPEED_UP
            return self.takeoff
        if b is Behaviour.OFFBOARD:
            sp = self.sp if self.sp is not None else self.hold
        elif b is Behaviour.HOLD:
            sp = self.hold
        elif b is Behaviour.FOLLOW:
            st = self.sim.state
            sp = self.follow.setpoint(st, self.s, self.frame, self.home_ned[2], self.origin_alt_m)
            if sp is None:
                sp = self.hold  # no fresh target: hold where the mode began
            else:
                self.hold = self.hold_here(st)
        else:
            sp = None
        if sp is not None:
            return self._cruise_to(sp) if self.goto else sp
        if self.landing(b) or b is Behaviour.MANUAL:  # MANUAL: RC throttle low, it settles
            return self.land_setpoint()
        if b is Behaviour.RTL:
            return self._rtl_setpoint()
        if b is Behaviour.MISSION and self.mission is not None:
            return self.mission.setpoint()
        if b is Behaviour.ORBIT and self.orbit is not None:
            st = self.sim.state
            return self.orbit.setpoint(st, self.s["max_speed_m_s"], self.sim.control_period_s)
        return None

    def _cruise_to(self, target: Setpoint) -> Setpoint:
        """Toward ``target`` at the cruise speed (MPC_XY_CRUISE / WPNAV_SPEED), then onto it."""
        x, y, _ = self.sim.state.position
        dx, dy = target.x - x, target.y - y
        dist = math.hypot(dx, dy)
        if dist <= _RTL_POSITION_RANGE_M:
            return target
        v = max(self.s["cruise_speed_m_s"], _MIN_SPEED) / dist
        return Setpoint(vx=dx * v, vy=dy * v, z=target.z, yaw=target.yaw)

    def land_setpoint(self) -> Setpoint:
        x, y, yaw = self.land if self.land is not None else (*self.sim.state.position[:2], 0.0)
        height = self.sim.state.position[2] + self.home_ned[2]
        fast = height > self.s["land_slow_alt_m"]
        speed = self.s["descent_speed_m_s"] if fast else self.s["land_speed_m_s"]
        speed = max(speed, _MIN_SPEED)
        sp = self.land_sp
        if sp is None or sp.vz != -speed or sp.x != x or sp.y != y:
            sp = self.land_sp = Setpoint(x=x, y=y, vz=-speed, yaw=yaw)
        return sp

    def _rtl_setpoint(self) -> Setpoint:
        st = self.sim.state
        x, y, z = st.position
        _, _, yaw = self.land if self.land is not None else (0.0, 0.0, st.euler[2])
        if self.rtl_phase is RtlPhase.CLIMB:
            lx, ly, _ = self.land if self.land is not None else (x, y, 0.0)
            return Setpoint.position(lx, ly, self.rtl_z, yaw)
        hx, hy = self.rtl_dest
        dx, dy = hx - x, hy - y
        dist = math.hypot(dx, dy)
        if dist <= _RTL_POSITION_RANGE_M:
            return Setpoint.position(hx, hy, self.rtl_z, yaw)
        v = max(self.s["cruise_speed_m_s"], _MIN_SPEED) / dist
        return Setpoint(vx=dx * v, vy=dy * v, z=self.rtl_z, yaw=yaw)

    def rtl_progress(self, st: VehicleState) -> None:
        """Move the return to launch on to its next phase when this one is done."""
        x, y, z = st.position
        if self.rtl_phase is RtlPhase.CLIMB and (
            z >= self.rtl_z - self.limits.takeoff_tolerance_m or st.on_ground
        ):
            self.rtl_phase = RtlPhase.RETURN
            self.notify(INFO, "RTL: return at %.0f m" % (self.rtl_z + self.home_ned[2]))
        elif self.rtl_phase is RtlPhase.RETURN:
            hx, hy = self.rtl_dest
            if math.hypot(hx - x, hy - y) <= RTL_ARRIVED_M and st.horizontal_speed < 1.0:
                self.rtl_phase = RtlPhase.LAND
                self.land = (hx, hy, st.euler[2])
                self.notify(INFO, "RTL: landing")
