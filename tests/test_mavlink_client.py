"""MAVLink client: protocol units against a scripted in-memory autopilot
(tests/test_mavlink_client_flights.py flies the simulator's vehicle in another process)."""

from __future__ import annotations

import math
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_client import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    TYPE_MASK_VELOCITY_YAW,
    CommandRejected,
    CommandTimeout,
    HeartbeatTimeout,
    MavlinkClient,
    VelocitySetpoint,
)
from agents.link.mavlink_modes import (
    Autopilot,
    custom_mode_for,
    is_mode,
    mode_name,
    px4_custom_mode,
    set_mode_params,
)
from agents.link.vehicle_telemetry import (
    MAV_FRAME_BODY_FRD,
    TelemetryDecoder,
    decode_obstacle_distance,
)

MAV_CMD_MISSION_START = 300

# -- a scripted autopilot on an in-memory link -----------------------------------------


class FakeAutopilot:
    """Answers commands from a table; sends a HEARTBEAT on each read while it has nothing."""

    def __init__(self, autopilot: int = 12, results: dict[int, int] | None = None) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.autopilot = autopilot
        self.results = results or {}
        self.drop_first = set()
        self.received: list = []
        self.out = bytearray()
        self.custom_mode = px4_custom_mode(4, 3) if autopilot == 12 else 5
        self.armed = False

    def _send(self, msg) -> None:
        self.out += msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def heartbeat(self) -> None:
        base = 1 | (128 if self.armed else 0)
        self._send(
            mavlink.MAVLink_heartbeat_message(2, self.autopilot, base, self.custom_mode, 4, 3)
        )

    def write(self, data: bytes) -> None:
        for msg in self.rx.parse_buffer(data) or []:
            self.received.append(msg)
            if msg.get_type() != "COMMAND_LONG":
                continue
            if msg.command in self.drop_first:
                self.drop_first.discard(msg.command)
                continue
            result = self.results.get(msg.command, 0)
            if result == 0 and msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 == 1.0
            if result == 0 and msg.command == MAV_CMD_DO_SET_MODE:
                if self.autopilot == 12:
                    self.custom_mode = px4_custom_mode(int(msg.param2), int(msg.param3))
                else:
                    self.custom_mode = int(msg.param2)
            if result == 2:
                self._send(mavlink.MAVLink_statustext_message(4, b"Arming denied: test"))
            self._send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, 255, 190))
            self.heartbeat()

    def read(self) -> bytes:
        if not self.out:
            self.heartbeat()
        data = bytes(self.out)
        self.out.clear()
        return data


def _fake_client(**kw) -> tuple[MavlinkClient, FakeAutopilot]:
    fake = FakeAutopilot(**kw)
    client = MavlinkClient(fake, command_timeout_s=0.05)
    client.connect(timeout_s=1.0)
    return client, fake


# -- protocol units ---------------------------------------------------------------------


def test_px4_mode_numbers():
    assert px4_custom_mode(6) == 6 << 16
    assert custom_mode_for(Autopilot.PX4, "OFFBOARD") == 0x00060000
    assert custom_mode_for(Autopilot.PX4, "HOLD") == 4 << 16 | 3 << 24
    assert custom_mode_for(Autopilot.PX4, "TAKEOFF") == 4 << 16 | 2 << 24
    assert custom_mode_for(Autopilot.PX4, "LAND") == 4 << 16 | 6 << 24
    assert set_mode_params(Autopilot.PX4, "HOLD") == (4.0, 3.0)
    assert mode_name(Autopilot.PX4, 4 << 16 | 3 << 24) == "AUTO.LOITER"
    assert mode_name(Autopilot.PX4, 6 << 16) == "OFFBOARD"
    assert is_mode(Autopilot.PX4, 4 << 16 | 6 << 24, "LAND")
    assert not is_mode(Autopilot.PX4, 4 << 16 | 3 << 24, "LAND")


def test_ardupilot_mode_numbers():
    assert custom_mode_for(Autopilot.ARDUPILOT, "OFFBOARD") == 4
    assert custom_mode_for(Autopilot.ARDUPILOT, "GUIDED") == 4
    assert custom_mode_for(Autopilot.ARDUPILOT, "LAND") == 9
    assert custom_mode_for(Autopilot.ARDUPILOT, "HOLD") == 17
    assert custom_mode_for(Autopilot.ARDUPILOT, "LOITER") == 5
    assert set_mode_params(Autopilot.ARDUPILOT, "LAND") == (9.0, 0.0)
    assert mode_name(Autopilot.ARDUPILOT, 17) == "BRAKE"
    assert Autopilot.from_heartbeat(3) is Autopilot.ARDUPILOT
    assert Autopilot.from_heartbeat(12) is Autopilot.PX4
    assert Autopilot.from_heartbeat(0) is Autopilot.GENERIC


def test_velocity_yaw_type_mask():
    assert TYPE_MASK_VELOCITY_YAW == 0x09C7
    assert VelocitySetpoint(1.0, 2.0, 0.0, 0.5).type_mask() == 0x09C7
    assert VelocitySetpoint(1.0, 2.0, math.nan, 0.5, down=-10.0).type_mask() == 0x09E3


def _packed_obstacle_distance(distances, **kw) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mavlink.MAVLink_obstacle_distance_message(
        kw.get("time_usec", 123),
        0,
        distances,
        kw.get("increment", 5),
        kw.get("min_distance", 20),
        kw.get("max_distance", 3000),
        kw.get("increment_f", 0.0),
        kw.get("angle_offset", 0.0),
        kw.get("frame", MAV_FRAME_BODY_FRD),
    )
    return msg.pack(mav)


def test_obstacle_distance_units_and_sentinels():
    d = [3001] * 72
    d[0] = 250  # 2.5 m dead ahead
    d[18] = 0xFFFF  # unknown beam
    d[36] = 1000
    rx = mavlink.MAVLink(None)
    (msg,) = rx.parse_buffer(_packed_obstacle_distance(d))
    dec = TelemetryDecoder(1)
    assert dec.handle(msg)
    t = dec.telemetry
    assert len(t.lidar_ranges_m) == 72
    assert t.lidar_ranges_m[0] == pytest.approx(2.5)
    assert math.isnan(t.lidar_ranges_m[18])
    assert t.lidar_ranges_m[36] == pytest.approx(10.0)
    assert math.isinf(t.lidar_ranges_m[1])
    assert t.lidar_max_m == pytest.approx(30.0) and t.lidar_min_m == pytest.approx(0.2)
    assert t.lidar_angles_rad[18] == pytest.approx(math.radians(90.0))
    assert t.lidar_min_range_m() == pytest.approx(2.5)
    t.attitude = (0.0, 0.0, math.radians(90.0))
    assert t.lidar_bearings_ned()[0] == pytest.approx(math.radians(90.0))


def test_obstacle_distance_increment_f_offset_and_trailing_unknown():
    d = [500] * 36 + [0xFFFF] * 36
    ranges, angles = decode_obstacle_distance(d, 10, 10.0, -180.0, 3000)
    assert len(ranges) == 36
    assert angles[0] == pytest.approx(-math.pi)
    assert angles[1] == pytest.approx(math.radians(-170.0))
    ranges, angles = decode_obstacle_distance([100, 200, 300], 5, 2.5, 0.0, 3000)
    assert angles[2] == pytest.approx(math.radians(5.0))
    assert ranges == pytest.approx((1.0, 2.0, 3.0))


def test_the_decoder_folds_obstacle_distance_in_as_decode_obstacle_distance_does():
    d = [500, 3001, 0xFFFF, 250] + [0xFFFF] * 68
    msg = mavlink.MAVLink_obstacle_distance_message(
        7, mavlink.MAV_DISTANCE_SENSOR_LASER, d, 5, 20, 3000, 2.5, -90.0, mavlink.MAV_FRAME_BODY_FRD
    )
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=1, srcComponent=1)
    dec = TelemetryDecoder(1)
    assert dec.handle(msg)
    ranges, angles = decode_obstacle_distance(d, 5, 2.5, -90.0, 3000)
    assert dec.telemetry.lidar_angles_rad == angles
    got = dec.telemetry.lidar_ranges_m
    assert len(got) == len(ranges) == 4 and math.isnan(got[2]) and math.isnan(ranges[2])
    assert got[:2] + got[3:] == ranges[:2] + ranges[3:] == (5.0, math.inf, 2.5)


def test_telemetry_decoding_units():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = b"".join(
        m.pack(mav)
        for m in (
            mavlink.MAVLink_local_position_ned_message(1500, 1.0, 2.0, -10.0, 3.0, -4.0, 0.5),
            mavlink.MAVLink_attitude_message(1600, 0.1, -0.2, 1.0, 0.0, 0.0, 0.3),
            mavlink.MAVLink_global_position_int_message(
                1600, 496116000, 61319000, 310000, 10000, 0, 0, 0, 0
            ),
            mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 15800, 1250, 87, 0, 0, 0, 0, 0, 0),
            mavlink.MAVLink_extended_sys_state_message(0, 2),
            mavlink.MAVLink_heartbeat_message(2, 12, 129, 6 << 16, 4, 3),
        )
    )
    dec = TelemetryDecoder(1)
    for m in mavlink.MAVLink(None).parse_buffer(buf):
        dec.handle(m)
    t = dec.telemetry
    assert t.position_ned == (1.0, 2.0, -10.0)
    assert t.altitude_m == 10.0
    assert t.time_boot_ms == 1600 and t.time_s == pytest.approx(1.6)
    assert t.yaw == pytest.approx(1.0)
    assert t.lat_deg == pytest.approx(49.6116) and t.alt_amsl_m == pytest.approx(310.0)
    assert t.home_alt_amsl_m == pytest.approx(300.0)
    assert t.battery_remaining == pytest.approx(0.87)
    assert t.battery_voltage_v == pytest.approx(15.8)
    assert t.in_air and t.armed and t.mode == "OFFBOARD"


def test_messages_from_other_systems_are_ignored():
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    buf = mavlink.MAVLink_local_position_ned_message(1, 5.0, 5.0, 5.0, 0, 0, 0).pack(mav)
    dec = TelemetryDecoder(1)
    (msg,) = mavlink.MAVLink(None).parse_buffer(buf)
    assert not dec.handle(msg)
    assert math.isnan(dec.telemetry.position_ned[0])


def test_discovery_and_flavour_on_fake_px4_and_ardupilot():
    client, fake = _fake_client(autopilot=12)
    assert client.autopilot is Autopilot.PX4 and client.target_system == 1
    client.close()
    client, fake = _fake_client(autopilot=3)
    assert client.autopilot is Autopilot.ARDUPILOT
    client.set_mode("HOLD")
    (cmd,) = [m for m in fake.received if m.get_type() == "COMMAND_LONG"]
    assert cmd.command == MAV_CMD_DO_SET_MODE and cmd.param2 == 17.0
    client.close()


def test_gcs_heartbeat_is_sent():
    client, fake = _fake_client()
    hb = [m for m in fake.received if m.get_type() == "HEARTBEAT"]
    assert hb and hb[0].type == 6 and hb[0].autopilot == 8
    client.close()


def test_command_denied_raises_with_names():
    client, _ = _fake_client(results={MAV_CMD_COMPONENT_ARM_DISARM: 2})
    with pytest.raises(CommandRejected) as err:
        client.arm()
    text = str(err.value)
    assert "MAV_CMD_COMPONENT_ARM_DISARM" in text and "MAV_RESULT_DENIED" in text
    assert "Arming denied" in text
    client.close()


@pytest.mark.parametrize("result,name", [(3, "MAV_RESULT_UNSUPPORTED"), (4, "MAV_RESULT_FAILED")])
def test_command_unsupported_and_failed(result, name):
    client, _ = _fake_client(results={MAV_CMD_NAV_TAKEOFF: result})
    with pytest.raises(CommandRejected, match=f"MAV_CMD_NAV_TAKEOFF rejected: {name}"):
        client.command_long(MAV_CMD_NAV_TAKEOFF)
    client.close()


def test_command_retries_after_lost_ack():
    client, fake = _fake_client()
    fake.drop_first.add(MAV_CMD_COMPONENT_ARM_DISARM)
    client.arm()
    sent = [m for m in fake.received if m.get_type() == "COMMAND_LONG"]
    assert [m.confirmation for m in sent] == [0, 1]
    client.close()


def test_command_timeout_names_command():
    client, fake = _fake_client()
    fake.results[MAV_CMD_NAV_TAKEOFF] = 0
    fake.drop_first.add(MAV_CMD_NAV_TAKEOFF)
    client.command_retries = 0
    with pytest.raises(CommandTimeout, match="MAV_CMD_NAV_TAKEOFF"):
        client.command_long(MAV_CMD_NAV_TAKEOFF)
    client.close()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_heartbeat_timeout_error_is_clear():
    spec = f"udpin:127.0.0.1:{_free_port()}"
    with MavlinkClient(spec) as client:
        with pytest.raises(HeartbeatTimeout) as err:
            client.connect(timeout_s=0.3)
    assert spec in str(err.value) and "0.3 s" in str(err.value)
    assert isinstance(err.value, TimeoutError)


# -- loopback flights against the simulator in a separate process --------------------------
