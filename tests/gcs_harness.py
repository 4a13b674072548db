"""A small pymavlink ground station and the ways the tests start a vehicle.

``Gcs`` speaks to a vehicle over UDP (``UdpTransport``) or an in-memory link
(``MemoryTransport``); ``vehicle_process`` runs ``python -m uav_sar_sim`` as a
separate process on loopback UDP and ``memory_vehicle`` one in this process in
lockstep. Every wait is for a message or a condition, with a timeout.
"""

from __future__ import annotations

import collections
import contextlib
import math
import select
import socket
import struct
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from conftest import stop_process
from pymavlink.dialects.v20 import common as mavlink

from agents.sim.sim_process import simulator_command, start_simulator
from uav_sar_sim.mavlink import start_in_process
from uav_sar_sim.mavlink.flavour import px4_custom_mode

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
        self.ep.wait(timeout)
        return self.ep.read()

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

    def wait_boot_ms(self, boot_ms: int, timeout: float = 5.0, name: str = "LOCAL_POSITION_NED"):
        """The first ``name`` stamped at or after ``boot_ms`` on the vehicle's clock."""
        return self.wait(
            lambda m: m.get_type() == name and m.time_boot_ms >= boot_ms,
            timeout,
            f"{name} at {boot_ms} ms",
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
def vehicle_process(*args: str, log_level: str = "WARNING", gcs: Sequence[str] = ()):
    """``python -m uav_sar_sim`` sending to a fresh client port (and to each ``gcs``
    endpoint on a link of its own); yields (Gcs, Popen)."""
    transport = UdpTransport()
    log = tempfile.TemporaryFile(mode="w+")
    command = simulator_command(transport.port, *args, log_level=log_level, gcs=gcs)
    proc = start_simulator(command, log, cwd=ROOT)
    client = Gcs(transport)
    try:
        client.proc_log = log
        yield client, proc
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


def crafted_v2(msgid: int, payload: bytes, crc_extra: int | None = None) -> bytes:
    """A MAVLink 2 packet built by hand (CRC with ``crc_extra``, or garbage when None)."""
    header = struct.pack(
        "<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 255, 190, msgid & 0xFFFF, msgid >> 16
    )
    if crc_extra is None:
        crc = 0x1234
    else:
        c = mavlink.x25crc(header[1:] + payload)
        c.accumulate(bytes([crc_extra]))
        crc = c.crc
    return header + payload + struct.pack("<H", crc)
