"""Flying the uploaded mission (PX4 AUTO.MISSION, ArduCopter AUTO) item by item.

``MissionFlight`` keeps the current item and its phase and turns it into the
``Setpoint`` the position controller flies, like every other mode
(``navigation``). It reports MISSION_ITEM_REACHED for every item done and
MISSION_CURRENT when the current item changes. Items are converted to the
local frame by the vehicle's ``GeoOrigin`` and ``frames``; every clock here is
the simulation clock.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from ..frames import yaw_ned_to_enu
from ..state import Setpoint, VehicleState
from .commander import Commander
from .flavour import Behaviour
from .geo import GeoOrigin
from .mission_items import GLOBAL_RELATIVE, MISSION, RALLY, MissionItem
from .mission_protocol import MissionProtocol
from .navigation import Navigator

m = mavlink

NAV_ACC_RAD_M = 2.0
"""Horizontal acceptance radius when an item gives none. PX4's NAV_ACC_RAD is 10 m, sized
for its smoothed trajectories that round corners; this controller flies straight at the
point, so a survey's legs keep their shape with a tighter radius."""

NAV_MC_ALT_RAD_M = 0.8
"""Vertical acceptance radius (PX4's NAV_MC_ALT_RAD)."""

BRAKE_M_S2 = 2.0
"""Deceleration planned when approaching an item (speed = min(cruise, sqrt(2 a d)))."""

_POSITION_RANGE_M = 1.0
_NO_MISSION_TOTAL = 0xFFFF


class Phase(enum.Enum):
    """What the current item is doing."""

    START = "start"  # not begun
    TAKEOFF = "takeoff"  # climbing (the navigator's takeoff)
    GOTO = "goto"  # flying to the item's point
    HOLD = "hold"  # at the point, waiting out the hold time (forever for LOITER_UNLIM)
    DESCEND = "descend"  # NAV_LAND's descent
    DONE = "done"  # the mission is over: hold at the last point


class MissionFlight:
    """The mission mode's sequencer: the stored mission flown through the commander.

    ``geo`` gives the vehicle's current ``GeoOrigin`` (it moves with SET_GPS_GLOBAL_ORIGIN
    and resets), ``state`` the simulator's state now, ``send`` queues a message from
    the autopilot component; ``settings`` are the parameter table's SI settings.
    """

    def __init__(
        self,
        commander: Commander,
        missions: MissionProtocol,
        settings: dict[str, float],
        geo: Callable[[], GeoOrigin],
        state: Callable[[], VehicleState],
        send: Callable[[mavlink.MAVLink_message], None],
    ) -> None:
        self.ap = commander
        self.missions = missions
        self.settings = settings
        self.geo = geo
        self.state = state
        self.send = send
        self.first = 1 if commander.flavour.mission_seq0_is_home else 0
        self.speed: float | None = None
        self.restart()

    # -- the plan -------------------------------------------------------------------------
    @property
    def items(self) -> list[MissionItem]:
        return self.missions.items(MISSION)

    def rally_points(self) -> list[tuple[float, float]]:
        """The uploaded rally points, world ENU x, y (through the local frame)."""
        geo = self.geo()
        out = []
        for p in self.missions.items(RALLY):
            n, e, _ = geo.to_local(p.lat_deg, p.lon_deg, geo.alt_m)
            x, y, _ = geo.frame.enu(n, e, 0.0)
            out.append((x, y))
        return out

    def ready(self) -> bool:
        """There is a mission to fly, and PX4's feasibility check passes (MIS_DIST_1WP)."""
        return len(self.items) > self.first and not self.too_far()

    def too_far(self) -> str:
        """Why the first waypoint is refused: farther from home than MIS_DIST_1WP ("" if
        not, or when the flavour has no such check)."""
        limit = self.settings.get("first_waypoint_max_m", 0.0)
        first = next((it for it in self.items[self.first :] if it.has_position()), None)
        if limit <= 0.0 or first is None:
            return ""
        geo = self.geo()
        n, e, _ = geo.to_local(first.lat_deg, first.lon_deg, geo.alt_m)
        hn, he, _ = self.ap.home_ned
        dist = math.hypot(n - hn, e - he)
        if dist <= limit:
            return ""
        return f"First waypoint too far away: {dist:.0f} m, {limit:.0f} m max"

    def restart(self) -> None:
        """Back to the first item, not started (a new mission or a new episode)."""
        self.current = self.first
        self.started = False
        self.finished = False
        self.speed = None
        self._begin_item()

    def _begin_item(self) -> None:
        self.phase = Phase.START
        self.target: tuple[float, float, float] | None = None
        self.yaw = math.nan
        self.arrived_at = math.inf
        self._sp: Setpoint | None = None
        self._implicit_takeoff = False

    def on_change(self) -> None:
        """The stored mission was replaced or cleared (flown from its start if in the mode)."""
        why = self.too_far()
        if why:
            self.ap.notify(m.MAV_SEVERITY_CRITICAL, f"Mission rejected: {why}")
        self.restart()
        self.started = self.ap.mode.behaviour is Behaviour.MISSION
        self.send_current()

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / MISSION_START's first item; answered with MISSION_CURRENT."""
        ok = self.first <= seq < len(self.items)
        if ok:
            self.current = seq
            self.finished = False
            self._begin_item()
        else:
            self.ap.notify(m.MAV_SEVERITY_CRITICAL, f"Mission item {seq} not in mission")
        self.send_current()
        return ok

    def enter(self) -> None:
        """The mission mode was entered: go on from the current item (from the first when done)."""
        if self.finished:
            self.current = self.first
            self.finished = False
        self.started = True
        self._begin_item()

    @property
    def landing(self) -> bool:
        return self.phase is Phase.DESCEND

    # -- what to fly ------------------------------------------------------------------------
    def setpoint(self) -> Setpoint | None:
        """The setpoint of the current item (the navigator's takeoff comes before this)."""
        st = self.state()
        if self.phase is Phase.DESCEND:
            return self.ap.nav.land_setpoint()
        if self.target is None or self.phase is Phase.START:
            if self._sp is None:
                self._sp = Navigator.hold_here(st)
            return self._sp
        tx, ty, tz = self.target
        x, y, _ = st.position
        dx, dy = tx - x, ty - y
        dist = math.hypot(dx, dy)
        if self.phase is not Phase.GOTO or dist <= _POSITION_RANGE_M:
            if self._sp is None or self._sp.x != tx or self._sp.y != ty:
                self._sp = Setpoint.hold(tx, ty, tz, self.yaw)
            return self._sp
        s = self.ap.s
        cruise = self.speed if self.speed is not None else s["cruise_speed_m_s"]
        speed = min(max(cruise, 0.1), s["max_speed_m_s"], math.sqrt(2.0 * BRAKE_M_S2 * dist))
        self._sp = Setpoint(vx=dx / dist * speed, vy=dy / dist * speed, z=tz, yaw=self.yaw)
        return self._sp

    # -- progress ----------------------------------------------------------------------------
    def progress(self, st: VehicleState) -> None:
        """After a control period flown in the mission mode: move on when an item is done."""
        if not self.ready() or self.finished:
            return
        nav = self.ap.nav
        for _ in range(len(self.items)):
            if self.phase is Phase.START:
                self._start(st)
            if self.phase is Phase.TAKEOFF:
                if nav.takeoff is not None:
                    return
                if self._implicit_takeoff:
                    self._begin_item()
                    continue
                self._reached(st)
            elif self.phase is Phase.GOTO:
                if not self._at_target(st):
                    return
                self._arrive(st)
            elif self.phase is Phase.HOLD:
                if st.time_s - self.arrived_at < self._hold_time():
                    return
                self._next(st)
            elif self.phase is Phase.DESCEND:
                if not st.on_ground:
                    return
                self._reached(st)
            if self.finished or self.phase is not Phase.START:
                return

    def _item(self) -> MissionItem:
        return self.items[self.current]

    def _start(self, st: VehicleState) -> None:
        item = self._item()
        cmd = item.command
        nav = self.ap.nav
        if cmd == m.MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0.0:
                self.speed = item.param2
            self._reached(st)
            return
        if cmd == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._reached(st)
            self.ap.return_to_launch()
            return
        self.target = self._local(item, st)
        tx, ty, tz = self.target
        x, y, _ = st.position
        home_up = -self.ap.home_ned[2]
        if cmd == m.MAV_CMD_NAV_TAKEOFF:
            self.yaw = st.euler[2]
            self.target = (x, y, tz)
            nav.start_takeoff(tz - home_up)
            self.phase = Phase.TAKEOFF
            return
        if st.on_ground and cmd != m.MAV_CMD_NAV_LAND:
            rel = max(self.ap.s["takeoff_alt_m"], tz - home_up)
            nav.start_takeoff(rel)
            self.phase = Phase.TAKEOFF
            self._implicit_takeoff = True
            return
        if math.isfinite(item.param4) and cmd != m.MAV_CMD_NAV_LAND:
            self.yaw = yaw_ned_to_enu(math.radians(item.param4))
        elif math.hypot(tx - x, ty - y) > _POSITION_RANGE_M:
            self.yaw = math.atan2(ty - y, tx - x)
        else:
            self.yaw = st.euler[2]
        if cmd == m.MAV_CMD_NAV_LAND:
            self.target = (tx, ty, st.position[2])
        self.phase = Phase.GOTO

    def _local(self, item: MissionItem, st: VehicleState) -> tuple[float, float, float]:
        """The item's point in world ENU, through the local frame (here, at the present
        altitude, if none)."""
        geo = self.geo()
        frame = geo.frame
        x, y, z = st.position
        n, e, d = frame.ned(x, y, z)
        if item.has_position():
            n, e, _ = geo.to_local(item.lat_deg, item.lon_deg, geo.alt_m)
        if item.frame in GLOBAL_RELATIVE:
            amsl = self.ap.home_amsl_m() + item.z
        else:
            amsl = item.z
        if item.command != m.MAV_CMD_NAV_LAND:
            d = geo.alt_m - amsl
        return frame.enu(n, e, d)

    def _at_target(self, st: VehicleState) -> bool:
        tx, ty, tz = self.target  # type: ignore[misc]
        x, y, z = st.position
        item = self._item()
        radius = NAV_ACC_RAD_M
        if item.command == m.MAV_CMD_NAV_WAYPOINT and item.param2 > 0.0:
            radius = item.param2
        return math.hypot(tx - x, ty - y) <= radius and abs(tz - z) <= NAV_MC_ALT_RAD_M

    def _arrive(self, st: VehicleState) -> None:
        cmd = self._item().command
        if cmd == m.MAV_CMD_NAV_LAND:
            x, y, _ = self.target  # type: ignore[misc]
            self.ap.nav.land = (x, y, self.yaw)
            self.phase = Phase.DESCEND
            return
        self.send_reached(self.current)
        self.arrived_at = st.time_s
        self.phase = Phase.HOLD

    def _hold_time(self) -> float:
        item = self._item()
        if item.command == m.MAV_CMD_NAV_LOITER_UNLIM:
            return math.inf
        if item.command in (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME):
            return item.param1 if math.isfinite(item.param1) and item.param1 > 0 else 0.0
        return 0.0

    def _reached(self, st: VehicleState) -> None:
        self.send_reached(self.current)
        self._next(st)

    def _next(self, st: VehicleState) -> None:
        last = self.target
        if self.current + 1 >= len(self.items):
            self.finished = True
            if self.phase is not Phase.DESCEND:  # a landed mission presses down, as LAND does
                self.phase = Phase.DONE
                hold = Setpoint.hold(*last, self.yaw) if last is not None else None
                self._sp = hold or Navigator.hold_here(st)
            self.ap.notify(m.MAV_SEVERITY_INFO, "Mission finished")
        else:
            self.current += 1
            yaw = self.yaw
            self._begin_item()
            if last is not None:
                self._sp = Setpoint.hold(*last, yaw)
        self.send_current()

    # -- messages ------------------------------------------------------------------------------
    def send_reached(self, seq: int) -> None:
        self.send(m.MAVLink_mission_item_reached_message(seq))

    def current_message(self) -> mavlink.MAVLink_mission_current_message:
        """MISSION_CURRENT now: current item, total, mission state and whether it is flown."""
        n = len(self.items) - self.first
        in_mode = self.ap.mode.behaviour is Behaviour.MISSION
        if n <= 0:
            return m.MAVLink_mission_current_message(
                0, _NO_MISSION_TOTAL, m.MISSION_STATE_NO_MISSION, 0
            )
        if self.finished:
            state = m.MISSION_STATE_COMPLETE
        elif in_mode and self.started:
            state = m.MISSION_STATE_ACTIVE
        elif self.started:
            state = m.MISSION_STATE_PAUSED
        else:
            state = m.MISSION_STATE_NOT_STARTED
        return m.MAVLink_mission_current_message(self.current, n, state, 1 if in_mode else 2)

    def send_current(self) -> None:
        self.send(self.current_message())
