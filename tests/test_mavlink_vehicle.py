"""The simulator as a MAVLink vehicle: protocol units in this process.

The vehicle runs in this process over the in-memory link (the same bytes as
UDP), driven by the ground station of gcs_harness.py; the flights with the
vehicle as a separate process are in test_mavlink_udp.py.
"""

from __future__ import annotations

import math
import struct

import pytest
from gcs_harness import (
    ARMED,
    HOLD,
    MASK_POSITION_YAW,
    MASK_VELOCITY_ALT_YAW,
    MASK_VELOCITY_YAW,
    NAN,
    OFFBOARD,
    PAUSE,
    RESET,
    STATUS,
    SURVIVOR,
    WORLD,
    Gcs,
    MemoryTransport,
    memory_vehicle,
)
from pymavlink.dialects.v20 import common as mavlink

from sar_common.mavlink_wire import PacketScanner
from uav_sar_sim.frames import enu_to_ned, euler_enu_to_ned, ned_to_enu
from uav_sar_sim.mavlink import memory_link_pair, start_in_process
from uav_sar_sim.mavlink.flavour import ARDUPILOT, PX4
from uav_sar_sim.mavlink.geo import GeoOrigin
from uav_sar_sim.mavlink.setpoints import SetpointError, SetpointLimits, decode_local_ned
from uav_sar_sim.mavlink.vehicle_config import load_vehicle_config

INT32 = mavlink.MAV_PARAM_TYPE_INT32


@pytest.fixture
def mem():
    vehicle, gcs = memory_vehicle()
    yield vehicle, gcs
    vehicle.close()


# -- protocol units -------------------------------------------------------------------------


def test_memory_link_queues_or_delivers_synchronously():
    a, b = memory_link_pair()
    assert b.read() == b""
    a.write(b"abc")
    a.write(b"def")
    assert b.read() == b"abcdef"
    assert b.read() == b""
    got = []
    b.set_receiver(lambda data: (got.append(data), b.write(b"reply:" + data)))
    a.write(b"x")
    assert got == [b"x"]
    assert a.read() == b"reply:x"
    b.close()
    a.write(b"dropped")
    assert got == [b"x"]


def test_decoder_finds_packets_among_garbage_and_bad_crcs():
    mav = mavlink.MAVLink(None, 255, 190)
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav)
    bad = bytearray(
        mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
    )
    bad[-1] ^= 0xFF
    v1 = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav, force_mavlink1=True)
    fake_header = bytes([0xFD, 200, 0, 0, 0, 1, 1, 0, 0, 0])  # claims 200 bytes
    data = b"\x00\xfd\xfe junk" + bytes(bad) + fake_header + hb + v1 + hb[:7]
    dec = PacketScanner()
    msgs = dec.decode(data)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
    assert dec.bad_crc >= 1 and dec.garbage_bytes > 0 and dec.truncated >= 1


def _limits() -> SetpointLimits:
    return SetpointLimits(22.0, 3.0, 1.5, math.radians(200), 10000.0, 500.0)


def test_setpoint_decoding_masks_frames_and_clamps():
    gcs = Gcs(None)
    pos, yaw = (10.0, 20.0, -5.0), math.pi / 2  # NED, facing east
    sp, vel_only = decode_local_ned(
        gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=3.0, vy=-1.0, vz=0.5, yaw=0.3), pos, yaw, _limits()
    )
    assert vel_only
    assert (sp.vx, sp.vy, sp.vz) == pytest.approx(ned_to_enu(3.0, -1.0, 0.5))
    assert math.isnan(sp.x) and math.isnan(sp.z)
    sp, vel_only = decode_local_ned(
        gcs.setpoint_msg(MASK_POSITION_YAW, x=1.0, y=2.0, z=-10.0), pos, yaw, _limits()
    )
    assert not vel_only and (sp.x, sp.y, sp.z) == (2.0, 1.0, 10.0) and math.isnan(sp.vx)
    sp, _ = decode_local_ned(
        gcs.setpoint_msg(MASK_VELOCITY_ALT_YAW, z=-10.0, vx=1.0), pos, yaw, _limits()
    )
    assert sp.z == 10.0 and math.isnan(sp.vz)
    sp, _ = decode_local_ned(
        gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=1e9, vy=1e9, vz=-1e9), pos, yaw, _limits()
    )
    assert math.hypot(sp.vx, sp.vy) == pytest.approx(22.0) and sp.vz == pytest.approx(3.0)
    body = mavlink.MAV_FRAME_BODY_NED
    sp, _ = decode_local_ned(
        gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=2.0, frame=body), pos, yaw, _limits()
    )
    assert (sp.vx, sp.vy) == pytest.approx((2.0, 0.0), abs=1e-9)  # forward = east
    offset = mavlink.MAV_FRAME_LOCAL_OFFSET_NED
    sp, _ = decode_local_ned(
        gcs.setpoint_msg(MASK_POSITION_YAW, x=1.0, z=-1.0, frame=offset), pos, yaw, _limits()
    )
    assert (sp.x, sp.y, sp.z) == pytest.approx((20.0, 11.0, 6.0))
    accel = mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 0x0C07, 0, 0, 0, 1.0, 0, 0, 0.5, -0.2, 0.1, 0, 0
    )  # velocity + acceleration feed-forward, NED -> ENU
    sp, _ = decode_local_ned(accel, pos, yaw, _limits())
    assert (sp.vx, sp.vy, sp.ax, sp.ay, sp.az) == pytest.approx((0.0, 1.0, -0.2, 0.5, -0.1))
    rate = 0x05C7  # velocity + yaw rate
    sp, _ = decode_local_ned(gcs.setpoint_msg(rate, yaw_rate=10.0), pos, yaw, _limits())
    assert math.isnan(sp.yaw) and sp.yaw_rate == pytest.approx(-math.radians(200))
    for bad in (
        gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=NAN),
        gcs.setpoint_msg(MASK_VELOCITY_YAW, vy=math.inf),
        gcs.setpoint_msg(MASK_POSITION_YAW, x=1e12),
        gcs.setpoint_msg(MASK_VELOCITY_YAW, frame=mavlink.MAV_FRAME_GLOBAL),
        gcs.setpoint_msg(MASK_VELOCITY_YAW, frame=mavlink.MAV_FRAME_BODY_FRD),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0x0C07, 0, 0, 0, 0, 0, 0, math.inf, 0, 0, 0, 0
        ),  # an acceleration that is not finite
        gcs.setpoint_msg(MASK_VELOCITY_YAW | 512),
        gcs.setpoint_msg(0x0FFF),
    ):
        with pytest.raises(SetpointError):
            decode_local_ned(bad, pos, yaw, _limits())


def test_mode_numbers_of_both_flavours():
    assert PX4.mode("OFFBOARD").custom_mode == 6 << 16
    assert PX4.mode("AUTO.LOITER").custom_mode == 4 << 16 | 3 << 24
    assert PX4.mode_from_command(4, 6).name == "AUTO.LAND"
    assert PX4.mode_from_custom(3 << 16).name == "POSCTL"
    assert PX4.mode_from_command(4, 0) is None
    assert ARDUPILOT.mode("BRAKE").custom_mode == 17
    assert ARDUPILOT.mode_from_command(4, 0).name == "GUIDED"
    assert ARDUPILOT.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def test_vehicle_config_file_is_valid():
    cfg = load_vehicle_config()
    assert cfg.system_id == 1 and cfg.world_control_component == WORLD
    assert cfg.params["px4"] == {}  # PX4's own defaults throughout
    assert cfg.params["ardupilot"] == {"RTL_ALT": 6000.0}


def test_lockstep_frame_is_waiting_when_write_returns(mem):
    vehicle, gcs = mem
    t0 = vehicle.sim.time_s
    gcs.t.write(gcs.pack(gcs.setpoint_msg(MASK_VELOCITY_YAW)))
    data = gcs.t.ep.read()
    msgs = [m for m in gcs.rx.parse_buffer(data)]
    names = [m.get_type() for m in msgs]
    assert names[-1] == "LOCAL_POSITION_NED"
    assert {"ATTITUDE", "GLOBAL_POSITION_INT", "OBSTACLE_DISTANCE", "BATTERY_STATUS"} <= set(names)
    assert vehicle.sim.time_s == pytest.approx(t0 + 0.1)
    assert msgs[-1].time_boot_ms == round(vehicle.sim.time_s * 1000)


def test_lockstep_is_deterministic():
    runs = []
    for _ in range(2):
        vehicle, gcs = memory_vehicle(seed=11, airborne=True)
        out = bytearray()
        sp = gcs.setpoint_msg(MASK_VELOCITY_ALT_YAW, z=-10.0, vx=4.0, vy=2.0, yaw=0.5)
        for _ in range(60):
            gcs.t.write(gcs.pack(sp))
            out += gcs.t.ep.read()
        runs.append(bytes(out))
        vehicle.close()
    assert runs[0] == runs[1] and len(runs[0]) > 10000


def test_telemetry_matches_the_simulator(mem):
    vehicle, gcs = mem
    gcs.reset(seed=4, airborne=True)
    for _ in range(5):
        gcs.step_setpoint(gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=2.0, vy=1.0, yaw=1.0))
    st = vehicle.sim.state
    lp = gcs.get("LOCAL_POSITION_NED")
    assert (lp.x, lp.y, lp.z) == pytest.approx(vehicle.frame.ned(*st.position), abs=1e-4)
    assert (lp.vx, lp.vy, lp.vz) == pytest.approx(enu_to_ned(*st.velocity), abs=1e-4)
    att = gcs.get("ATTITUDE")
    assert (att.roll, att.pitch, att.yaw) == pytest.approx(euler_enu_to_ned(*st.euler), abs=1e-5)
    assert att.time_boot_ms == lp.time_boot_ms == round(st.time_s * 1000)
    home = gcs.get("HOME_POSITION")
    mission = vehicle.sim.mission
    geo = GeoOrigin(mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m)
    gp = gcs.get("GLOBAL_POSITION_INT")
    n, e, _ = geo.to_local(gp.lat * 1e-7, gp.lon * 1e-7, 0.0)
    assert (n, e) == pytest.approx(enu_to_ned(*st.position)[:2], abs=0.02)
    assert gp.alt == pytest.approx((mission.home.alt_m - lp.z) * 1000, abs=2)
    assert gp.relative_alt == pytest.approx((home.z - lp.z) * 1000, abs=2)
    ft = gcs.get("FOLLOW_TARGET", SURVIVOR)
    sn, se, sd = geo.to_local(ft.lat * 1e-7, ft.lon * 1e-7, ft.alt)
    assert (sn, se, sd) == pytest.approx(enu_to_ned(*st.survivor.position), abs=0.02)
    od = gcs.get("OBSTACLE_DISTANCE")
    assert od.frame == mavlink.MAV_FRAME_BODY_FRD and od.increment_f == pytest.approx(5.0)
    for r, d in zip(st.lidar.ranges_m, od.distances, strict=True):
        if r >= st.lidar.range_max_m:
            assert d == od.max_distance + 1
        else:
            assert d == max(od.min_distance, round(r * 100))
    bat = gcs.get("BATTERY_STATUS")
    assert bat.battery_remaining == round(st.battery.remaining * 100)
    assert bat.voltages[0] == round(st.battery.voltage_v * 1000)


def test_discovery_messages_describe_a_healthy_px4_vehicle(mem):
    vehicle, gcs = mem
    hb = gcs.get("HEARTBEAT")
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & ARMED
    assert hb.custom_mode == HOLD and hb.system_status == mavlink.MAV_STATE_STANDBY
    ss = gcs.get("SYS_STATUS")
    wanted = (
        mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
        | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | mavlink.MAV_SYS_STATUS_SENSOR_GPS
        | mavlink.MAV_SYS_STATUS_SENSOR_PROXIMITY
        | mavlink.MAV_SYS_STATUS_PREARM_CHECK
    )
    for bits in (
        ss.onboard_control_sensors_present,
        ss.onboard_control_sensors_enabled,
        ss.onboard_control_sensors_health,
    ):
        assert bits & wanted == wanted
    assert not ss.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    assert gcs.get("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    ack = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    av = gcs.wait_type("AUTOPILOT_VERSION")
    for cap in (
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    ):
        assert av.capabilities & cap
    ack = gcs.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and gcs.wait_type("AUTOPILOT_VERSION")


def test_parameters_and_empty_mission(mem):
    vehicle, gcs = mem
    gcs.send(mavlink.MAVLink_param_request_list_message(1, 1))
    values = [m for m in gcs.poll() if m.get_type() == "PARAM_VALUE"]
    names = {m.param_id: m.param_value for m in values}
    assert names["COM_OF_LOSS_T"] == 1.0 and names["MIS_TAKEOFF_ALT"] == 2.5
    assert len(values) == values[0].param_count
    gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 2.5, 9))
    echo = gcs.wait_type("PARAM_VALUE")
    assert echo.param_id == "COM_OF_LOSS_T" and echo.param_value == 2.5
    assert vehicle.autopilot.s["offboard_timeout_s"] == 2.5
    gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    err = gcs.wait_type("PARAM_ERROR")
    assert err.error == mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST
    gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"MAV_SYS_ID", 7.0, 9))
    assert gcs.wait_type("PARAM_ERROR").error == mavlink.MAV_PARAM_ERROR_READ_ONLY
    unchanged = gcs.wait_type("PARAM_VALUE")
    assert unchanged.param_id == "MAV_SYS_ID" and unchanged.param_type == INT32
    assert struct.unpack("<i", struct.pack("<f", unchanged.param_value))[0] == 1  # byte-wise
    gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert gcs.wait_type("PARAM_VALUE").param_index == 0
    gcs.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    assert gcs.wait_type("MISSION_COUNT").count == 0
    gcs.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    assert gcs.wait_type("MISSION_REQUEST_INT").seq == 0  # an upload: test_mission_protocol.py
    gcs.send(mavlink.MAVLink_mission_clear_all_message(1, 1, 0))
    assert gcs.wait_type("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.set_mode(4, 4).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def test_message_intervals_and_requests(mem):
    vehicle, gcs = mem
    ack = gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    gcs.step(1)
    gcs.count.pop("ATTITUDE", None)
    gcs.step(3)
    assert "ATTITUDE" not in gcs.count
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0)
    gcs.step(3)
    assert gcs.count["ATTITUDE"] >= 1
    gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SYS_STATUS, 500000)
    gcs.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
    assert gcs.wait_type("MESSAGE_INTERVAL").interval_us == 500000
    gcs.count.pop("SYS_STATUS", None)
    gcs.step(10)  # 1 s of simulation at 10 Hz
    assert gcs.count["SYS_STATUS"] == 1  # one frame for the whole STEP
    ack = gcs.command(
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1
    )
    assert ack.result == mavlink.MAV_RESULT_DENIED  # closes every lockstep frame
    ack = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and gcs.wait_type("HOME_POSITION")
    assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 9999).result == mavlink.MAV_RESULT_DENIED
    assert gcs.command(31000).result == mavlink.MAV_RESULT_UNSUPPORTED
    gcs.send(mavlink.MAVLink_timesync_message(0, 12345))
    ts = gcs.wait_type("TIMESYNC")
    assert ts.ts1 == 12345 and ts.tc1 == round(vehicle.sim.time_s * 1e9)


def test_world_control_reset_pause_step_and_events(mem):
    vehicle, gcs = mem
    gcs.send(
        mavlink.MAVLink_param_ext_set_message(
            1, WORLD, b"MISSION", b"e1", mavlink.MAV_PARAM_EXT_TYPE_CUSTOM
        )
    )
    assert gcs.wait_type("PARAM_EXT_ACK", WORLD).param_result == mavlink.PARAM_ACK_ACCEPTED
    ack = gcs.command(RESET, 5, 1, 1, comp=WORLD)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack._header.srcComponent == WORLD
    lp = gcs.frame()
    assert lp.time_boot_ms == 0 and lp.z == pytest.approx(-10.0, abs=0.01)
    assert (WORLD, "reset", 5) in gcs.named and vehicle.sim.mission.name == "e1"
    assert gcs.mode() == OFFBOARD and gcs.armed()
    assert gcs.step(3).time_boot_ms == 300
    assert gcs.command(PAUSE, 1, comp=WORLD).result == mavlink.MAV_RESULT_ACCEPTED
    gcs.send(gcs.setpoint_msg(MASK_VELOCITY_YAW))
    assert not [m for m in gcs.poll() if m.get_type() == "LOCAL_POSITION_NED"]
    assert gcs.step(2).time_boot_ms == 500  # STEP still steps while paused
    gcs.command(PAUSE, 0, comp=WORLD)
    gcs.command(STATUS, comp=WORLD)
    gcs.poll()
    assert (WORLD, "seed", 5) in gcs.named and (WORLD, "paused", 0) in gcs.named
    sp = gcs.setpoint_msg(MASK_VELOCITY_ALT_YAW, z=-10.0, vx=22.0)
    for _ in range(300):
        gcs.step_setpoint(sp)
        if any(n in ("collision", "out_area") for _, n, _ in gcs.named):
            break
    events = [n for c, n, _ in gcs.named if c == WORLD]
    assert "collision" in events or "out_area" in events
    assert any(c == WORLD and ("collision" in t or "out_of_area" in t) for c, _, t in gcs.texts)


def test_in_process_realtime_runs_on_its_own():
    vehicle, endpoint = start_in_process("train", seed=2, lockstep=False)
    gcs = Gcs(MemoryTransport(endpoint))
    try:
        first = gcs.wait_type("LOCAL_POSITION_NED", timeout=5)
        stamps = [first.time_boot_ms]
        while stamps[-1] < first.time_boot_ms + 1000:  # one second on the vehicle's clock
            stamps.append(gcs.wait_type("LOCAL_POSITION_NED", timeout=5).time_boot_ms)
        steps = {b - a for a, b in zip(stamps, stamps[1:], strict=False)}
        assert steps and all(d > 0 and d % 100 == 0 for d in steps), steps
    finally:
        vehicle.close()
