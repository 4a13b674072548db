"""The demo: the simulator records episodes (picture, video), ``uav-sar-demo`` flies a policy."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
import pytest

from agents.demo import free_udp_port
from agents.demo import main as demo_main
from agents.env.mission_info import load_mission_info
from agents.env.observation import observation_size
from agents.env.sar_env import SarEnv
from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.policy_io import save_policy
from agents.learn.td3 import TD3Agent
from agents.sim.sim_process import SimProcess
from uav_sar_sim.mavlink.link import memory_link_pair
from uav_sar_sim.mavlink.vehicle import Vehicle
from uav_sar_sim.recorder import EpisodeRecorder
from uav_sar_sim.sim import Simulator
from uav_sar_sim.state import Setpoint
from uav_sar_sim.video import BROWSER_CODECS, VIDEO_SUFFIXES, container_codec

ROOT = Path(__file__).resolve().parents[1]


def _agent(mission: str = "e2") -> TD3Agent:
    n = observation_size(load_mission_info(mission))
    obs = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    return TD3Agent.from_spaces(obs, act, load_algorithm_config("td3"), seed=1)


@pytest.fixture
def policy(tmp_path: Path) -> Path:
    return save_policy(_agent(), tmp_path / "policy.pt", {"algo": "td3", "untrained": True})


def _video_frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    try:
        assert cap.isOpened(), path
        return int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()


HOLD_FRAMES = 10
"""The last picture, with the outcome on it, is held for a second (10 frames at 10 Hz)."""


def _video(out: Path, k: int) -> Path | None:
    for ext in VIDEO_SUFFIXES:
        if (out / f"episode_{k:03d}{ext}").exists():
            return out / f"episode_{k:03d}{ext}"
    return None


def test_recording_simulator_over_udp_writes_pictures_and_video(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    agent = _agent()
    port = free_udp_port()
    sim = SimProcess(port, mission="e2", airborne=True, extra_args=("--record", str(out)))
    sim.start()
    steps = (23, 11)
    try:
        # one frame a control period: the fixed policy acts every period, as it was trained
        env = SarEnv("e2", endpoint=sim.client_endpoint, ahp=False, periods_per_step=1)
        try:
            for k, n in enumerate(steps):
                obs, _ = env.reset(seed=500 + k)
                for _ in range(n):
                    obs, *_ = env.step(agent.act(obs, explore=False))
        finally:
            env.close()
    finally:
        assert sim.stop(timeout_s=15.0) == 0  # SIGTERM: the episode in progress is written
    assert (out / "episode_000.png").exists() and (out / "episode_001.png").exists()
    assert not (out / "episode_002.png").exists()  # the empty start-up episode is not written
    video = _video(out, 0)
    assert video is not None
    assert abs(_video_frames(video) - steps[0] - HOLD_FRAMES) <= 1
    assert container_codec(video) in BROWSER_CODECS
    assert _video(out, 1) is None  # --record-video defaults to the first episode only
    img = cv2.imread(str(out / "episode_001.png"))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 100


def _fly(recorder: EpisodeRecorder | None, steps: int = 30) -> list[tuple]:
    sim = Simulator("e2", seed=3)
    link, _client = memory_link_pair()
    vehicle = Vehicle(sim, link, airborne=True, recorder=recorder)
    try:
        vehicle.reset_episode(seed=42, airborne=True, offboard=True)
        track = []
        for k in range(steps):
            yaw = 0.1 * k
            sp = Setpoint.velocity(8.0 * math.cos(yaw), 8.0 * math.sin(yaw), 10.0, yaw)
            vehicle.autopilot.offboard_setpoint(sp, True)
            vehicle.advance(1)
            st = sim.state
            track.append((st.position, st.velocity, st.quaternion, st.survivor.position))
        return track
    finally:
        vehicle.close()


def test_recorder_does_not_change_the_trajectory(tmp_path: Path) -> None:
    plain = _fly(None)
    rec = EpisodeRecorder(tmp_path, video_episodes=1)
    recorded = _fly(rec)
    rec.close()
    assert recorded == plain
    assert (tmp_path / "episode_000.png").exists()
    video = _video(tmp_path, 0)
    assert video is not None and abs(_video_frames(video) - 30 - HOLD_FRAMES) <= 1


ARRIVING_SEED_BASE = 1_000_005


def _demo_command() -> list[str]:
    script = shutil.which("uav-sar-demo")
    return [script] if script else [sys.executable, "-m", "agents.demo"]


def test_demo_console_script_flies_and_reports(tmp_path: Path, policy: Path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run(
        [*_demo_command(), "--policy", str(policy), "--episodes", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = proc.stdout
    assert "| success_rate |" in text and "| e2 |" in text
    assert "episode 000 seed 1000000:" in text and "episode 001 seed 1000001:" in text
    assert (out / "episode_000.png").exists() and (out / "episode_001.png").exists()
    video = _video(out, 0)
    assert video is not None and str(video) in text
    assert (out / "results.json").exists()


def test_demo_missing_policy_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nowhere" / "policy.pt"
    assert demo_main(["--policy", str(missing), "--out", str(tmp_path / "out")]) == 2
    assert str(missing) in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_demo_from_another_directory_writes_there_and_films_an_arrival(tmp_path: Path) -> None:
    here = tmp_path / "elsewhere"
    out = here / "out" / "demo"
    out.mkdir(parents=True)
    (out / "episode_007.png").write_bytes(b"stale")  # an earlier, longer demo's picture
    # the shipped policy, three E2 episodes, default --out; on seeds 1000005-1000007, where
    # the shipped AHP-TD3 (trained on the earlier arrival test) still arrives twice
    proc = subprocess.run(
        [*_demo_command(), "--seed-base", str(ARRIVING_SEED_BASE)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=here,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "(3 of 3 written)" in proc.stdout and str(out) in proc.stdout
    assert sorted(p.name for p in out.glob("episode_*.png")) == [
        f"episode_{k:03d}.png" for k in range(3)
    ]
    assert (out / "results.json").exists() and (out / "sim.log").exists()
    outcomes = [
        line.split(": ")[1].split(",")[0]
        for line in proc.stdout.splitlines()
        if line.startswith("episode ")
    ]
    video_line = next(line for line in proc.stdout.splitlines() if line.startswith("video: "))
    first = _video(out, 0)
    assert first is not None and f"{first} ({outcomes[0]})" in video_line
    assert "arrival" in outcomes, proc.stdout  # the shipped policy arrives on these worlds
    k = outcomes.index("arrival")
    arrival = _video(out, k)
    assert arrival is not None and f"{arrival} (arrival)" in video_line
    for video in (first, arrival):
        # what a browser's <video> reads first: a WebM (or MP4) container declaring VP8/9 (H.264)
        assert container_codec(video) in BROWSER_CODECS, container_codec(video)
        assert _video_frames(video) > HOLD_FRAMES
    others = [p for p in out.iterdir() if p.suffix in VIDEO_SUFFIXES]
    assert sorted(others) == sorted({first, arrival})  # films of other episodes are not kept


def test_demo_will_not_empty_a_folder_it_did_not_write(
    tmp_path: Path, policy: Path, capsys
) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert demo_main(["--policy", str(policy), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.txt" in err[0] and "--out" in err[0]
    assert (out / "notes.txt").read_text() == "keep me"
