"""Autopilot parameters: PX4's and ArduCopter's names, types, defaults, effects; PARAM_SET."""

from __future__ import annotations

import math
import struct

import pytest
from gcs_harness import memory_vehicle
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.mavlink.params import load_catalogue
from uav_sar_sim.tomlconfig import ConfigError

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def _bits(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


def _int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def _all(gcs) -> dict[str, object]:
    gcs.send(mavlink.MAVLink_param_request_list_message(1, 1))
    return {m.param_id: m for m in gcs.poll() if m.get_type() == "PARAM_VALUE"}


def test_catalogue_has_what_setup_scripts_set() -> None:
    cat = {f: {p.name: p for p in specs} for f, specs in load_catalogue().items()}
    for name in ("NAV_RCL_ACT", "COM_RCL_EXCEPT", "NAV_DLL_ACT", "COM_RC_IN_MODE", "MAV_SYS_ID"):
        assert cat["px4"][name].type == INT32
    assert cat["px4"]["NAV_RCL_ACT"].default == 2 and cat["px4"]["MIS_TAKEOFF_ALT"].default == 2.5
    assert cat["px4"]["MPC_TKO_SPEED"].default == 1.5 and cat["px4"]["MPC_XY_CRUISE"].default == 5
    assert cat["ardupilot"]["ARMING_CHECK"].type == INT32
    assert cat["ardupilot"]["FS_THR_ENABLE"].type == mavlink.MAV_PARAM_TYPE_INT8
    assert cat["ardupilot"]["WPNAV_SPEED"].type == REAL32
    assert len(cat["px4"]) >= 40 and len(cat["ardupilot"]) >= 40


def test_a_bad_catalogue_entry_names_the_file_and_the_field(tmp_path) -> None:
    bad = tmp_path / "params.toml"
    bad.write_text('[px4]\nNAV_RCL_ACT = { type = "INT8", default = 2, min = 1, max = 6 }\n')
    with pytest.raises(ConfigError, match=r"params.toml: \[px4.NAV_RCL_ACT\] type"):
        load_catalogue(bad)
    bad.write_text('[ardupilot]\nRTL_ALT = { type = "INT32", default = 1, min = 30, max = 99 }\n')
    with pytest.raises(ConfigError, match=r"\[ardupilot.RTL_ALT\] default"):
        load_catalogue(bad)


def test_px4_sends_integers_bytewise_and_refuses_the_wrong_type() -> None:
    vehicle, gcs = memory_vehicle()
    try:
        values = _all(gcs)
        rcl = values["NAV_RCL_ACT"]
        assert rcl.param_type == INT32 and _int(rcl.param_value) == 2
        assert values["MIS_TAKEOFF_ALT"].param_value == 2.5
        assert len(values) == rcl.param_count == len(vehicle.table.specs)
        gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"NAV_RCL_ACT", _bits(1), INT32))
        echo = gcs.wait_type("PARAM_VALUE")
        assert echo.param_id == "NAV_RCL_ACT" and _int(echo.param_value) == 1
        gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"NAV_RCL_ACT", 3.0, REAL32))
        unchanged = gcs.wait_type("PARAM_VALUE")
        assert _int(unchanged.param_value) == 1
        assert any("[pm] param types mismatch param: NAV_RCL_ACT" in t for _, _, t in gcs.texts)
        gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, REAL32))
        assert gcs.wait_type("PARAM_ERROR").error == mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST
        assert any("[pm] unknown param: NO_SUCH_PARAM" in t for _, _, t in gcs.texts)
    finally:
        vehicle.close()


def test_out_of_range_is_stored_as_px4_stores_it_and_the_setting_is_clamped() -> None:
    vehicle, gcs = memory_vehicle()
    try:
        gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", 50.0, REAL32))
        assert gcs.wait_type("PARAM_VALUE").param_value == 50.0
        assert vehicle.autopilot.s["cruise_speed_m_s"] == 20.0
    finally:
        vehicle.close()


def test_ardupilot_casts_and_arming_check_zero_skips_prearm_checks() -> None:
    vehicle, gcs = memory_vehicle(autopilot="ardupilot")
    try:
        values = _all(gcs)
        assert values["ARMING_CHECK"].param_type == INT32
        assert values["ARMING_CHECK"].param_value == 1.0  # C cast
        assert values["WPNAV_SPEED"].param_value == 1000.0 and values["RTL_ALT"].param_value == 6000
        gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"ARMING_CHECK", 0.4, REAL32))
        echo = gcs.wait_type("PARAM_VALUE")
        assert echo.param_type == INT32 and echo.param_value == 0.0
        assert vehicle.autopilot.s["arming_checks"] == 0.0
        vehicle.sim.battery.remaining = 0.05
        assert vehicle.autopilot.arm_check() == ""  # battery pre-arm check skipped
    finally:
        vehicle.close()


def _arm_and_take_off(gcs, autopilot: str, altitude: float) -> None:
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if autopilot == "ardupilot":
        gcs.command(mavlink.MAV_CMD_DO_SET_MODE, custom, apm.COPTER_MODE_GUIDED)
    assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    takeoff = mavlink.MAV_CMD_NAV_TAKEOFF
    assert gcs.command(takeoff, 0, 0, 0, math.nan, 0, 0, altitude).result == 0


def test_px4_takes_off_to_mis_takeoff_alt_by_default() -> None:
    vehicle, gcs = memory_vehicle()
    try:
        _arm_and_take_off(gcs, "px4", math.nan)
        gcs.step_until(lambda g: g.get("HEARTBEAT").custom_mode == 0x03040000, 200)
        assert -gcs.get("LOCAL_POSITION_NED").z == pytest.approx(2.5, abs=0.5)
    finally:
        vehicle.close()


@pytest.mark.parametrize(("autopilot", "speed"), [("px4", 1.5), ("ardupilot", 2.5)])
def test_takeoff_climbs_at_mpc_tko_speed_or_wpnav_speed_up(autopilot: str, speed: float) -> None:
    vehicle, gcs = memory_vehicle(autopilot=autopilot)
    try:
        home = gcs.get("HOME_POSITION").altitude * 1e-3
        _arm_and_take_off(gcs, autopilot, (home if autopilot == "px4" else 0.0) + 10.0)
        gcs.step(30)
        assert -gcs.get("LOCAL_POSITION_NED").vz == pytest.approx(speed, abs=0.2)
    finally:
        vehicle.close()


def test_reposition_flies_at_the_cruise_speed() -> None:
    vehicle, gcs = memory_vehicle()
    try:
        gcs.reset(seed=3, airborne=True)
        gp = gcs.get("GLOBAL_POSITION_INT")
        lat = gp.lat * 1e-7 + 60.0 / 111_320.0  # 60 m north
        reposition = mavlink.MAV_CMD_DO_REPOSITION
        ack = gcs.command(reposition, -1, 0, 0, math.nan, lat, gp.lon * 1e-7, gp.alt * 1e-3)
        assert ack.result == 0
        gcs.step(60)
        lp = gcs.get("LOCAL_POSITION_NED")
        assert math.hypot(lp.vx, lp.vy) == pytest.approx(5.0, abs=0.5)  # MPC_XY_CRUISE
    finally:
        vehicle.close()
