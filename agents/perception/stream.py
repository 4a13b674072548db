"""The camera's video link on the agent side, and its discovery through MAVLink.

``discover_camera`` asks the camera component (MAV_COMP_ID_CAMERA) for CAMERA_INFORMATION
and VIDEO_STREAM_INFORMATION with MAV_CMD_REQUEST_MESSAGE, as MAVLink's camera protocol
does; the stream's URI says where the frames come: ``udp-jpeg://HOST:PORT`` (JPEG frames
in datagrams, ``sar_common.video_wire``: bind that port), ``udp://HOST:PORT`` (RTP/JPEG,
RFC 2435, ``sar_common.rtp_jpeg``: bind that port; the capture time is the 90 kHz RTP
timestamp, which this project's vehicle takes from its own clock) or ``mem://...`` (the
in-memory MAVLink link of a simulator in this process hands the same datagrams over). The
reader decodes each complete frame with OpenCV.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from urllib.parse import urlsplit

import cv2
import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_errors import MavlinkError
from sar_common.rtp_jpeg import CLOCK_HZ, RtpJpegDepacketiser
from sar_common.video_wire import EncodedFrame, FrameAssembler

CAMERA_COMPONENT = mavlink.MAV_COMP_ID_CAMERA


@dataclass(frozen=True)
class CameraStream:
    """What the camera announced: its CAMERA_INFORMATION and VIDEO_STREAM_INFORMATION."""

    info: object
    stream: object

    @property
    def uri(self) -> str:
        return _text(self.stream.uri)

    @property
    def thermal(self) -> bool:
        return bool(self.stream.flags & mavlink.VIDEO_STREAM_STATUS_FLAGS_THERMAL)

    @property
    def rate_hz(self) -> float:
        return float(self.stream.framerate)


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded frame: its number, capture time (s, vehicle clock) and image."""

    number: int
    time_s: float
    image: np.ndarray


def _text(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def discover_camera(client, component: int = CAMERA_COMPONENT, timeout_s: float = 5.0):
    """Request the camera's two messages; a ``CameraStream``, or MavlinkError naming what
    did not come."""
    got: dict[int, object] = {}

    def keep(msg) -> None:
        if msg._header.srcComponent == component:
            got[msg._header.msgId] = msg

    wanted = (
        mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION,
        mavlink.MAVLINK_MSG_ID_VIDEO_STREAM_INFORMATION,
    )
    for mid in wanted:
        client.add_listener(mid, keep)
    for mid in wanted:
        try:
            client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, float(mid), component=component)
        except MavlinkError as exc:
            raise MavlinkError(
                f"no camera: component {component} did not answer REQUEST_MESSAGE "
                f"{mavlink.mavlink_map[mid].msgname} ({exc})"
            ) from None
    deadline = time.monotonic() + timeout_s
    while any(mid not in got for mid in wanted):
        if time.monotonic() >= deadline:
            missing = [mavlink.mavlink_map[m].msgname for m in wanted if m not in got]
            raise MavlinkError(f"the camera acknowledged but sent no {', '.join(missing)}")
        client.poll(0.05)
    return CameraStream(got[wanted[0]], got[wanted[1]])


class RtpFrames:
    """RTP/JPEG packets in, frames out, numbered as they complete; the capture time is the
    RTP timestamp unwrapped past its 32 bits."""

    def __init__(self) -> None:
        self._depacketiser = RtpJpegDepacketiser()
        self._count = 0
        self._last: int | None = None
        self._wraps = 0

    def feed(self, packet: bytes) -> EncodedFrame | None:
        """One packet; the frame it completes, if any."""
        got = self._depacketiser.feed(packet)
        if got is None:
            return None
        if self._last is not None and got.timestamp < self._last - (1 << 31):
            self._wraps += 1
        self._last = got.timestamp
        ticks = got.timestamp + (self._wraps << 32)
        self._count += 1
        return EncodedFrame(self._count - 1, ticks * 1_000_000 // CLOCK_HZ, got.jpeg)


class VideoReader:
    """Frames from a stream URI; ``link`` is the in-memory MAVLink link for ``mem://``.
    ``grey`` decodes RTP/JPEG frames (always colour on the wire) to one channel, as a
    thermal camera's frames are."""

    def __init__(self, uri: str, link=None, grey: bool = False) -> None:
        parts = urlsplit(uri)
        self.uri = uri
        self._assembler: FrameAssembler | RtpFrames = FrameAssembler()
        self._imread = cv2.IMREAD_UNCHANGED
        self._sock: socket.socket | None = None
        self._link = None
        self.decode_errors = 0
        if parts.scheme == "udp":
            self._assembler = RtpFrames()
            self._imread = cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR
        if parts.scheme in ("udp-jpeg", "udp"):
            if parts.port is None:
                raise ValueError(f"video stream {uri!r}: no port")
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            try:
                sock.bind((parts.hostname or "0.0.0.0", parts.port))
            except OSError as exc:
                sock.close()
                raise OSError(
                    f"video stream {uri!r}: cannot bind UDP {parts.port}: {exc}"
                ) from None
            sock.setblocking(False)
            self._sock = sock
        elif parts.scheme == "mem":
            if link is None or not hasattr(link, "read_video"):
                raise ValueError(
                    f"video stream {uri!r} is in memory: it needs the in-process MAVLink link"
                )
            self._link = link
        else:
            raise ValueError(
                f"video stream {uri!r}: this reader takes udp-jpeg://HOST:PORT, "
                "udp://HOST:PORT (RTP/JPEG) or mem:// URIs"
            )

    def _datagrams(self) -> list[bytes]:
        if self._link is not None:
            return self._link.read_video()
        out = []
        while True:
            try:
                out.append(self._sock.recv(65536))
            except (BlockingIOError, InterruptedError):
                return out

    def read(self) -> list[Frame]:
        """Every frame completed since the last call, oldest first."""
        frames = []
        for d in self._datagrams():
            enc = self._assembler.feed(d)
            if enc is None:
                continue
            img = cv2.imdecode(np.frombuffer(enc.jpeg, np.uint8), self._imread)
            if img is None:
                self.decode_errors += 1
                continue
            frames.append(Frame(enc.frame, enc.time_usec * 1e-6, img))
        return frames

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
