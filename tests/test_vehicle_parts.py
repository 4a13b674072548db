"""The vehicle's parts on their own, without a simulator: the parameter server, the
geofence and the mission flight's plan, each given only the collaborators it uses."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.mavlink.flavour import Behaviour, flavour
from uav_sar_sim.mavlink.geo import GeoOrigin
from uav_sar_sim.mavlink.geofence import Geofence
from uav_sar_sim.mavlink.mission_flight import MissionFlight
from uav_sar_sim.mavlink.mission_items import FENCE, MISSION, MissionItem
from uav_sar_sim.mavlink.mission_protocol import MissionProtocol
from uav_sar_sim.mavlink.params import ParameterServer, ParameterTable

m = mavlink
GEO = GeoOrigin(47.3977, 8.5456, 488.0).at_boot_point(0.0, 0.0)
MISSION_VALUES = {"altitude": 10.0, "max_speed": 5.0}


def _from_gcs(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """``msg`` as the vehicle receives it: packed by a ground station and decoded."""
    data = msg.pack(m.MAVLink(None, srcSystem=255, srcComponent=190))
    return m.MAVLink(None).decode(bytearray(data))


def _table(name: str = "px4") -> ParameterTable:
    fixed = {"max_speed_m_s": 5.0, "system_id": 1.0, "arming_checks": 1.0}
    return ParameterTable(flavour(name), {}, MISSION_VALUES, fixed)


# -- the parameter server ----------------------------------------------------------------


def test_param_set_changes_the_setting_and_echoes_the_value() -> None:
    table = _table()
    sent: list = []
    server = ParameterServer(table, sent.append)
    msg = _from_gcs(
        m.MAVLink_param_set_message(1, 1, b"RTL_RETURN_ALT", 15.0, m.MAV_PARAM_TYPE_REAL32)
    )
    assert server.set(msg) == ""
    assert table.settings["rtl_alt_m"] == 15.0
    (echo,) = sent
    assert echo.get_type() == "PARAM_VALUE" and echo.param_id == "RTL_RETURN_ALT"
    assert echo.param_value == 15.0 and echo.param_count == len(table.specs)


def test_an_unknown_parameter_is_refused_with_an_error_and_a_text() -> None:
    sent: list = []
    texts: list[tuple[int, str]] = []
    server = ParameterServer(_table(), sent.append, lambda sev, text: texts.append((sev, text)))
    msg = _from_gcs(m.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, m.MAV_PARAM_TYPE_REAL32))
    assert "NO_SUCH" in server.set(msg)
    assert [x.get_type() for x in sent] == ["PARAM_ERROR"]
    assert texts and texts[0][1].startswith("[pm]")


def test_param_read_by_index_and_a_missing_name() -> None:
    table = _table()
    sent: list = []
    server = ParameterServer(table, sent.append)
    assert server.request_read(_from_gcs(m.MAVLink_param_request_read_message(1, 1, b"", 0))) == ""
    assert sent[-1].param_index == 0 and sent[-1].param_id == table.specs[0].name
    why = server.request_read(_from_gcs(m.MAVLink_param_request_read_message(1, 1, b"NOPE", -1)))
    assert "NOPE" in why and sent[-1].get_type() == "PARAM_ERROR"


# -- the geofence ------------------------------------------------------------------------


class RecordingCommander:
    """The commander's side the geofence uses: arming, settings, modes, texts."""

    def __init__(self, fence_action: float, armed: bool = True) -> None:
        self.flavour = flavour("px4")
        self.s = {"fence_action": fence_action}
        self.armed = armed
        self.modes: list[str] = []
        self.texts: list[str] = []
        self.nav = SimpleNamespace(hold=None)

    def notify(self, severity: int, text: str) -> None:
        self.texts.append(text)

    def set_mode(self, mode) -> tuple[int, str]:
        self.modes.append(mode.name)
        return m.MAV_RESULT_ACCEPTED, ""

    def land(self) -> tuple[int, str]:
        self.modes.append("land")
        return m.MAV_RESULT_ACCEPTED, ""


def _circle(radius_m: float) -> MissionItem:
    lat, lon = GEO.to_global_e7(0.0, 0.0)
    return MissionItem(0, m.MAV_FRAME_GLOBAL, m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                       0, 1, radius_m, 0.0, 0.0, 0.0, lat, lon, 0.0, FENCE)  # fmt: skip


def _state(x: float, vx: float = 0.0, on_ground: bool = False) -> SimpleNamespace:
    return SimpleNamespace(
        position=(x, 0.0, 10.0), velocity=(vx, 0.0, 0.0), euler=(0.0, 0.0, 0.3),
        on_ground=on_ground,
    )  # fmt: skip


def test_a_breach_of_an_inclusion_circle_holds_where_the_vehicle_will_stop() -> None:
    ap = RecordingCommander(fence_action=2.0)
    fence = Geofence(ap, lambda: [_circle(20.0)], lambda: GEO)
    fence.check(_state(10.0, vx=2.0))
    assert not fence.breached and ap.modes == []
    fence.check(_state(19.5, vx=4.0))  # inside, but it would stop outside
    assert not fence.breached and ap.modes == ["AUTO.LOITER"]
    assert ap.texts == ["Geofence breached, holding position"]
    stop_x = 19.5 + 4.0 * 4.0 * 0.5 / 3.0
    assert ap.nav.hold.x == pytest.approx(stop_x) and ap.nav.hold.z == 10.0
    fence.check(_state(21.0, vx=4.0))  # the same breach acts once
    assert fence.breached and len(ap.modes) == 1


@pytest.mark.parametrize(("action", "mode"), [(3.0, "AUTO.RTL"), (5.0, "land"), (0.0, None)])
def test_the_breach_action_is_the_parameters(action: float, mode: str | None) -> None:
    ap = RecordingCommander(fence_action=action)
    Geofence(ap, lambda: [_circle(20.0)], lambda: GEO).check(_state(25.0))
    assert ap.modes == ([] if mode is None else [mode])


def test_no_fence_or_disarmed_takes_no_action() -> None:
    ap = RecordingCommander(fence_action=2.0, armed=False)
    fence = Geofence(ap, lambda: [_circle(20.0)], lambda: GEO)
    fence.check(_state(30.0))
    assert fence.breached and ap.modes == []
    empty = Geofence(RecordingCommander(2.0), list, lambda: GEO)
    empty.check(_state(1e4))
    assert not empty.breached


# -- the mission flight's plan -----------------------------------------------------------


def _waypoint(seq: int, north: float, east: float) -> MissionItem:
    lat, lon = GEO.to_global_e7(north, east)
    return MissionItem(seq, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_WAYPOINT,
                       0, 1, 0.0, 1.0, 0.0, math.nan, lat, lon, 10.0, MISSION)  # fmt: skip


def _flight(items: list[MissionItem], first_wp_max_m: float) -> tuple[MissionFlight, list]:
    sent: list = []
    missions = MissionProtocol(sent.append)
    missions.stores[MISSION] = items
    ap = SimpleNamespace(
        flavour=flavour("px4"), home_ned=(0.0, 0.0, 0.0), mode=SimpleNamespace(behaviour=None)
    )
    flight = MissionFlight(
        ap, missions, {"first_waypoint_max_m": first_wp_max_m}, lambda: GEO, list, sent.append
    )
    return flight, sent


def test_a_mission_is_ready_unless_its_first_waypoint_is_too_far() -> None:
    near = [_waypoint(0, 30.0, 0.0), _waypoint(1, 30.0, 30.0)]
    flight, _ = _flight(near, first_wp_max_m=100.0)
    assert flight.ready() and flight.too_far() == ""
    far, _ = _flight([_waypoint(0, 300.0, 0.0)], first_wp_max_m=100.0)
    assert not far.ready() and "300" in far.too_far()
    empty, _ = _flight([], first_wp_max_m=100.0)
    assert not empty.ready()


def test_mission_current_reports_the_plan() -> None:
    flight, sent = _flight([_waypoint(0, 5.0, 0.0), _waypoint(1, 5.0, 5.0)], 900.0)
    flight.send_current()
    (current,) = sent
    assert current.get_type() == "MISSION_CURRENT"
    assert (current.seq, current.total) == (0, 2)
    flight.ap.mode.behaviour = Behaviour.MISSION
    assert flight.set_current(1) and flight.current_message().seq == 1


# -- the navigator's modes (over a real simulator: they read its state) --------------------


@pytest.fixture(scope="module")
def navigator():
    from uav_sar_sim.mavlink.navigation import Navigator
    from uav_sar_sim.mavlink.vehicle_config import Limits
    from uav_sar_sim.sim import Simulator

    sim = Simulator("open", seed=0)
    sim.reset(seed=0, airborne=True)
    settings = dict(_table().settings)
    settings.update(max_speed_m_s=5.0)
    nav = Navigator(sim, settings, Limits(), lambda sev, text: None)
    yield nav
    sim.close()


def _enter(nav, b: Behaviour, armed: bool = True, needs_setpoints: bool = True):
    nav.reset()
    nav.enter(b, armed, needs_setpoints, None)
    return nav.setpoint(b)


def test_hold_and_follow_without_a_target_hold_where_they_began(navigator) -> None:
    x, y, z = navigator.sim.state.position
    for b in (Behaviour.HOLD, Behaviour.FOLLOW):
        sp = _enter(navigator, b)
        assert (sp.x, sp.y, sp.z) == (x, y, z), b


def test_offboard_holds_only_where_it_needs_no_setpoints(navigator) -> None:
    assert _enter(navigator, Behaviour.OFFBOARD, needs_setpoints=True) is None  # PX4
    sp = _enter(navigator, Behaviour.OFFBOARD, needs_setpoints=False)  # ArduCopter GUIDED
    assert sp is not None and sp.z == navigator.sim.state.position[2]


def test_land_and_manual_descend_where_they_began(navigator) -> None:
    x, y, _ = navigator.sim.state.position
    for b in (Behaviour.LAND, Behaviour.MANUAL):
        sp = _enter(navigator, b)
        assert (sp.x, sp.y) == (x, y) and sp.vz < 0.0, b
        assert navigator.landing(b) is (b is Behaviour.LAND)


def test_rtl_climbs_to_the_return_altitude_first(navigator) -> None:
    sp = _enter(navigator, Behaviour.RTL)
    home_up = -navigator.home_ned[2]
    assert navigator.rtl_phase.value == "climb"
    assert sp.z == max(navigator.sim.state.position[2], home_up + navigator.s["rtl_alt_m"])


def test_takeoff_climbs_when_armed_only(navigator) -> None:
    sp = _enter(navigator, Behaviour.TAKEOFF)
    assert navigator.takeoff is not None and sp is not None
    assert _enter(navigator, Behaviour.TAKEOFF, armed=False) is None


def test_modes_without_their_plan_fly_nothing(navigator) -> None:
    for b in (Behaviour.MISSION, Behaviour.ORBIT, Behaviour.TERMINATION):
        assert _enter(navigator, b) is None, b
