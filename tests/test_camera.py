"""The vehicle's camera: real rendered frames, the camera protocol, the hidden survivor."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_client import MavlinkClient, MavlinkError
from agents.perception.camera_model import CameraModel
from agents.perception.detector import ThermalDetector
from agents.perception.geolocate import geolocate
from agents.perception.stream import VideoReader, discover_camera
from uav_sar_sim.frames import enu_to_ned, euler_enu_to_ned
from uav_sar_sim.mavlink.inprocess import open_link
from uav_sar_sim.mission import load_mission
from uav_sar_sim.sim import Simulator
from uav_sar_sim.tomlconfig import ConfigError


def _mission_with(tmp_path, extra: str, base: str = "s1"):
    text = (load_mission(base).path).read_text()
    start = text.index("[camera]")
    end = text.index("[search]")
    path = tmp_path / "m.toml"
    path.write_text(text[:start] + extra + "\n" + text[end:])
    return path


@pytest.mark.parametrize(
    ("field", "extra"),
    [
        ("mode", '[camera]\nmode = "xray"\nwidth = 320\nheight = 256\nhfov_deg = 50\nrate_hz = 2'),
        ("width", "[camera]\nwidth = 321\nheight = 256\nhfov_deg = 50\nrate_hz = 2"),
        ("rate_hz", "[camera]\nwidth = 320\nheight = 256\nhfov_deg = 50\nrate_hz = 0"),
        ("hfov_deg", "[camera]\nwidth = 320\nheight = 256\nrate_hz = 2"),
        ("lens", "[camera]\nwidth = 320\nheight = 256\nhfov_deg = 50\nrate_hz = 2\nlens = 1"),
    ],
)
def test_bad_camera_fields_are_named(tmp_path, field, extra):
    path = _mission_with(tmp_path, extra)
    with pytest.raises(ConfigError, match=rf"m\.toml.*\[camera\].*{field}"):
        load_mission(path)


def test_missions_without_a_camera_render_nothing():
    with Simulator("e2", seed=0) as sim:
        assert sim.camera is None
        with pytest.raises(RuntimeError, match="no \\[camera\\]"):
            sim.render_camera()


def _place(sim: Simulator, east: float, north: float, up: float, rpy=(0.0, 0.0, 0.0)) -> None:
    p.resetBasePositionAndOrientation(
        sim.body, [east, north, up], p.getQuaternionFromEuler(rpy), physicsClientId=sim.client
    )
    sim._read_body()


def _agent_pose(sim: Simulator):
    pos = enu_to_ned(*sim.pos)
    att = euler_enu_to_ned(*p.getEulerFromQuaternion(sim.orn))
    return pos, att


def _model(sim: Simulator) -> CameraModel:
    cfg = sim.camera.cfg
    return CameraModel(cfg.width, cfg.height, cfg.fx, cfg.fx, cfg.pitch_deg, cfg.stabilised)


@pytest.mark.parametrize("stabilised", [True, False])
def test_a_survivor_under_the_camera_is_detected_where_it_stands(tmp_path, stabilised):
    """Real frames through JPEG: one detection, geolocated within half a metre, from
    several offsets, headings and (on a fixed mount) attitudes."""
    text = load_mission("s1").path.read_text()
    text = text.replace("stabilised = true", f"stabilised = {str(stabilised).lower()}")
    path = tmp_path / "s1.toml"
    path.write_text(text)
    det = ThermalDetector()
    errors = []
    with Simulator(path, seed=4) as sim:
        sx, sy = sim.layout.survivor
        truth_n, truth_e, _ = enu_to_ned(sx, sy, 0.0)
        cam = _model(sim)
        for k, (de, dn, yaw, tilt) in enumerate(
            [(0, 0, 0.0, 0.0), (12, -8, 0.7, 0.05), (-15, 10, 2.5, -0.08), (5, 18, -1.2, 0.1)]
        ):
            _place(sim, sx + de, sy + dn, 60.0, (tilt, -tilt / 2, yaw))
            img = sim.render_camera()
            img = VideoReaderRoundTrip.jpeg(sim, img)
            found = det.detect(img)
            assert len(found) == 1, (k, found)
            pos, att = _agent_pose(sim)
            fix = geolocate(cam, found[0].u, found[0].v, pos, att, -pos[2], 0.0)
            errors.append(math.hypot(fix.north - truth_n, fix.east - truth_e))
            assert math.sqrt(np.trace(fix.cov)) < 3.0
    assert max(errors) < 0.5, errors


class VideoReaderRoundTrip:
    """A frame as the agent gets it: encoded by the vehicle's camera, decoded by OpenCV."""

    @staticmethod
    def jpeg(sim: Simulator, img: np.ndarray) -> np.ndarray:
        import cv2

        return cv2.imdecode(np.frombuffer(sim.camera.encode(img), np.uint8), cv2.IMREAD_UNCHANGED)


def test_no_detection_off_the_survivor_and_on_cylinders():
    """Frames of ground and cylinders only (the survivor out of view) detect nothing."""
    det = ThermalDetector()
    with Simulator("s1", seed=2) as sim:
        sx, sy = sim.layout.survivor
        far = [(x, y) for x, y, _ in sim.layout.cylinders if math.hypot(x - sx, y - sy) > 60.0]
        assert len(far) >= 5
        for x, y in far[:5]:
            _place(sim, x, y - 8.0, 60.0)
            img = sim.render_camera()
            assert (img > 100).sum() > 500  # a cylinder in view
            assert det.detect(img) == []


def test_colour_frames_show_the_survivor(tmp_path):
    from agents.perception.detector import ColourDetector

    path = _mission_with(
        tmp_path,
        '[camera]\nmode = "rgb"\nwidth = 320\nheight = 256\nhfov_deg = 50\nrate_hz = 2',
    )
    with Simulator(path, seed=4) as sim:
        sx, sy = sim.layout.survivor
        _place(sim, sx + 6, sy - 4, 40.0, (0, 0, 0.4))
        img = sim.render_camera()
        assert img.shape == (256, 320, 3)
        found = ColourDetector().detect(img)
        assert len(found) == 1
        pos, att = _agent_pose(sim)
        fix = geolocate(_model(sim), found[0].u, found[0].v, pos, att, -pos[2], 0.0)
        n, e, _ = enu_to_ned(sx, sy, 0.0)
        assert math.hypot(fix.north - n, fix.east - e) < 0.5


def _client(mission: str):
    port = open_link(mission=mission, seed=3)
    c = MavlinkClient(port, lockstep=True)
    c.connect()
    return port, c


def test_camera_protocol_announces_the_stream_and_frames_arrive_in_memory():
    port, c = _client("s1")
    try:
        cam = discover_camera(c)
        assert cam.uri == "mem://uav-sar-sim/1" and cam.thermal and cam.rate_hz == 2.0
        model = CameraModel.from_camera_information(cam.info)
        cfg = load_mission("s1").camera
        assert (model.width, model.height) == (cfg.width, cfg.height)
        assert model.fx == pytest.approx(cfg.fx, rel=1e-5)
        assert math.degrees(model.hfov_rad) == pytest.approx(cfg.hfov_deg, rel=1e-5)
        reader = VideoReader(cam.uri, port)
        from agents.link.mavlink_client import VelocitySetpoint

        frames = []
        for _ in range(20):
            t = c.step(VelocitySetpoint(0.0, 0.0, 0.0, 0.0))
            frames += reader.read()
        # 2 s at 2 Hz: the first frame after the first step, then every 0.5 s
        assert [round(f.time_s, 6) for f in frames] == [0.1, 0.5, 1.0, 1.5, 2.0]
        assert all(f.image.shape == (256, 320) for f in frames)
        assert frames[-1].time_s == pytest.approx(t.time_s, abs=1e-6)
    finally:
        c.close()


def test_the_camera_refuses_other_messages_and_a_mission_without_one_has_none():
    port, c = _client("s1")
    try:
        from agents.link.mavlink_client import CommandRejected

        with pytest.raises(CommandRejected):
            c.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, 33.0, component=100)
    finally:
        c.close()
    port, c = _client("e1")
    try:
        c.command_timeout_s = 0.05
        c.command_retries = 0
        with pytest.raises(MavlinkError, match="no camera"):
            discover_camera(c)
    finally:
        c.close()


@pytest.mark.parametrize(("mission", "known"), [("s2", False), ("e2", True)])
def test_a_search_mission_keeps_the_survivor_off_the_wire(mission, known):
    from agents.link.mavlink_client import VelocitySetpoint

    port, c = _client(mission)
    seen = []
    c.add_listener(mavlink.MAVLINK_MSG_ID_FOLLOW_TARGET, seen.append)
    try:
        c.request_default_streams()
        for _ in range(30):
            t = c.step(VelocitySetpoint(0.0, 0.0, 0.0, 0.0))
        assert bool(seen) is known
        assert (not math.isnan(t.survivor_position_ned[0])) is known
    finally:
        c.close()
