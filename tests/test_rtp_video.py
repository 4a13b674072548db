"""The vehicle's camera as RTP/JPEG: announced as an RTP/UDP stream, read by OpenCV's
FFmpeg from the SDP file, and by the agent's own reader."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from agents.demo import free_udp_port
from agents.link.mavlink_client import MavlinkClient, VelocitySetpoint
from agents.perception.stream import VideoReader, discover_camera
from sar_common.rtp_jpeg import CLOCK_HZ, RtpJpegDepacketiser
from uav_sar_sim.mavlink.camera_component import UdpVideoSink
from uav_sar_sim.mavlink.inprocess import InProcessLink, start_in_process
from uav_sar_sim.mavlink.video_framing import RtpJpegFraming, write_sdp
from uav_sar_sim.mission import load_mission
from uav_sar_sim.sim import Simulator

CAPTURE_OPTIONS = "protocol_whitelist;file,rtp,udp"


class KeepingSink(UdpVideoSink):
    """The vehicle's RTP sink on loopback that also keeps every frame it sent, reassembled."""

    def __init__(self, port: int) -> None:
        super().__init__("127.0.0.1", port, RtpJpegFraming())
        self._depacketiser = RtpJpegDepacketiser()
        self.sent: dict[int, bytes] = {}
        self.lock = threading.Lock()

    def send(self, datagrams: list[bytes]) -> None:
        for d in datagrams:
            frame = self._depacketiser.feed(d)
            if frame is not None:
                with self.lock:
                    self.sent[frame.timestamp] = frame.jpeg
        super().send(datagrams)


def _mission(tmp_path, rate_hz: float = 10.0, noise: float = 0.1):
    """s1 with a faster, noisier camera: a frame each control period, each frame its own."""
    text = load_mission("s1").path.read_text()
    start = text.index("[camera]")
    end = text.index("\n[", start + 1)
    camera = text[start:end]
    for key, value in (("rate_hz", rate_hz), ("noise_std", noise)):
        lines = [ln for ln in camera.splitlines() if not ln.startswith(key)]
        camera = "\n".join([*lines, f"{key} = {value}"])
    path = tmp_path / "s1_rtp.toml"
    path.write_text(text[:start] + camera + "\n" + text[end:])
    return path


def _vehicle(mission, sink: UdpVideoSink):
    vehicle, end = start_in_process(str(mission), seed=3, airborne=True, video=sink)
    client = MavlinkClient(InProcessLink(end, vehicle, None), lockstep=True)
    client.connect()
    return client


def test_the_stream_is_announced_as_rtp_udp_and_the_agent_reads_it(tmp_path):
    port = free_udp_port()
    client = _vehicle(_mission(tmp_path, rate_hz=2.0, noise=0.02), KeepingSink(port))
    try:
        cam = discover_camera(client)
        assert cam.stream.type == mavlink.VIDEO_STREAM_TYPE_RTPUDP
        assert cam.uri == f"udp://0.0.0.0:{port}" and cam.thermal
        reader = VideoReader(cam.uri, grey=cam.thermal)
        frames = []
        try:
            for _ in range(20):
                client.step(VelocitySetpoint(0.0, 0.0, 0.0, 0.0))
                time.sleep(0.002)
                frames += reader.read()
            deadline = time.monotonic() + 2.0
            while len(frames) < 5 and time.monotonic() < deadline:
                frames += reader.read()
        finally:
            reader.close()
    finally:
        client.close()
    # the capture times on the vehicle's clock, as the project's own framing carries them
    assert [round(f.time_s, 4) for f in frames] == [0.1, 0.5, 1.0, 1.5, 2.0]
    assert [f.number for f in frames] == [0, 1, 2, 3, 4]
    assert all(f.image.shape == (256, 320) and f.image.dtype == np.uint8 for f in frames)


def _read_with_ffmpeg(sdp_path, want: int, timeout_s: float) -> list[tuple[float, np.ndarray]]:
    cap = cv2.VideoCapture(str(sdp_path), cv2.CAP_FFMPEG)
    assert cap.isOpened(), "OpenCV's FFmpeg did not open the SDP file"
    out = []
    deadline = time.monotonic() + timeout_s
    try:
        while len(out) < want and time.monotonic() < deadline:
            ok, img = cap.read()
            if ok:
                out.append((cap.get(cv2.CAP_PROP_POS_MSEC), img))
    finally:
        cap.release()
    return out


def test_opencv_ffmpeg_reads_the_vehicles_rtp_stream_from_its_sdp(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENCV_FFMPEG_CAPTURE_OPTIONS", CAPTURE_OPTIONS)
    port = free_udp_port()
    sdp_path = write_sdp(tmp_path / "stream.sdp", port, "127.0.0.1")
    sink = KeepingSink(port)
    client = _vehicle(_mission(tmp_path), sink)
    stop = threading.Event()

    def fly() -> None:  # a frame each period, about 25 a second of wall time
        while not stop.is_set():
            client.step(VelocitySetpoint(1.0, 0.0, 0.0, 0.0))
            time.sleep(0.04)

    flying = threading.Thread(target=fly, daemon=True)
    flying.start()
    try:
        got = _read_with_ffmpeg(sdp_path, want=12, timeout_s=60.0)
    finally:
        stop.set()
        flying.join(10.0)
        client.close()
    assert len(got) == 12
    with sink.lock:
        sent = {
            ts: cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR)
            for ts, j in sink.sent.items()
        }
    stamps = sorted(sent)
    matched = []
    for pos_ms, img in got:
        assert img.shape == (256, 320, 3)
        diffs = [np.abs(img.astype(np.int16) - sent[ts]).mean() for ts in stamps]
        best = int(np.argmin(diffs))
        # FFmpeg's decoder against libjpeg's on the same file: 0.02-0.03 grey levels
        # measured; the camera's noise puts every other frame about 29 levels off
        assert diffs[best] < 1.0, diffs[best]
        assert sorted(diffs)[1] > 3 * diffs[best], sorted(diffs)[:2]
        matched.append((pos_ms, stamps[best]))
    # FFmpeg's presentation times follow the vehicle's 90 kHz capture times
    first_ms, first_ts = matched[0]
    for pos_ms, ts in matched[1:]:
        assert pos_ms - first_ms == pytest.approx((ts - first_ts) * 1000 / CLOCK_HZ, abs=1.0)
    assert [ts for _, ts in matched] == sorted({ts for _, ts in matched})


def test_frames_rtp_cannot_carry_are_not_sent_and_said_once(tmp_path, caplog):
    odd = _mission(tmp_path, rate_hz=2.0, noise=0.02)
    odd.write_text(odd.read_text().replace("width = 320", "width = 324"))
    sim = Simulator(str(odd), seed=0)
    try:
        framing = RtpJpegFraming()
        image = sim.render_camera()
        with caplog.at_level("ERROR", logger="uav_sar_sim.mavlink"):
            sent = [framing.pack(sim.camera, image, k, 0.1 * k, 1400) for k in range(3)]
    finally:
        sim.close()
    assert sent == [[], [], []]
    errors = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert len(errors) == 1 and "[camera] width 324" in errors[0], errors


@pytest.mark.slow
def test_the_simulator_refuses_video_options_it_cannot_honour(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        mav = s.getsockname()[1]
    bad = tmp_path / "missing" / "stream.sdp"
    odd = _mission(tmp_path, rate_hz=2.0, noise=0.02)
    odd.write_text(odd.read_text().replace("width = 320", "width = 324"))
    base = [sys.executable, "-m", "uav_sar_sim", "--mavlink", f"udpout:127.0.0.1:{mav}"]
    for extra, words in (
        (["--video", "rtp", "--video-sdp", str(bad)], f"cannot write the video SDP file {bad}"),
        (["--video-sdp", str(bad)], "--video-sdp goes with --video rtp"),
        (["--video", "h264"], "invalid choice: 'h264'"),
        (
            ["--video", "rtp", "--video-sdp", str(tmp_path / "s.sdp"), "--mission", str(odd)],
            "[camera] width 324: RTP/JPEG carries",
        ),
    ):
        proc = subprocess.run([*base, *extra], env=env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        assert words in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
