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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from pymavlink.dialects.v20 import common as mavlink

from ..frames import LocalFrame
from ..state import Setpoint, VehicleState
from .flavour import Behaviour
from .follow_target import FollowTarget
from .orbit import Orbit
from .vehicle_config import Limits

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
        self.modes = navigation_modes()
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
        """Set up what the mode of behaviour ``b`` flies from now (its ``on_activation``)."""
        st = self.sim.state
        self.takeoff = None
        self.goto = False
        self.land = None
        self.land_sp = None
        self.rtl_phase = RtlPhase.NONE
        self.modes[b].on_activation(self, Activation(st, armed, needs_setpoints, takeoff_alt))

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
        """What the mode of behaviour ``b`` flies now (None: no setpoint); a takeoff, in any
        mode, comes first."""
        if self.takeoff is not None:
            if self.sim.state.position[2] < self.takeoff.z - _CLIMB_TO_POSITION_M:
                return self._climb  # at MPC_TKO_SPEED / WPNAV_SPEED_UP
            return self.takeoff
        return self.modes[b].on_active(self)

    def toward(self, sp: Setpoint | None) -> Setpoint | None:
        """``sp``, flown at the cruise speed when it is a reposition's target."""
        if sp is None:
            return None
        return self._cruise_to(sp) if self.goto else sp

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


@dataclass(frozen=True, slots=True)
class Activation:
    """What a mode is entered with: the vehicle's state then, whether it is armed, whether
    the mode flies the client's setpoints, and a takeoff altitude the command gave."""

    st: VehicleState
    armed: bool
    needs_setpoints: bool
    takeoff_alt: float | None


class NavigationMode:
    """One flight mode of the navigator, as PX4's navigator modes: ``on_activation`` when
    the commander enters it, ``on_active`` every control period for the setpoint it flies.
    The modes keep their state on the ``Navigator`` (hold point, landing point, RTL
    phase, ...), which several modes share, as the setpoint triplet is in PX4."""

    def on_activation(self, nav: Navigator, a: Activation) -> None:
        """Set up the mode (nothing to set up by default)."""

    def on_active(self, nav: Navigator) -> Setpoint | None:
        """The setpoint now (None by default: no setpoint)."""
        return None


class HoldMode(NavigationMode):
    """AUTO.LOITER / LOITER: hold where the mode began (or fly to a reposition's point)."""

    def on_activation(self, nav: Navigator, a: Activation) -> None:
        nav.hold = nav.hold_here(a.st)

    def on_active(self, nav: Navigator) -> Setpoint | None:
        return nav.toward(nav.hold)


class OffboardMode(NavigationMode):
    """OFFBOARD / GUIDED: the client's setpoints; ArduCopter holds until one comes."""

    def on_activation(self, nav: Navigator, a: Activation) -> None:
        if not a.needs_setpoints and not nav.setpoints_fresh():
            nav.fly(nav.hold_here(a.st), a.st.time_s)

    def on_active(self, nav: Navigator) -> Setpoint | None:
        return nav.toward(nav.sp if nav.sp is not None else nav.hold)


class TakeoffMode(NavigationMode):
    """AUTO.TAKEOFF: climb to the takeoff altitude (the navigator's takeoff, once armed)."""

    def on_activation(self, nav: Navigator, a: Activation) -> None:
        if a.armed:
            nav.start_takeoff(nav.s["takeoff_alt_m"] if a.takeoff_alt is None else a.takeoff_alt)


class LandMode(NavigationMode):
    """AUTO.LAND / LAND: descend where the mode began."""

    def on_activation(self, nav: Navigator, a: Activation) -> None:
        x, y, _ = a.st.position
        nav.land = (x, y, a.st.euler[2])

    def on_active(self, nav: Navigator) -> Setpoint | None:
        return nav.land_setpoint()


class ManualMode(LandMode):
    """Stick modes without sticks (ArduCopter's RC at rest): throttle low, it settles."""


class RtlMode(NavigationMode):
    """AUTO.RTL / RTL: climb, return to home or the nearest rally point, land."""

    def on_activation(self, nav: Navigator, a: Activation) -> None:
        nav.rtl_phase = RtlPhase.CLIMB
        home_up = -nav.home_ned[2]
        nav.rtl_z = max(a.st.position[2], home_up + nav.s["rtl_alt_m"])
        x, y, _ = a.st.position
        nav.land = (x, y, a.st.euler[2])
        nav.rtl_dest = nav._rtl_destination(x, y)

    def on_active(self, nav: Navigator) -> Setpoint | None:
        if nav.rtl_phase is RtlPhase.LAND:
            return nav.land_setpoint()
        return nav._rtl_setpoint()


class MissionModeFlight(NavigationMode):
    """AUTO.MISSION / AUTO: the uploaded mission (``mission_flight``), a NAV_LAND landing."""

    def on_activation(self, nav: Navigator, a: Activation) -> None:
        if nav.mission is not None:
            nav.mission.enter()

    def on_active(self, nav: Navigator) -> Setpoint | None:
        if nav.mission is None:
            return None
        if nav.mission.landing:
            return nav.land_setpoint()
        return nav.mission.setpoint()


class OrbitMode(NavigationMode):
    """ORBIT: the circle of MAV_CMD_DO_ORBIT (``orbit``)."""

    def on_active(self, nav: Navigator) -> Setpoint | None:
        if nav.orbit is None:
            return None
        st = nav.sim.state
        return nav.orbit.setpoint(st, nav.s["max_speed_m_s"], nav.sim.control_period_s)


class FollowMode(HoldMode):
    """AUTO.FOLLOW_TARGET: behind the FOLLOW_TARGET messages' target, else hold."""

    def on_active(self, nav: Navigator) -> Setpoint | None:
        st = nav.sim.state
        sp = nav.follow.setpoint(st, nav.s, nav.frame, nav.home_ned[2], nav.origin_alt_m)
        if sp is None:
            sp = nav.hold  # no fresh target: hold where the mode began
        else:
            nav.hold = nav.hold_here(st)
        return nav.toward(sp)


def navigation_modes() -> dict[Behaviour, NavigationMode]:
    """One mode object per behaviour (termination flies nothing: its motors are off)."""
    return {
        Behaviour.HOLD: HoldMode(),
        Behaviour.OFFBOARD: OffboardMode(),
        Behaviour.TAKEOFF: TakeoffMode(),
        Behaviour.LAND: LandMode(),
        Behaviour.RTL: RtlMode(),
        Behaviour.MISSION: MissionModeFlight(),
        Behaviour.MANUAL: ManualMode(),
        Behaviour.ORBIT: OrbitMode(),
        Behaviour.TERMINATION: NavigationMode(),
        Behaviour.FOLLOW: FollowMode(),
    }
