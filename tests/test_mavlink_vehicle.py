"""The simulator as a MAVLink vehicle.

Protocol units run the vehicle in this process over the in-memory link (the
same bytes as UDP); the flights run it as a separate process
(``python -m uav_sar_sim``) on loopback UDP, driven by a small pymavlink
client. The ground station and the process fixture defined here (``Gcs``,
``vehicle_process``) also serve test_mavlink_bad_input.py and test_mavsdk.py.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from conftest import stop_process
from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.frames import enu_to_ned, euler_enu_to_ned, ned_to_enu
from uav_sar_sim.mavlink import memory_link_pair, start_in_process
from uav_sar_sim.mavlink.codec import FrameDecoder
from uav_sar_sim.mavlink.config import load_vehicle_config
from uav_sar_sim.mavlink.flavour import ARDUPILOT, PX4, px4_custom_mode
from uav_sar_sim.mavlink.geo import GeoOrigin
from uav_sar_sim.mavlink.setpoints import SetpointError, SetpointLimits, decode_local_ned

ROOT = Path(__file__).resolve().parents[1]

HOLD = px4_custom_mode(4, 3)
TAKEOFF = px4_custom_mode(4, 2)
LAND = px4_custom_mode(4, 6)
OFFBOARD = px4_custom_mode(6)
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
WORLD = 25
SURVIVOR = 26
RESET, PAUSE, STEP, STATUS = (
    mavlink.MAV_CMD_USER_1,
    mavlink.MAV_CMD_USER_2,
    mavlink.MAV_CMD_USER_3,
    mavlink.MAV_CMD_USER_4,
)
MASK_VELOCITY_YAW = 0x09C7
MASK_POSITION_YAW = 0x09F8
MASK_VELOCITY_ALT_YAW = 0x09E3  # vx, vy, z and yaw
NAN = math.nan


# -- a small ground station ------------------------------------------------------------


class UdpTransport:
    """A UDP socket on a free loopback port; answers whoever sent last (like udpin)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None

    def write(self, data: bytes) -> None:
        assert self.peer is not None, "no datagram from the vehicle yet"
        self.sock.sendto(data, self.peer)

    def read(self, timeout: float) -> bytes:
        ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        if not ready:
            return b""
        data, addr = self.sock.recvfrom(65535)
        self.peer = addr
        return data

    def close(self) -> None:
        self.sock.close()


class MemoryTransport:
    """The client end of an in-memory link (lockstep answers are there when write returns)."""

    def __init__(self, endpoint) -> None:
        self.ep = endpoint

    def write(self, data: bytes) -> None:
        self.ep.write(data)

    def read(self, timeout: float) -> bytes:
        data = self.ep.read()
        if data or timeout <= 0:
            return data
        deadline = time.monotonic() + timeout
        while not data and time.monotonic() < deadline:
            time.sleep(0.001)
            data = self.ep.read()
        return data

    def close(self) -> None:
        return None


class Gcs:
    """A pymavlink ground station: sends as system 255 / component 190, remembers what it got."""

    def __init__(self, transport, target_system: int = 1) -> None:
        self.t = transport
        self.target = target_system
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.latest: dict[tuple[int, str], object] = {}
        self.texts: list[tuple[int, int, str]] = []
        self.named: list[tuple[int, str, int]] = []
        self.count: dict[str, int] = {}
        self.queue: collections.deque = collections.deque()

    # sending
    def pack(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        return buf

    def send(self, msg) -> None:
        self.t.write(self.pack(msg))

    def heartbeat(self) -> None:
        self.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3
            )
        )

    # receiving
    def _fill(self, timeout: float) -> None:
        data = self.t.read(timeout)
        while data:
            for msg in self.rx.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                self._note(msg)
                self.queue.append(msg)
            data = self.t.read(0.0)

    def poll(self, timeout: float = 0.0) -> list:
        """Every message not yet taken by a wait, plus what arrives within ``timeout``."""
        self._fill(timeout)
        out = list(self.queue)
        self.queue.clear()
        return out

    def _note(self, msg) -> None:
        comp = msg._header.srcComponent
        name = msg.get_type()
        self.latest[(comp, name)] = msg
        self.count[name] = self.count.get(name, 0) + 1
        if name == "STATUSTEXT":
            self.texts.append((comp, msg.severity, msg.text))
        elif name == "NAMED_VALUE_INT":
            self.named.append((comp, msg.name, msg.value))

    def get(self, name: str, comp: int = 1):
        return self.latest.get((comp, name))

    def wait(self, pred, timeout: float = 5.0, what: str = "message"):
        """The first message (in arrival order) for which ``pred`` holds, dropping earlier ones."""
        deadline = time.monotonic() + timeout
        while True:
            while self.queue:
                msg = self.queue.popleft()
                if pred(msg):
                    return msg
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {what} within {timeout} s")
            self._fill(min(left, 0.05))

    def wait_type(self, name: str, comp: int = 1, timeout: float = 5.0):
        return self.wait(
            lambda m: m.get_type() == name and m._header.srcComponent == comp, timeout, name
        )

    def quiet(self, seconds: float) -> list:
        """Everything that arrives within ``seconds``."""
        out = []
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            out += self.poll(min(left, 0.05))
        return out

    def connect(self, timeout: float = 20.0):
        """Wait for the autopilot's HEARTBEAT (answering with ours so lockstep replies)."""
        return self.wait_type("HEARTBEAT", 1, timeout)

    # commands
    def command(
        self,
        command: int,
        *params: float,
        comp: int = 1,
        system: int | None = None,
        timeout: float = 3.0,
    ):
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        target = self.target if system is None else system
        self.send(mavlink.MAVLink_command_long_message(target, comp, command, 0, *p))
        return self.wait(
            lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
            timeout,
            f"COMMAND_ACK for {command}",
        )

    def command_int(
        self,
        command: int,
        frame: int,
        *params: float,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        timeout: float = 3.0,
    ):
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        self.send(
            mavlink.MAVLink_command_int_message(self.target, 1, frame, command, 0, 0, *p, x, y, z)
        )
        return self.wait(
            lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, timeout, "ack"
        )

    def set_mode(self, main: int, sub: int = 0):
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def setpoint_msg(
        self,
        mask: int,
        x=0.0,
        y=0.0,
        z=0.0,
        vx=0.0,
        vy=0.0,
        vz=0.0,
        yaw=0.0,
        yaw_rate=0.0,
        frame: int = mavlink.MAV_FRAME_LOCAL_NED,
        system=None,
    ):
        target = self.target if system is None else system
        return mavlink.MAVLink_set_position_target_local_ned_message(
            0, target, 1, frame, mask, x, y, z, vx, vy, vz, 0.0, 0.0, 0.0, yaw, yaw_rate
        )

    def frame(self, timeout: float = 5.0):
        """The next lockstep frame's closing LOCAL_POSITION_NED."""
        return self.wait_type("LOCAL_POSITION_NED", 1, timeout)

    def step_setpoint(self, msg, timeout: float = 5.0):
        self.send(msg)
        return self.frame(timeout)

    def step(self, n: int = 1, timeout: float = 10.0):
        """World-control STEP n, returning the frame that follows the ACK."""
        ack = self.command(STEP, n, comp=WORLD, timeout=timeout)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        return self.frame(timeout)

    def step_until(self, pred, max_steps: int, chunk: int = 10):
        for _ in range(0, max_steps, chunk):
            self.step(chunk)
            if pred(self):
                return
        raise AssertionError("condition not reached")

    def reset(self, seed: int = 1, airborne: bool = False, offboard: bool = False):
        ack = self.command(RESET, seed, float(airborne), float(offboard), comp=WORLD)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
        self.frame()
        return ack

    @property
    def heartbeat_msg(self):
        return self.get("HEARTBEAT")

    def armed(self) -> bool:
        return bool(self.get("HEARTBEAT").base_mode & ARMED)

    def mode(self) -> int:
        return self.get("HEARTBEAT").custom_mode

    def landed_state(self) -> int:
        return self.get("EXTENDED_SYS_STATE").landed_state


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@contextlib.contextmanager
def vehicle_process(*args: str, log_level: str = "WARNING"):
    """``python -m uav_sar_sim`` sending to a fresh client port; yields (Gcs, Popen)."""
    transport = UdpTransport()
    log = tempfile.TemporaryFile(mode="w+")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [
        sys.executable,
        "-m",
        "uav_sar_sim",
        "--mavlink",
        f"udpout:127.0.0.1:{transport.port}",
        "--local-port",
        "0",
        "--log-level",
        log_level,
        *args,
    ]
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    gcs = Gcs(transport)
    try:
        gcs.proc_log = log
        yield gcs, proc
    finally:
        stop_process(proc)
        transport.close()
        log.close()


def process_output(gcs) -> str:
    gcs.proc_log.seek(0)
    return gcs.proc_log.read()


def memory_vehicle(seed: int = 3, airborne: bool = False, autopilot: str = "px4", **kw):
    vehicle, endpoint = start_in_process(
        "train", seed=seed, lockstep=True, autopilot=autopilot, airborne=airborne, **kw
    )
    gcs = Gcs(MemoryTransport(endpoint))
    gcs.poll()
    return vehicle, gcs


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
    dec = FrameDecoder()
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
    rate = 0x05C7  # velocity + yaw rate
    sp, _ = decode_local_ned(gcs.setpoint_msg(rate, yaw_rate=10.0), pos, yaw, _limits())
    assert math.isnan(sp.yaw) and sp.yaw_rate == pytest.approx(-math.radians(200))
    for bad in (
        gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=NAN),
        gcs.setpoint_msg(MASK_VELOCITY_YAW, vy=math.inf),
        gcs.setpoint_msg(MASK_POSITION_YAW, x=1e12),
        gcs.setpoint_msg(MASK_VELOCITY_YAW, frame=mavlink.MAV_FRAME_GLOBAL),
        gcs.setpoint_msg(MASK_VELOCITY_YAW, frame=mavlink.MAV_FRAME_BODY_FRD),
        gcs.setpoint_msg(0x0C07),  # acceleration not ignored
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
    assert cfg.params["px4"]["COM_OF_LOSS_T"] == 1.0
    assert cfg.params["ardupilot"]["GUID_TIMEOUT"] == 3.0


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
    assert (lp.x, lp.y, lp.z) == pytest.approx(enu_to_ned(*st.position), abs=1e-4)
    assert (lp.vx, lp.vy, lp.vz) == pytest.approx(enu_to_ned(*st.velocity), abs=1e-4)
    att = gcs.get("ATTITUDE")
    assert (att.roll, att.pitch, att.yaw) == pytest.approx(euler_enu_to_ned(*st.euler), abs=1e-5)
    assert att.time_boot_ms == lp.time_boot_ms == round(st.time_s * 1000)
    home = gcs.get("HOME_POSITION")
    mission = vehicle.sim.mission
    geo = GeoOrigin(mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m)
    gp = gcs.get("GLOBAL_POSITION_INT")
    n, e, _ = geo.to_local(gp.lat * 1e-7, gp.lon * 1e-7, 0.0)
    assert (n, e) == pytest.approx((lp.x, lp.y), abs=0.02)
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
    assert names["COM_OF_LOSS_T"] == 1.0 and names["MIS_TAKEOFF_ALT"] == 10.0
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
    assert unchanged.param_id == "MAV_SYS_ID" and unchanged.param_value == 1.0
    gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, b"", 0))
    assert gcs.wait_type("PARAM_VALUE").param_index == 0
    gcs.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    assert gcs.wait_type("MISSION_COUNT").count == 0
    gcs.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    assert gcs.wait_type("MISSION_ACK").type == mavlink.MAV_MISSION_DENIED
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
        time.sleep(1.0)
        gcs.poll()
        last = gcs.get("LOCAL_POSITION_NED")
        assert 600 <= last.time_boot_ms - first.time_boot_ms <= 1600
    finally:
        vehicle.close()


# -- flights over UDP, the vehicle in its own process ---------------------------------------


@pytest.mark.timeout(120)
def test_lockstep_flight_over_udp():
    with vehicle_process("--lockstep", "--mission", "train", "--seed", "7") as (gcs, proc):
        gcs.t.read(20.0)  # the first datagram tells the client where the vehicle is
        gcs.heartbeat()
        hb = gcs.connect()
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert hb.custom_mode == HOLD and not hb.base_mode & ARMED
        for msg_id in (
            mavlink.MAVLINK_MSG_ID_SYS_STATUS,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION,
        ):
            assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id).result == 0
        home = gcs.wait_type("HOME_POSITION")
        assert gcs.landed_state() == mavlink.MAV_LANDED_STATE_ON_GROUND

        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert gcs.armed()  # a HEARTBEAT follows every change of arming or mode
        refused = gcs.set_mode(6)
        assert refused.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED

        amsl = home.altitude * 1e-3 + 10.0
        ack = gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, NAN, 0, 0, NAN, NAN, NAN, amsl)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert gcs.mode() == TAKEOFF
        gcs.step_until(lambda g: g.mode() == HOLD, 400)
        assert gcs.get("LOCAL_POSITION_NED").z == pytest.approx(-10.0, abs=0.6)
        gcs.step(1)
        assert gcs.landed_state() == mavlink.MAV_LANDED_STATE_IN_AIR
        assert gcs.set_mode(6).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # still none

        lp = gcs.get("LOCAL_POSITION_NED")
        target = (lp.x + 20.0, lp.y + 10.0, -10.0)
        sp = gcs.setpoint_msg(MASK_POSITION_YAW, *target, yaw=0.3)
        gcs.step_setpoint(sp)
        assert gcs.set_mode(6).result == mavlink.MAV_RESULT_ACCEPTED
        for _ in range(400):
            lp = gcs.step_setpoint(sp)
            if math.dist((lp.x, lp.y, lp.z), target) < 0.5 and math.hypot(lp.vx, lp.vy) < 0.2:
                break
        assert math.dist((lp.x, lp.y, lp.z), target) < 0.5
        assert gcs.mode() == OFFBOARD
        assert gcs.get("ATTITUDE").yaw == pytest.approx(0.3, abs=0.05)

        vel = gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=3.0, yaw=0.0)
        for _ in range(40):
            lp = gcs.step_setpoint(vel)
        assert lp.vx == pytest.approx(3.0, abs=0.3) and abs(lp.vz) < 0.3

        assert gcs.command(mavlink.MAV_CMD_NAV_LAND).result == 0
        gcs.step_until(lambda g: g.landed_state() == mavlink.MAV_LANDED_STATE_ON_GROUND, 600)
        gcs.step_until(lambda g: not g.armed(), 100)
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert "stopped" in process_output(gcs)


@pytest.mark.timeout(120)
def test_realtime_setpoint_loss_falls_back_to_hold():
    with vehicle_process("--realtime", "--airborne", "--seed", "3") as (gcs, proc):
        gcs.connect()
        start = gcs.wait_type("LOCAL_POSITION_NED")
        t0 = time.monotonic()
        assert gcs.mode() == HOLD and gcs.armed()
        sp = gcs.setpoint_msg(MASK_VELOCITY_ALT_YAW, z=-10.0, vx=1.0)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            gcs.send(sp)
            gcs.poll(0.05)
        assert gcs.set_mode(6).result == mavlink.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            gcs.send(sp)
            gcs.poll(0.05)
        assert gcs.mode() == OFFBOARD
        last_sent = time.monotonic()
        hb = gcs.wait(
            lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == HOLD, 5, "HOLD after loss"
        )
        delay = time.monotonic() - last_sent
        assert 0.8 <= delay <= 2.0, delay
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL
        assert any("offboard setpoints lost" in t for _, _, t in gcs.texts)
        now = gcs.wait_type("LOCAL_POSITION_NED")
        wall = time.monotonic() - t0
        sim = (now.time_boot_ms - start.time_boot_ms) / 1000.0
        assert 0.7 * wall <= sim <= 1.2 * wall + 0.2


@pytest.mark.timeout(120)
def test_ardupilot_flavour_over_udp():
    with vehicle_process("--lockstep", "--autopilot", "ardupilot", "--seed", "2") as (gcs, proc):
        gcs.t.read(20.0)
        gcs.heartbeat()
        hb = gcs.connect()
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
        arm = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert arm.result == mavlink.MAV_RESULT_FAILED  # STABILIZE wants sticks
        assert gcs.set_mode(4).result == mavlink.MAV_RESULT_ACCEPTED  # GUIDED needs no setpoints
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0).result == 0
        gcs.step_until(lambda g: g.get("LOCAL_POSITION_NED").z < -4.6, 300)
        assert gcs.mode() == 4
        lp = gcs.step_setpoint(gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=2.0))
        for _ in range(20):
            lp = gcs.step_setpoint(gcs.setpoint_msg(MASK_VELOCITY_YAW, vx=2.0))
        assert lp.vx == pytest.approx(2.0, abs=0.3)
        lp = gcs.step(60)  # GUID_TIMEOUT 3 s without setpoints: stop, stay in GUIDED
        assert math.hypot(lp.vx, lp.vy) < 0.3 and gcs.mode() == 4
        gcs.send(mavlink.MAVLink_set_mode_message(1, 1, 17))
        ack = gcs.wait_type("COMMAND_ACK")
        assert ack.command == mavlink.MAVLINK_MSG_ID_SET_MODE and ack.result == 0
        gcs.step(1)
        assert gcs.mode() == 17


@pytest.mark.timeout(180)
def test_udp_lockstep_answers_each_setpoint_with_one_frame():
    """A lean client's loop (send, read until the frame closes) advances exactly one period
    per setpoint; its speed is measured by tools/bench_mavlink.py, not here."""
    n = 300
    with vehicle_process("--lockstep", "--airborne", "--seed", "9") as (gcs, proc):
        gcs.t.read(20.0)
        gcs.heartbeat()
        gcs.connect()
        sp = gcs.setpoint_msg(MASK_VELOCITY_ALT_YAW, z=-10.0, vx=2.0, vy=4.0)
        gcs.step_setpoint(sp)
        gcs.set_mode(6)
        gcs.poll()
        packet = gcs.pack(sp)
        sock, peer, rx = gcs.t.sock, gcs.t.peer, gcs.rx
        marker = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
        stamps = []
        for _ in range(n):
            sock.sendto(packet, peer)
            done = False
            while not done:
                select.select([sock], [], [], 2.0)
                for msg in rx.parse_buffer(sock.recv(65535)) or []:
                    if msg._header.msgId == marker:
                        stamps.append(msg.time_boot_ms)
                        done = True
    steps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert len(stamps) == n and set(steps) == {100}


@pytest.mark.timeout(60)
def test_cli_stops_cleanly_on_sigint():
    with vehicle_process("--realtime", log_level="INFO") as (gcs, proc):
        gcs.connect()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
        out = process_output(gcs)
        assert "real time" in out and "sending to udp 127.0.0.1" in out and "stopped" in out


def test_cli_rejects_a_bad_endpoint():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-m", "uav_sar_sim", "--mavlink", "tcp:1.2.3.4:5"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert out.returncode == 2 and "udpin" in out.stderr
