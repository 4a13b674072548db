"""The search: its pattern, its settings, and whole missions in one process and over UDP."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from agents.search.pattern import lawnmower, path_length_m
from agents.search.search_config import load_search_config
from sar_common.config import ConfigError

POLICY = "agents/policies/ahp_td3.pt"


@pytest.mark.parametrize("start", [(-80.0, -80.0), (70.0, 90.0), (0.0, 0.0)])
def test_the_lawnmower_footprints_cover_the_whole_area(start):
    half, foot = (100.0, 100.0), (56.0, 45.0)
    wps = lawnmower(half, foot, 0.2, start)
    corner = min(((n, e) for n in (-100, 100) for e in (-100, 100)),
                 key=lambda c: math.hypot(c[0] - start[0], c[1] - start[1]))  # fmt: skip
    assert math.hypot(wps[0][0] - corner[0], wps[0][1] - corner[1]) < 50.0
    # every point of the area lies inside the footprint of some point of the path
    legs = [np.linspace(a, b, 200) for a, b in zip(wps, wps[1:], strict=False) if a[1] == b[1]]
    path = np.concatenate(legs)
    g = np.stack(np.meshgrid(np.linspace(-100, 100, 81), np.linspace(-100, 100, 81)), -1)
    g = g.reshape(-1, 2)
    inside = (np.abs(g[:, None, 0] - path[None, :, 0]) <= foot[1] / 2 + 1e-9) & (
        np.abs(g[:, None, 1] - path[None, :, 1]) <= foot[0] / 2 + 1e-9
    )
    assert inside.any(axis=1).all()
    lanes = len(legs)
    assert lanes == math.ceil((200 - 56) / (56 * 0.8)) + 1
    assert path_length_m(wps) < lanes * 200


def test_search_settings_errors_name_the_file_and_field(tmp_path):
    from agents.env.mission_info import mission_path

    src = mission_path("s2").read_text()
    bad = tmp_path / "low.toml"
    bad.write_text(src.replace("altitude_m = 60.0", "altitude_m = 30.0"))
    with pytest.raises(ConfigError, match=r"low\.toml: \[search\] altitude_m 30 m.*height_m 50"):
        load_search_config(bad)
    bad.write_text(src.replace("speed_mps = 8.0", "speed_mps = fast"))
    with pytest.raises(ConfigError, match=r"low\.toml"):
        load_search_config(bad)
    bad.write_text(src.replace("overlap = 0.2", "overlap = 0.2\nsweep = 1"))
    with pytest.raises(ConfigError, match=r"low\.toml: \[search\] unknown key\(s\): sweep"):
        load_search_config(bad)
    with pytest.raises(ConfigError, match=r"e2\.toml: no \[search\] table"):
        load_search_config("e2")
    cfg = load_search_config("s3")
    assert (cfg.altitude_m, cfg.obstacle_height_m, cfg.camera_pitch_deg) == (60.0, 50.0, 90.0)


def _truth(runner):
    sim = runner.port.vehicle.sim

    def truth():
        x, y = sim.survivor.position
        return y, x

    return truth


@pytest.mark.slow
def test_a_whole_mission_finds_the_survivor_and_hands_over_to_the_approach():
    from agents.search.runner import SearchRunner

    runner = SearchRunner("s1", POLICY, say=lambda line: None)
    try:
        res = runner.episode(0, truth=_truth(runner))
    finally:
        runner.close()
    assert res.found and res.fixes >= 3 and res.estimate_error_m < 1.0
    assert 0 < res.detection_time_s < res.handover_time_s < res.mission_time_s
    assert res.frames == pytest.approx(2 * res.mission_time_s, abs=2)
    assert res.outcome in ("arrival", "approach_limit", "beside_estimate", "collision")


@pytest.mark.slow
def test_the_approach_acts_at_the_policys_decision_period():
    """A policy trained to act every 5 control periods is flown so after the handover: one
    action every 0.5 s of simulated time (the setpoint streaming between), at most
    ``approach_steps`` of them, and the arrival test still every period."""
    import dataclasses

    from agents.search.runner import SearchRunner

    runner = SearchRunner("s1", POLICY, say=lambda line: None)
    flight, policy = runner.flight, runner.flight.agent
    flight.periods = 5
    flight.cfg = dataclasses.replace(flight.cfg, approach_steps=12)
    seen: list = []
    acted: list[float] = []

    class Recording:
        obs_dim = policy.obs_dim

        def act(self, obs, explore):
            acted.append(seen[-1].tel.time_s)
            return policy.act(obs, explore=explore)

    flight.agent = Recording()
    try:
        res = runner.episode(0, observer=seen.append)
    finally:
        runner.close()
    approach = [v.tel.time_s for v in seen if v.phase == "approach"]
    assert res.handover_time_s > 0 and len(acted) >= 2
    assert np.allclose(np.diff(acted), 5 * flight.dt, atol=1e-6)
    # the first action comes in the period the descent ends, the phase a view shows is the
    # one it began in
    assert len(acted) <= 12 and approach[0] - acted[0] == pytest.approx(flight.dt)
    if res.outcome == "approach_limit":  # the 13th action is refused, 0.5 s after the 12th
        assert len(acted) == 12 and approach[-1] - acted[-1] == pytest.approx(5 * flight.dt)
    with pytest.raises(ValueError, match="periods must be a positive integer"):
        type(flight)(None, None, None, None, None, None, periods=0)


def test_the_search_video_shows_the_map_and_the_camera(tmp_path):
    import cv2

    from agents.env.mission_info import load_mission_info
    from agents.link.vehicle_telemetry import Telemetry
    from agents.perception.detector import ThermalDetector
    from agents.perception.estimate import SurvivorEstimate
    from agents.perception.geolocate import GroundFix
    from agents.perception.stream import Frame
    from agents.search.flight import StepView
    from agents.search.video import SearchVideo

    info = load_mission_info("s1")
    film = SearchVideo(tmp_path / "search", info)
    img = np.full((256, 320), 77, np.uint8)
    img[120:123, 150:153] = 240
    dets = ThermalDetector().detect(img)
    est = SurvivorEstimate(min_fixes=1)
    est.add(GroundFix(20.0, -30.0, np.eye(2), 0.0, 60.0))
    wps = lawnmower(info.half_size_m, (56.0, 45.0), 0.2)
    for k in range(12):
        tel = Telemetry(position_ned=(k * 2.0, -30.0, -60.0), attitude=(0.0, 0.0, 0.0))
        frame = Frame(k, k * 0.1, img) if k % 5 == 0 else None
        film(StepView(tel, "survey", frame, dets if frame else [], est.best, wps))
    path = film.close("not found")
    assert film.frames == 12 and path.exists()
    video = cv2.VideoCapture(str(path))
    ok, first = video.read()
    assert ok and first.shape[:2] == (540, 850)
    # the inset is the camera frame, its detection boxed in red
    inset = first[:256, 530:]
    assert (inset[:, :, 2] > 150).sum() > 10 and abs(int(inset[60, 60, 0]) - 77) < 15


@pytest.mark.slow
def test_an_empty_world_gives_no_detection_over_a_full_survey():
    from agents.search.runner import SearchRunner

    runner = SearchRunner("s1", POLICY, say=lambda line: None)
    sim = runner.port.vehicle.sim
    try:
        tel = runner.world.reset(seed=5, airborne=True, offboard=True)
        # the survivor taken out of the world (s1's survivor never moves)
        p.resetBasePositionAndOrientation(
            sim.scene.survivor, [5000, 5000, -50], [0, 0, 0, 1], physicsClientId=sim.client
        )
        res = runner.fly_from(tel, 5)
    finally:
        runner.close()
    assert res.outcome == "not_found"
    assert res.detections == 0 and res.fixes == 0
    assert res.path_m >= res.survey_m and res.frames >= 2 * res.survey_m / 8.0


@pytest.mark.slow
@pytest.mark.parametrize(("framing", "scheme"), [("sarv", "udp-jpeg"), ("rtp", "udp")])
def test_the_camera_stream_over_udp_from_a_simulator_process(tmp_path, framing, scheme):
    from pymavlink.dialects.v20 import common as mavlink

    from agents.demo import free_udp_port
    from agents.link.mavlink_client import MavlinkClient, VelocitySetpoint
    from agents.perception.stream import VideoReader, discover_camera
    from agents.sim.sim_process import SimProcess

    port, video = free_udp_port(), free_udp_port()
    sdp_path = tmp_path / "stream.sdp"
    sim = SimProcess(
        port,
        mission="s2",
        airborne=True,
        log_path=tmp_path / "sim.log",
        extra_args=("--video-port", str(video), "--video", framing)
        + (("--video-sdp", str(sdp_path)) if framing == "rtp" else ()),
    ).start()
    try:
        with MavlinkClient(sim.client_endpoint, lockstep=True) as c:
            c.connect(60.0)
            cam = discover_camera(c)
            assert cam.uri == f"{scheme}://0.0.0.0:{video}"
            assert cam.stream.type == mavlink.VIDEO_STREAM_TYPE_RTPUDP
            reader = VideoReader(cam.uri, grey=cam.thermal)
            frames = []
            for _ in range(30):
                c.step(VelocitySetpoint(0.0, 0.0, 0.0, 0.0))
                frames += reader.read()
            reader.close()
        assert len(frames) >= 5 and all(f.image.shape == (256, 320) for f in frames)
        assert [f.number for f in frames] == list(range(frames[0].number, frames[-1].number + 1))
        assert np.allclose(np.diff([f.time_s for f in frames])[1:], 0.5, atol=1e-4)
        if framing == "rtp":
            text = sdp_path.read_text()
            assert f"m=video {video} RTP/AVP 26" in text and "a=rtpmap:26 JPEG/90000" in text
    finally:
        sim.stop()


@pytest.mark.slow
def test_a_vehicle_without_world_control_flies_one_mission_from_the_ground(tmp_path):
    from agents.demo import free_udp_port
    from agents.search.runner import SearchRunner
    from agents.sim.sim_process import SimProcess

    port, video = free_udp_port(), free_udp_port()
    sim = SimProcess(
        port,
        mission="s1",
        seed=7,
        log_path=tmp_path / "sim.log",
        extra_args=("--no-world-control", "--video-port", str(video)),
    ).start()
    try:
        runner = SearchRunner("s1", POLICY, f"udpin:127.0.0.1:{port}", say=lambda s: None)
        try:
            assert runner.world is None
            res = runner.fly_vehicle()
        finally:
            runner.close()
    finally:
        sim.stop()
    assert res.found and res.handover_time_s > res.detection_time_s > 0
    assert res.outcome in ("beside_estimate", "approach_limit")


def test_search_on_a_mission_without_a_search_is_one_line_and_status_2(capsys):
    from agents.cli import main

    assert main(["search", POLICY, "--mission", "e2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "e2.toml: no [search] table" in err and len(err.splitlines()) == 1
