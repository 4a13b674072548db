"""How the camera's frames are put on the video link: this project's JPEG datagrams, or
RTP/JPEG (RFC 2435) that FFmpeg, GStreamer and OpenCV open from an SDP file.

A framing turns one rendered image into the datagrams a video sink sends, and says which
URI scheme VIDEO_STREAM_INFORMATION announces for it. RTP/JPEG carries three-component
JPEG only, so a thermal (grey) frame is encoded as colour with neutral chroma: the same
pixels after decoding, at the cost of the chroma planes (a quarter of the luma each).
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np

from sar_common.rtp_jpeg import MAX_DIMENSION, RtpJpegPacketiser, sdp, timestamp_90k
from sar_common.video_wire import pack_frame

from ..camera import Camera, CameraConfig

FRAMINGS = ("sarv", "rtp")
logger = logging.getLogger("uav_sar_sim.mavlink")


class SarvFraming:
    """One JPEG file in datagrams behind a 24-byte header (``sar_common.video_wire``)."""

    scheme = "udp-jpeg"

    def check(self, cfg: CameraConfig) -> None:
        """Any camera's frames fit."""

    def pack(
        self, camera: Camera, image: np.ndarray, frame: int, time_s: float, max_datagram: int
    ) -> list[bytes]:
        """The datagrams of one frame captured at ``time_s`` on the vehicle's clock."""
        return pack_frame(camera.encode(image), frame, round(time_s * 1e6), max_datagram)


class RtpJpegFraming:
    """RTP/JPEG packets, payload type 26, timestamps at 90 kHz from the capture time
    (``sar_common.rtp_jpeg``)."""

    scheme = "udp"

    def __init__(self, packetiser: RtpJpegPacketiser | None = None) -> None:
        self.packetiser = packetiser or RtpJpegPacketiser()
        self._refused: CameraConfig | None = None

    def check(self, cfg: CameraConfig) -> None:
        """ValueError unless RTP/JPEG can carry this camera's frames (sides in 8-pixel
        blocks, at most 2040), said before the first frame instead of at it."""
        for name, size in (("width", cfg.width), ("height", cfg.height)):
            if size % 8 or size > MAX_DIMENSION:
                raise ValueError(
                    f"[camera] {name} {size}: RTP/JPEG carries multiples of 8 up to "
                    f"{MAX_DIMENSION}; use --video sarv or another size"
                )

    def pack(
        self, camera: Camera, image: np.ndarray, frame: int, time_s: float, max_datagram: int
    ) -> list[bytes]:
        """The RTP packets of one frame captured at ``time_s`` on the vehicle's clock; none,
        said once in the log, for a camera RTP/JPEG cannot carry (a mission switched to
        through world control: ``uav-sar-sim`` checks the first mission's at start)."""
        try:
            self.check(camera.cfg)
        except ValueError as exc:
            if camera.cfg != self._refused:
                logger.error("video: %s; this camera's frames are not sent", exc)
                self._refused = camera.cfg
            return []
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        return self.packetiser.packetise(
            camera.encode(image), timestamp_90k(time_s), max_packet=max_datagram
        )


def framing_for(name: str) -> SarvFraming | RtpJpegFraming:
    """The framing called ``name`` (one of ``FRAMINGS``)."""
    if name == "sarv":
        return SarvFraming()
    if name == "rtp":
        return RtpJpegFraming()
    raise ValueError(f"video framing {name!r}: expected one of {', '.join(FRAMINGS)}")


def write_sdp(path: str | Path, port: int, address: str) -> Path:
    """The RTP stream's session description at ``path`` (``ffplay``/``cv2.VideoCapture``
    open it); errors name the file."""
    out = Path(path)
    try:
        out.write_text(sdp(port, address), encoding="ascii", newline="")
    except OSError as exc:
        raise OSError(f"cannot write the video SDP file {out}: {exc.strerror}") from None
    return out
