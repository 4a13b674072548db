"""The vehicle's camera as a MAVLink camera component with a video link of its own.

As MAVLink's camera protocol has it, the camera is its own component
(MAV_COMP_ID_CAMERA, 100) with a HEARTBEAT of type MAV_TYPE_CAMERA at 1 Hz. It answers
MAV_CMD_REQUEST_MESSAGE for CAMERA_INFORMATION (resolution, focal length and sensor
size, so the intrinsics follow; HAS_VIDEO_STREAM) and VIDEO_STREAM_INFORMATION (frame
rate, resolution, field of view, THERMAL flag, and the stream's URI). Frames do not
travel on MAVLink: they leave at the camera's rate as JPEG datagrams
(``sar_common.video_wire``) or RTP/JPEG (``video_framing``) on a video sink, UDP to the
ground or, in one process, a queue the in-memory link hands over. The mission's
``[camera]`` decides whether there is a camera at all; a mission without one sends
nothing here.
"""

from __future__ import annotations

import math
import socket
import threading
from collections import deque
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from sar_common.video_wire import DEFAULT_DATAGRAM

from ..sim import Simulator
from .command_reply import Command, Reply
from .video_framing import RtpJpegFraming, SarvFraming

CAMERA_COMPONENT = mavlink.MAV_COMP_ID_CAMERA
SENSOR_WIDTH_MM = 7.68  # a nominal sensor (640 x 12 um, a common thermal core); with the
# resolution and field of view it gives the focal length CAMERA_INFORMATION carries
STREAM_ID = 1


class VideoSink(Protocol):
    """Where the camera's datagrams go; ``uri`` is what VIDEO_STREAM_INFORMATION says,
    ``framing`` how a frame becomes datagrams (``video_framing``)."""

    uri: str
    framing: SarvFraming | RtpJpegFraming

    def send(self, datagrams: list[bytes]) -> None: ...

    def close(self) -> None: ...


class UdpVideoSink:
    """Datagrams to ``host:port``; the receiver binds that port (``udp-jpeg://0.0.0.0:PORT``,
    or ``udp://0.0.0.0:PORT`` for RTP)."""

    def __init__(
        self, host: str, port: int, framing: SarvFraming | RtpJpegFraming | None = None
    ) -> None:
        if not 1 <= port <= 65535:
            raise ValueError(f"video port {port} outside 1..65535")
        self.address = (host, port)
        self.framing = framing or SarvFraming()
        self.uri = f"{self.framing.scheme}://0.0.0.0:{port}"
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.errors = 0

    def send(self, datagrams: list[bytes]) -> None:
        for d in datagrams:
            try:
                self._sock.sendto(d, self.address)
            except OSError:
                self.errors += 1

    def close(self) -> None:
        self._sock.close()


class MemoryVideoSink:
    """Datagrams kept in memory for a reader in the same process (``mem://uav-sar-sim/1``);
    the oldest are dropped past ``limit``, as a socket buffer would."""

    uri = f"mem://uav-sar-sim/{STREAM_ID}"

    def __init__(
        self, limit: int = 4096, framing: SarvFraming | RtpJpegFraming | None = None
    ) -> None:
        self.framing = framing or SarvFraming()
        self._queue: deque[bytes] = deque(maxlen=limit)
        self._lock = threading.Lock()

    def send(self, datagrams: list[bytes]) -> None:
        with self._lock:
            self._queue.extend(datagrams)

    def read(self) -> list[bytes]:
        """Every datagram sent since the last read."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def close(self) -> None:
        with self._lock:
            self._queue.clear()


def _name(text: str, size: int) -> list[int]:
    raw = text.encode("ascii")[:size]
    return list(raw + bytes(size - len(raw)))


class CameraComponent:
    """Announces the simulator's camera and streams its frames (one per ``1/rate_hz`` s)."""

    def __init__(
        self,
        sim: Simulator,
        send: Callable[[mavlink.MAVLink_message, int], None],
        sink: VideoSink,
        max_datagram_bytes: int,
    ) -> None:
        """``send(msg, component)`` queues a message on the vehicle's links."""
        self.sim = sim
        self.send = send
        self.max_datagram_bytes = max_datagram_bytes
        self.sink = sink
        self.component = CAMERA_COMPONENT
        self.frames = 0
        self._heartbeat = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_CAMERA,
            mavlink.MAV_AUTOPILOT_INVALID,
            0,
            0,
            mavlink.MAV_STATE_ACTIVE,
            3,
        )
        self._next_frame_s = 0.0
        self._next_beat_s = 0.0

    @property
    def active(self) -> bool:
        """The running mission has a camera."""
        return self.sim.camera is not None

    def restart(self) -> None:
        """A new episode: the first frame and heartbeat are due now."""
        self._next_frame_s = 0.0
        self._next_beat_s = 0.0

    def step(self) -> None:
        """After one control period: the heartbeat and a frame when due."""
        sim = self.sim
        cam = sim.camera
        if cam is None:
            return
        now = sim.time_s
        if now + 1e-9 >= self._next_beat_s:
            self._next_beat_s = now + 1.0
            self.send(self._heartbeat, self.component)
        if now + 1e-9 < self._next_frame_s:
            return
        self._next_frame_s += 1.0 / cam.cfg.rate_hz
        if self._next_frame_s <= now:
            self._next_frame_s = now + 1.0 / cam.cfg.rate_hz
        max_datagram = self.max_datagram_bytes or DEFAULT_DATAGRAM
        self.sink.send(
            self.sink.framing.pack(cam, sim.render_camera(), self.frames, now, max_datagram)
        )
        self.frames += 1

    # -- commands ------------------------------------------------------------------------
    def handle(self, cmd: Command) -> Reply:
        """Commands addressed to the camera component."""
        if not self.active:
            return Reply(mavlink.MAV_RESULT_UNSUPPORTED, "this mission has no camera")
        if cmd.command != mavlink.MAV_CMD_REQUEST_MESSAGE:
            return Reply(mavlink.MAV_RESULT_UNSUPPORTED, "the camera only answers REQUEST_MESSAGE")
        wanted = int(cmd.p1) if math.isfinite(cmd.p1) else -1
        if wanted == mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            return Reply(mavlink.MAV_RESULT_ACCEPTED, after=self.send_camera_information)
        if wanted == mavlink.MAVLINK_MSG_ID_VIDEO_STREAM_INFORMATION:
            if math.isfinite(cmd.p2) and int(cmd.p2) not in (0, STREAM_ID):
                return Reply(mavlink.MAV_RESULT_DENIED, f"no video stream {cmd.p2:g}")
            return Reply(mavlink.MAV_RESULT_ACCEPTED, after=self.send_video_stream_information)
        return Reply(mavlink.MAV_RESULT_DENIED, f"the camera has no message {cmd.p1:g}")

    def send_camera_information(self) -> None:
        cfg = self.sim.camera.cfg
        sensor_h = SENSOR_WIDTH_MM
        focal = cfg.fx * sensor_h / cfg.width
        msg = mavlink.MAVLink_camera_information_message(
            round(self.sim.time_s * 1000.0),
            _name("uav-sar-sim", 32),
            _name(f"{cfg.mode} {cfg.width}x{cfg.height}", 32),
            0,
            focal,
            sensor_h,
            sensor_h * cfg.height / cfg.width,
            cfg.width,
            cfg.height,
            0,
            mavlink.CAMERA_CAP_FLAGS_HAS_VIDEO_STREAM,
            0,
            b"",
        )
        self.send(msg, self.component)

    def send_video_stream_information(self) -> None:
        cfg = self.sim.camera.cfg
        flags = mavlink.VIDEO_STREAM_STATUS_FLAGS_RUNNING
        if cfg.mode == "thermal":
            flags |= mavlink.VIDEO_STREAM_STATUS_FLAGS_THERMAL
        msg = mavlink.MAVLink_video_stream_information_message(
            STREAM_ID,
            1,
            mavlink.VIDEO_STREAM_TYPE_RTPUDP,
            flags,
            cfg.rate_hz,
            cfg.width,
            cfg.height,
            0,
            0,
            round(cfg.hfov_deg),
            f"{cfg.mode} camera".encode(),
            self.sink.uri.encode(),
            mavlink.VIDEO_STREAM_ENCODING_UNKNOWN,
        )
        self.send(msg, self.component)
