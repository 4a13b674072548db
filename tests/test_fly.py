"""``uav-sar-agent fly`` against the simulator as a plain vehicle (no world control), over UDP.

Every flight is two real processes on loopback: ``python -m uav_sar_sim
--no-world-control`` and ``python -m agents.fly``. What the vehicle did is read
from the simulator's own log (its events and mode changes), what the agent did
from its output.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from agents.env.mission_info import load_mission_info
from agents.fly.fly_area import AreaFrame, area_frame, policy_ranges
from agents.fly.fly_cli import parse_lat_lon, parse_pair
from agents.link.mavlink_client import MavlinkClient, MavlinkError
from agents.link.vehicle_telemetry import Telemetry
from agents.sim.sim_process import SimProcess

ROOT = Path(__file__).resolve().parents[1]
# a fixed policy, so the flights below (and the seeds on which it arrives) do not
# change when the shipped policy does: the first grid's AHP-TD3, seed 0
POLICY = str(ROOT / "tests" / "data" / "flight_policy.pt")
ENV = {
    **os.environ,
    "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
}


def _fly_process(*args: str, policy: str = POLICY) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "agents.fly",
            policy,
            "--endpoint",
            "udpin:127.0.0.1:0",
            *args,
        ],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _port(fly: subprocess.Popen) -> tuple[int, list[str]]:
    """Read fly's output up to the line naming the UDP port it listens on."""
    lines = []
    for line in fly.stdout:
        lines.append(line.rstrip())
        m = re.search(r"\(udp port (\d+)\)", line)
        if m:
            return int(m.group(1)), lines
    raise AssertionError(f"fly exited before listening: {lines}")


@contextmanager
def _flight(
    tmp_path: Path,
    seed: int,
    autopilot: str,
    sim_args: tuple[str, ...],
    fly_args: tuple[str, ...],
    policy: str = POLICY,
) -> Iterator[tuple[subprocess.Popen, list[str], Path]]:
    """fly and a simulator (lockstep unless ``--realtime`` is in ``sim_args``) that sends to it."""
    fly = _fly_process(*fly_args, policy=policy)
    log = tmp_path / f"sim_{autopilot}_{seed}.log"
    try:
        port, lines = _port(fly)
        lockstep = "--realtime" not in sim_args
        extra = tuple(a for a in sim_args if a != "--realtime")
        sim = SimProcess(
            port,
            mission=sim_args_mission(extra),
            seed=seed,
            lockstep=lockstep,
            autopilot=autopilot,
            log_path=log,
            extra_args=("--no-world-control", "--log-level", "INFO", *strip_mission(extra)),
        )
        with sim:
            yield fly, lines, log
    finally:
        if fly.poll() is None:
            fly.kill()
        fly.wait(timeout=10)


def sim_args_mission(args: tuple[str, ...]) -> str:
    return args[args.index("--mission") + 1] if "--mission" in args else "e2"


def strip_mission(args: tuple[str, ...]) -> tuple[str, ...]:
    if "--mission" not in args:
        return args
    i = args.index("--mission")
    return args[:i] + args[i + 2 :]


def _finish(fly: subprocess.Popen, lines: list[str], timeout_s: float = 120.0) -> int:
    out, _ = fly.communicate(timeout=timeout_s)
    lines.extend(out.splitlines())
    return fly.returncode


def _events(log: Path) -> list[str]:
    return re.findall(r"event at step \d+: (\w+)", log.read_text())


# seeds on which the lockstep evaluation (SarEnv, airborne start) reaches the survivor
PX4_SEEDS = (0, 4, 5)
ARDUPILOT_SEEDS = (5, 8, 9)


@pytest.mark.timeout(90)
@pytest.mark.parametrize(
    "autopilot,seed",
    [("px4", s) for s in PX4_SEEDS] + [("ardupilot", s) for s in ARDUPILOT_SEEDS],
)
def test_fly_reaches_the_survivor_without_world_control(tmp_path, autopilot, seed):
    with _flight(tmp_path, seed, autopilot, (), ("--lockstep",)) as (fly, lines, log):
        code = _finish(fly, lines)
    text = "\n".join(lines)
    assert code == 0, text
    assert "survivor from FOLLOW_TARGET" in text and "about the mission's [home]" in text
    assert re.search(r"fly: t .* survivor .* m .* speed .* obstacle .* battery", text)
    assert re.search(r"fly: t .* at +[+-][\d.]+ N +[+-][\d.]+ E of the area centre$", text, re.M)
    assert "area the" not in text
    gap = float(re.search(r"holding ([\d.]+) m from the survivor", text).group(1))
    assert 2.0 < gap <= 3.5 + 0.5, text  # the survivor may still drift a little
    hold = "AUTO.LOITER" if autopilot == "px4" else "BRAKE"
    assert f"({hold})" in text.splitlines()[-1]
    events = _events(log)
    assert "arrival" in events, events
    assert not {"collision", "human_failure", "out_of_area", "battery_empty"} & set(events)
    # the survivor ran from the vehicle (px4 seed 4 does) exactly when fly said it moved
    assert ("survivor_fleeing" in events) == ("fly: the survivor is moving" in text), text
    assert "without world control" in log.read_text()


@pytest.mark.timeout(120)
def test_fly_holds_each_action_for_the_periods_on_the_policy_card(tmp_path):
    """A policy trained acting every 0.5 s is flown so; the fixed one (no field) every 0.1 s."""
    from agents.learn.policy_io import load_policy, save_policy

    agent, card = load_policy(POLICY)
    held = save_policy(agent, tmp_path / "held.pt", {**card, "periods_per_step": 5})
    fly_args = ("--lockstep", "--max-time", "20")
    with _flight(tmp_path, 0, "px4", (), fly_args, policy=str(held)) as (fly, lines, _):
        code = _finish(fly, lines)
    text = "\n".join(lines)
    assert "flying the policy (an action every 0.5 s, the setpoint every 0.1 s)" in text, text
    assert code in (0, 3), text
    with _flight(tmp_path, 0, "px4", (), ("--lockstep", "--max-time", "2")) as (fly, lines, _):
        _finish(fly, lines)
    assert "(an action every 0.1 s, the setpoint every 0.1 s)" in "\n".join(lines)


@pytest.mark.timeout(60)
def test_fly_refuses_before_arming_without_obstacle_distance(tmp_path):
    with _flight(tmp_path, 0, "px4", ("--no-obstacle-distance",), ("--lockstep",)) as (
        fly,
        lines,
        log,
    ):
        code = _finish(fly, lines)
    text = "\n".join(lines)
    assert code == 1, text
    assert "no OBSTACLE_DISTANCE from the vehicle" in text
    assert "360-degree range sensor" in text and "collision-prevention" in text
    assert "not arming" in text
    assert "Armed" not in log.read_text() and "taking off" not in text


@pytest.mark.timeout(90)
def test_sigint_in_flight_leaves_the_vehicle_holding(tmp_path):
    with _flight(tmp_path, 0, "px4", ("--realtime",), ()) as (fly, lines, log):
        for line in fly.stdout:
            lines.append(line.rstrip())
            if line.startswith("fly: t "):  # a progress line: flying the policy
                break
        fly.send_signal(signal.SIGINT)
        code = _finish(fly, lines, 30.0)
        sim_log = log.read_text()
    text = "\n".join(lines)
    assert code == 128 + signal.SIGINT, text
    assert "fly: SIGINT: holding (AUTO.LOITER)" in text
    modes = re.findall(r"Mode (\S+)", sim_log)
    assert modes[-2:] == ["OFFBOARD", "AUTO.LOITER"], modes
    assert "Disarmed" not in sim_log and "arrival" not in _events(log)


@pytest.mark.timeout(60)
def test_fly_takes_the_survivor_and_area_from_the_operator(tmp_path):
    """No FOLLOW_TARGET: the survivor's position comes from --survivor, the area from
    --area-centre (the mission's home, which is also the vehicle's origin)."""
    from uav_sar_sim.mission import load_mission
    from uav_sar_sim.sim import Simulator

    seed = 0
    sim = Simulator("e1", seed=seed)
    try:
        st = sim.reset(seed=seed)
        east, north = st.survivor.position[0], st.survivor.position[1]
    finally:
        sim.close()
    home = load_mission("e1").home
    frame = AreaFrame(home.lat_deg, home.lon_deg, (0.0, 0.0), (0.0, 0.0), (100.0, 100.0), "")
    lat, lon = frame.to_geo(north, east)
    with _flight(
        tmp_path,
        seed,
        "px4",
        ("--mission", "e1", "--no-survivor-target"),
        (
            "--lockstep",
            "--mission",
            "e1",
            "--survivor",
            f"{lat:.8f},{lon:.8f}",
            "--area-centre",
            f"{home.lat_deg},{home.lon_deg}",
        ),
    ) as (fly, lines, log):
        code = _finish(fly, lines)
    text = "\n".join(lines)
    assert code == 0, text
    assert "survivor from --survivor" in text and "about --area-centre" in text
    assert "fly: the survivor's position is the operator's (--survivor " in text
    assert "stays fixed: fly cannot see the person move from it" in text
    arrival = re.search(r"fly: at the operator's survivor point \(--survivor .*", text)
    assert arrival and "may be stale" in arrival.group(0), text  # not a plain "arrived"
    assert "fly: arrived:" not in text
    assert re.search(r"fly: holding [\d.]+ m from the operator's survivor point", text)
    assert "fly: at the operator's point: holding" in text
    assert "arrival" in _events(log)


@pytest.mark.timeout(60)
def test_fly_mission_tool_flies_an_external_vehicle(tmp_path):
    client_port = None
    with MavlinkClient("udpin:127.0.0.1:0") as probe:
        client_port = probe.local_address[1]
    log = tmp_path / "sim.log"
    with SimProcess(
        client_port, mission="e2", seed=0, log_path=log, extra_args=("--no-world-control",)
    ):
        out = subprocess.run(
            [
                sys.executable,
                str(ROOT / "tools" / "fly_mission.py"),
                "--endpoint",
                f"udpin:127.0.0.1:{client_port}",
                "--lockstep",
                "--log",
                str(tmp_path / "steps.jsonl"),
            ],
            cwd=ROOT,
            env=ENV,
            capture_output=True,
            text=True,
            timeout=50,
        )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["outcome"] == "arrival", result
    assert result["endpoint"].endswith(str(client_port))


@pytest.mark.timeout(30)
def test_takeoff_waits_for_a_late_home_position():
    """A vehicle that sends HOME_POSITION only after 2 s: the takeoff altitude is finite."""
    with MavlinkClient("udpin:127.0.0.1:0") as client:
        vehicle = subprocess.Popen(
            [
                sys.executable,
                str(ROOT / "tests" / "late_home_vehicle.py"),
                str(client.local_address[1]),
                "2.0",
            ],
            cwd=ROOT,
            env=ENV,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            client.connect(timeout_s=10.0)
            assert math.isnan(client.telemetry.home_alt_amsl_m)
            client.takeoff(10.0, wait=False)
            out, _ = vehicle.communicate(timeout=20)
        finally:
            if vehicle.poll() is None:
                vehicle.kill()
            vehicle.wait(timeout=5)
    commands = [json.loads(line) for line in out.splitlines()]
    takeoff = [c for c in commands if c["command"] == 22]
    assert len(takeoff) == 1, commands
    assert float(takeoff[0]["param7"]) == 488.0 + 10.0
    assert takeoff[0]["home_sent"]
    arm = [c for c in commands if c["command"] == 400]
    assert arm, "armed before the takeoff"


def test_policy_ranges_bins_other_sensor_layouts():
    info = load_mission_info("e2")
    t = Telemetry()
    t.attitude = (0.0, 0.0, math.radians(90.0))
    n = info.lidar_beams
    spacing = 360.0 / n
    # the simulator's own layout: taken as it is
    t.lidar_ranges_m = tuple([math.inf] * (n - 1) + [7.0])
    t.lidar_angles_rad = tuple(math.radians(i * spacing) for i in range(n))
    ranges, uncovered = policy_ranges(t, info)
    assert uncovered == 0 and ranges[-1] == 7.0 and ranges[0] == info.lidar_range_m
    # half as many beams, north-referenced: every other sector is not covered
    t.lidar_frame = 1  # MAV_FRAME_LOCAL_NED
    t.lidar_ranges_m = tuple([5.0] + [math.inf] * (n // 2 - 1))
    t.lidar_angles_rad = tuple(math.radians(2 * i * spacing) for i in range(n // 2))
    ranges, uncovered = policy_ranges(t, info)
    assert uncovered == n // 2
    # the return due north is on the vehicle's left when it faces east
    assert ranges[int(round(270.0 / spacing))] == 5.0
    assert np.count_nonzero(ranges < info.lidar_range_m) == 1
    t.lidar_ranges_m, t.lidar_angles_rad = (), ()
    assert policy_ranges(t, info)[1] == n


def test_bad_operator_input_is_one_line_naming_the_option():
    assert parse_lat_lon("49.6, 6.1", "--survivor") == (49.6, 6.1)
    assert parse_pair("-3,4.5", "--survivor-ne", "N,E") == (-3.0, 4.5)
    for text, option in (("91,0", "--survivor"), ("49.6", "--area-centre"), ("a,b", "--survivor")):
        with pytest.raises(ValueError, match=option):
            parse_lat_lon(text, option)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "agents.fly",
            POLICY,
            "--endpoint",
            "udpin:127.0.0.1:0",
            "--survivor",
            "91,0",
        ],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "uav-sar-agent: --survivor: latitude must be in [-90, 90], longitude in [-180, 180]"
    ]


@pytest.mark.timeout(90)
def test_a_stale_stream_in_flight_holds_and_names_it(tmp_path):
    """The lidar stream stops mid-flight (SET_MESSAGE_INTERVAL -1 from a second sender):
    the agent holds within its 0.5 s limit and names OBSTACLE_DISTANCE."""
    import socket

    from pymavlink.dialects.v20 import common as mavlink

    with _flight(tmp_path, 0, "px4", ("--realtime",), ()) as (fly, lines, log):
        for line in fly.stdout:
            lines.append(line.rstrip())
            if line.startswith("fly: t "):
                break
        port = int(re.search(r"taking commands on udp [\d.]+:(\d+)", log.read_text()).group(1))
        gcs = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
        stop = mavlink.MAVLink_command_long_message(
            1,
            1,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            float(mavlink.MAVLINK_MSG_ID_OBSTACLE_DISTANCE),
            -1.0,
            0,
            0,
            0,
            0,
            0,
        )
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(stop.pack(gcs), ("127.0.0.1", port))
        code = _finish(fly, lines, 30.0)
        sim_log = log.read_text()
    text = "\n".join(lines)
    assert code == 3, text
    assert re.search(r"stale telemetry: no OBSTACLE_DISTANCE \(the lidar\) for 0\.\d+ s", text)
    assert "holding (AUTO.LOITER)" in text.splitlines()[-1]
    assert re.findall(r"Mode (\S+)", sim_log)[-1] == "AUTO.LOITER"


def test_area_frame_falls_back_to_home_position_and_maps_both_ways():
    t = Telemetry()
    t.home_lat_deg, t.home_lon_deg = 47.4, 8.5
    t.home_position_ned = (12.0, -30.0, 0.0)
    frame = area_frame(t, (100.0, 100.0), None)
    assert frame.source.startswith("HOME_POSITION") and frame.centre_ne == (12.0, -30.0)
    n, e = frame.to_local(*frame.to_geo(40.0, 25.0))
    assert abs(n - 40.0) < 1e-6 and abs(e - 25.0) < 1e-6
    assert frame.inside(12.0 + 97.0, -30.0) and not frame.inside(12.0 + 99.0, -30.0, 2.0)
    t.origin_lat_deg, t.origin_lon_deg = frame.to_geo(0.0, 0.0)
    centre = area_frame(t, (100.0, 100.0), frame.to_geo(50.0, 0.0))
    assert centre.source.startswith("--area-centre") and centre.to_area(50.0, 0.0) == pytest.approx(
        (0.0, 0.0), abs=1e-6
    )
    with pytest.raises(MavlinkError, match="neither GPS_GLOBAL_ORIGIN nor HOME_POSITION"):
        area_frame(Telemetry(), (100.0, 100.0), None)
