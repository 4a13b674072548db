"""Flying uploaded missions and enforcing an uploaded geofence, in lockstep, in memory.

Each test uploads with pymavlink, flies with world-control STEP and checks what
a ground station sees: MISSION_ITEM_REACHED, MISSION_CURRENT, modes, landing.
"""

from __future__ import annotations

import math
import struct

import pytest
from gcs_harness import HOLD
from mission_helpers import NAN, at, fly, item, open_vehicle, reached, upload
from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.mavlink.flavour import px4_custom_mode

m = mavlink
MISSION_MODE = px4_custom_mode(4, 4)
RTL_MODE = px4_custom_mode(4, 5)
FENCE = m.MAV_MISSION_TYPE_FENCE
SPEED = m.MAV_CMD_DO_CHANGE_SPEED


def _set_gf_action(gcs, value: int) -> int:
    """PARAM_SET GF_ACTION as PX4 takes an INT32 (bit for bit, typed); the value echoed."""
    wire = struct.unpack("<f", struct.pack("<i", value))[0]
    gcs.send(m.MAVLink_param_set_message(1, 1, b"GF_ACTION", wire, m.MAV_PARAM_TYPE_INT32))
    echoed = gcs.wait_type("PARAM_VALUE").param_value
    return struct.unpack("<i", struct.pack("<f", echoed))[0]


def north_east(gcs) -> tuple[float, float, float]:
    p = gcs.get("LOCAL_POSITION_NED")
    return p.x, p.y, p.z


def start(vehicle, gcs, items) -> None:
    assert upload(gcs, items).type == m.MAV_MISSION_ACCEPTED
    assert gcs.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
    assert gcs.command(m.MAV_CMD_MISSION_START, 0, 0).result == m.MAV_RESULT_ACCEPTED
    assert vehicle.autopilot.mode.custom_mode == MISSION_MODE


def test_takeoff_speed_hold_loiter_and_land():
    vehicle, gcs = open_vehicle(seed=3)
    try:
        home = vehicle.autopilot.home_ned
        items = [
            item(0, 0, 0, z=12.0, cmd=m.MAV_CMD_NAV_TAKEOFF),
            item(1, 0, 0, cmd=SPEED, frame=m.MAV_FRAME_MISSION, p=(1, 8.0, -1, 0)),
            item(2, *at(vehicle, 25.0, 0.0), z=12.0, p=(3.0, 1.0, 0, NAN)),
            item(3, *at(vehicle, 25.0, 25.0), z=8.0, cmd=m.MAV_CMD_NAV_LOITER_TIME,
                 p=(2.0, 0, 0, NAN)),
            item(4, *at(vehicle, 0.0, 25.0), z=0.0, cmd=m.MAV_CMD_NAV_LAND),
        ]  # fmt: skip
        start(vehicle, gcs, items)
        got = fly(gcs, 600, until=lambda ms: 3 in reached(ms))
        assert reached(got) == [0, 1, 2, 3]
        assert max(x.groundspeed for x in got if x.get_type() == "VFR_HUD") > 6.5
        n, e, d = north_east(gcs)
        assert math.hypot(n - home[0] - 25.0, e - home[1] - 25.0) < 2.0 and abs(d + 8.0) < 1.0
        got += fly(gcs, 600, until=lambda ms: not gcs.armed())
        assert reached(got) == [0, 1, 2, 3, 4]
        n, e, _ = north_east(gcs)
        assert math.hypot(n - home[0], e - home[1] - 25.0) < 1.5
        states = [x.landed_state for x in got if x.get_type() == "EXTENDED_SYS_STATE"]
        assert m.MAV_LANDED_STATE_TAKEOFF in states and m.MAV_LANDED_STATE_LANDING in states
        cur = [x for x in got if x.get_type() == "MISSION_CURRENT"]
        assert [c.seq for c in cur] == sorted(c.seq for c in cur)
        assert cur[-1].mission_state == m.MISSION_STATE_COMPLETE and cur[-1].total == 5
        at_2 = _time_of(got, lambda x: x.get_type() == "MISSION_ITEM_REACHED" and x.seq == 2)
        left_2 = _time_of(got, lambda x: x.get_type() == "MISSION_CURRENT" and x.seq == 3)
        assert 3000 <= left_2 - at_2 <= 3300  # the waypoint's 3 s hold time
    finally:
        vehicle.close()


def _time_of(msgs, pred) -> int:
    """time_boot_ms of the frame that carried the first message for which ``pred`` holds."""
    i = next(i for i, x in enumerate(msgs) if pred(x))
    return next(x.time_boot_ms for x in msgs[i:] if x.get_type() == "LOCAL_POSITION_NED")


def test_ends_holding_at_the_last_item_or_returns_with_an_rtl_item():
    vehicle, gcs = open_vehicle(seed=3)
    try:
        home = vehicle.autopilot.home_ned
        start(vehicle, gcs, [item(0, *at(vehicle, 0.0, 15.0))])
        got = fly(gcs, 400, until=lambda ms: 0 in reached(ms))
        fly(gcs, 30)
        assert vehicle.autopilot.mode.custom_mode == MISSION_MODE
        n, e, d = north_east(gcs)
        assert math.hypot(n - home[0], e - home[1] - 15.0) < 1.0 and abs(d + 10.0) < 1.0
        assert gcs.get("MISSION_CURRENT").mission_state == m.MISSION_STATE_COMPLETE
        items = [
            item(0, *at(vehicle, 10.0, 15.0)),
            item(1, 0, 0, 0, m.MAV_CMD_NAV_RETURN_TO_LAUNCH),
        ]
        assert upload(gcs, items).type == m.MAV_MISSION_ACCEPTED
        gcs.command(m.MAV_CMD_MISSION_START, 0, 0)
        got = fly(gcs, 400, until=lambda ms: vehicle.autopilot.mode.custom_mode == RTL_MODE)
        assert reached(got) == [0, 1]
    finally:
        vehicle.close()


def test_mission_mode_is_refused_without_a_mission_and_set_current_skips():
    vehicle, gcs = open_vehicle(seed=3, airborne=True)
    try:
        assert gcs.set_mode(4, 4).result == m.MAV_RESULT_TEMPORARILY_REJECTED
        assert gcs.command(m.MAV_CMD_MISSION_START).result == m.MAV_RESULT_DENIED
        items = [item(i, *at(vehicle, 8.0 * i, 0.0)) for i in range(4)]
        assert upload(gcs, items).type == m.MAV_MISSION_ACCEPTED
        assert gcs.command(m.MAV_CMD_MISSION_START, 2).result == m.MAV_RESULT_ACCEPTED
        got = fly(gcs, 300, until=lambda ms: 3 in reached(ms))
        assert reached(got) == [2, 3]
        items = [item(0, *at(vehicle, 0.0, 0.0), cmd=m.MAV_CMD_NAV_LOITER_UNLIM)]
        assert upload(gcs, items).type == m.MAV_MISSION_ACCEPTED
        gcs.command(m.MAV_CMD_MISSION_START, 0)
        got = fly(gcs, 300, until=lambda ms: 0 in reached(ms))
        got = fly(gcs, 50)
        cur = gcs.get("MISSION_CURRENT")
        assert cur.mission_state == m.MISSION_STATE_ACTIVE and cur.mission_mode == 1
    finally:
        vehicle.close()


def test_ardupilot_auto_skips_the_home_item():
    vehicle, gcs = open_vehicle(seed=3, airborne=True, autopilot="ardupilot")
    try:
        items = [item(0, *at(vehicle, 0.0, 0.0), z=0.0, frame=m.MAV_FRAME_GLOBAL_INT)]
        items += [item(i, *at(vehicle, 10.0 * i, 0.0)) for i in (1, 2)]
        assert upload(gcs, items).type == m.MAV_MISSION_ACCEPTED
        assert gcs.command(m.MAV_CMD_DO_SET_MODE, 1, 3).result == m.MAV_RESULT_ACCEPTED
        got = fly(gcs, 300, until=lambda ms: 2 in reached(ms))
        assert reached(got) == [1, 2]
        assert gcs.get("MISSION_CURRENT").total == 2
    finally:
        vehicle.close()


def _fence_square(vehicle, half: float, cmd=m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION):
    corners = [(-half, -half), (half, -half), (half, half), (-half, half)]
    return [
        item(i, *at(vehicle, n, e), cmd=cmd, p=(4, 0, 0, 0), mission_type=FENCE)
        for i, (n, e) in enumerate(corners)
    ]


@pytest.mark.parametrize("action, mode", [(2, HOLD), (3, RTL_MODE)])
def test_geofence_breach_takes_gf_action(action, mode):
    vehicle, gcs = open_vehicle(seed=3, airborne=True)
    try:
        assert upload(gcs, _fence_square(vehicle, 15.0), FENCE).type == m.MAV_MISSION_ACCEPTED
        assert _set_gf_action(gcs, action) == action
        home = vehicle.autopilot.home_ned
        items = [item(0, *at(vehicle, 40.0, 0.0))]
        start(vehicle, gcs, items)
        fly(gcs, 300, until=lambda ms: vehicle.autopilot.mode.custom_mode == mode)
        assert any("Geofence breached" in t for _, _, t in gcs.texts)
        if action == 2:
            fly(gcs, 60)
            n, _, _ = north_east(gcs)
            assert 11.0 < n - home[0] < 15.5
            assert vehicle.autopilot.mode.custom_mode == HOLD
    finally:
        vehicle.close()


def test_exclusion_circle_and_the_geofence_health_bit():
    vehicle, gcs = open_vehicle(seed=3, airborne=True)
    try:
        circle = item(0, *at(vehicle, 0.0, 0.0), cmd=m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                      p=(5.0, 0, 0, 0), mission_type=FENCE)  # fmt: skip
        assert _set_gf_action(gcs, 1) == 1
        assert upload(gcs, [circle], FENCE).type == m.MAV_MISSION_ACCEPTED
        fly(gcs, 10)
        assert not gcs.get("SYS_STATUS").onboard_control_sensors_health & m.MAV_SYS_STATUS_GEOFENCE
        assert any(t == "Geofence breached" for _, _, t in gcs.texts)
        gcs.send(m.MAVLink_mission_clear_all_message(1, 1, FENCE))
        fly(gcs, 10)
        assert gcs.get("SYS_STATUS").onboard_control_sensors_health & m.MAV_SYS_STATUS_GEOFENCE
    finally:
        vehicle.close()


def test_return_goes_to_the_nearest_rally_point():
    vehicle, gcs = open_vehicle(seed=3)
    try:
        rally = item(0, *at(vehicle, 0.0, 35.0), cmd=m.MAV_CMD_NAV_RALLY_POINT,
                     mission_type=m.MAV_MISSION_TYPE_RALLY)  # fmt: skip
        assert upload(gcs, [rally], m.MAV_MISSION_TYPE_RALLY).type == m.MAV_MISSION_ACCEPTED
        gcs.send(m.MAVLink_param_set_message(1, 1, b"RTL_RETURN_ALT", 12.0, 9))
        gcs.wait_type("PARAM_VALUE")
        items = [item(0, *at(vehicle, 0.0, 25.0)), item(1, 0, 0, 0, m.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
        start(vehicle, gcs, items)
        nav = vehicle.autopilot.nav
        fly(gcs, 600, until=lambda ms: nav.rtl_phase.value == "land")
        hx, hy, _ = vehicle.frame.enu(*vehicle.autopilot.home_ned)  # world ENU, as nav.land
        x, y, _ = nav.land
        assert math.hypot(x - hx - 35.0, y - hy) < 1.5  # ENU x east, y north
    finally:
        vehicle.close()
