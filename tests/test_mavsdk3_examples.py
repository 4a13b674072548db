"""MAVSDK-Python 3.15's failure_injection, follow_me, geofence and mission examples on the PX4
flavour, each example's calls in its order (``tests/mavsdk3_examples.py``).

MAVSDK-Python 3.15 (the classic asyncio API, its own ``mavsdk_server`` in the wheel) has
the module name of the 4.x binding the rest of the suite uses, so it lives in a folder of
its own outside the repository, installed there by pip on first use, and the examples run
in a subprocess with that folder first on PYTHONPATH. The vehicle runs in real time in its
own process, anchored with ``--home`` at PX4 SITL's home (where the examples' hard-coded
coordinates are), except for the far world, which keeps the mission's own [home] 300 km away.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
from conftest import stop_process
from gcs_harness import ROOT, free_udp_port

from agents.sim.sim_process import simulator_command, start_simulator

# The first test may spend up to PIP_TIMEOUT_S installing MAVSDK 3.15; every example run
# has its own timeout (run_example's timeout_s).
PIP_TIMEOUT_S = 900
pytestmark = [pytest.mark.slow, pytest.mark.timeout(PIP_TIMEOUT_S + 300)]

MAVSDK_PIN = "mavsdk==3.15.3"
MAVSDK_DIR = Path(
    os.environ.get("UAV_SAR_MAVSDK3_DIR", Path.home() / ".cache" / "uav-sar-sim" / "mavsdk-3.15")
)
SCRIPT = Path(__file__).with_name("mavsdk3_examples.py")
SITL_HOME = "47.397742,8.545594,488"
EARTH_RADIUS_M = 6378137.0
WAYPOINTS = [  # the examples' coordinates (mission.py, follow_me_example.py)
    (47.398039859999997, 8.5455725400000002),
    (47.398036222362471, 8.5450146439425509),
    (47.397825620791885, 8.5450092830163271),
]


def _installed_version(folder: Path) -> str:
    probe = "import importlib.metadata as m, mavsdk.bin; print(m.version('mavsdk'))"
    env = {**os.environ, "PYTHONPATH": str(folder)}
    out = subprocess.run(
        [sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=60
    )
    return out.stdout.strip() if out.returncode == 0 else ""


@pytest.fixture(scope="module")
def mavsdk3() -> Path:
    """A folder holding MAVSDK-Python 3.15.3 and its dependencies (pip-installed once)."""
    want = MAVSDK_PIN.split("==")[1]
    if _installed_version(MAVSDK_DIR) == want:
        return MAVSDK_DIR
    MAVSDK_DIR.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix="mavsdk-3.15-", dir=MAVSDK_DIR.parent))
    pip = [sys.executable, "-m", "pip", "install", "-q", "--target", str(staging), MAVSDK_PIN]
    done = subprocess.run(pip, capture_output=True, text=True, timeout=PIP_TIMEOUT_S)
    if done.returncode != 0 or _installed_version(staging) != want:
        shutil.rmtree(staging, ignore_errors=True)
        pytest.skip(f"could not pip install {MAVSDK_PIN}: {(done.stderr or done.stdout)[-500:]}")
    shutil.rmtree(MAVSDK_DIR, ignore_errors=True)
    try:
        staging.rename(MAVSDK_DIR)
    except OSError:  # another run put it there first
        shutil.rmtree(staging, ignore_errors=True)
    assert _installed_version(MAVSDK_DIR) == want
    return MAVSDK_DIR


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Run:
    """What one example's run printed: its calls, samples, STATUSTEXTs and the rest."""

    def __init__(self, lines: list[str]) -> None:
        self.records = [json.loads(line) for line in lines if line.startswith("{")]
        self.steps = [r for r in self.records if "step" in r]
        self.samples = [r for r in self.records if r.get("sample") and r.get("mode")]
        self.texts = [r["statustext"] for r in self.records if "statustext" in r]
        self.done = any(r.get("done") for r in self.records)

    def expect_steps(self, names: str) -> None:
        """The calls made, in order: the examples' connection, then ``names`` ("a | b")."""
        made = [s["step"] for s in self.steps]
        assert made == ["connect", "connection_state", *names.split(" | ")], made

    def step(self, name: str) -> dict[str, Any]:
        return next(s for s in self.steps if s["step"] == name)

    def failed(self) -> list[dict[str, Any]]:
        return [s for s in self.steps if not s["ok"]]

    def between(self, t0: float, t1: float = math.inf) -> list[dict[str, Any]]:
        return [s for s in self.samples if t0 <= s["t"] <= t1]


def run_example(folder: Path, example: str, *vehicle_args: str, timeout_s: float = 120.0) -> Run:
    """The example's steps against a fresh real-time PX4 vehicle (open field, seed 5)."""
    port, grpc = free_udp_port(), _free_tcp_port()
    log = tempfile.TemporaryFile(mode="w+")
    command = simulator_command(
        port, "--realtime", "--mission", "open", "--seed", "5", *vehicle_args, log_level="INFO"
    )
    proc = start_simulator(command, log, cwd=ROOT)
    env = {**os.environ, "PYTHONPATH": str(folder)}
    script = [sys.executable, str(SCRIPT), example, "--port", str(port), "--grpc-port", str(grpc)]
    try:
        out = subprocess.run(
            script, env=env, capture_output=True, text=True, timeout=timeout_s, cwd=ROOT
        )
        run = Run(out.stdout.splitlines())
        if not run.done:
            log.seek(0)
            print(out.stdout[-4000:], out.stderr[-4000:], log.read()[-4000:], sep="\n")
        assert run.done, f"{example}: the steps did not finish (exit {out.returncode})"
        return run
    except subprocess.TimeoutExpired as exc:
        log.seek(0)
        print(exc.stdout, exc.stderr, log.read()[-4000:], sep="\n")
        raise AssertionError(f"{example}: not finished within {timeout_s} s") from None
    finally:
        stop_process(proc)
        log.close()


def _distance_m(lat: float, lon: float, lat2: float, lon2: float) -> float:
    dn = math.radians(lat2 - lat) * EARTH_RADIUS_M
    de = math.radians(lon2 - lon) * EARTH_RADIUS_M * math.cos(math.radians(lat))
    return math.hypot(dn, de)


def test_failure_injection_example_gps_off_after_goto_descends(mavsdk3):
    run = run_example(mavsdk3, "failure_injection", "--home", SITL_HOME)
    run.expect_steps(
        "health | set_param_int SYS_FAILURE_EN 1 | arm | takeoff | position | goto_location"
        " | inject SENSOR_GPS OFF | set_param_int SYS_FAILURE_EN 0"
    )
    assert not run.failed(), run.failed()
    injected = run.step("inject SENSOR_GPS OFF")["t"]
    before = run.between(run.step("goto_location")["t"], injected)
    assert max(s["position"][2] for s in before) > 12.0  # climbing to the goto's 20 m
    assert all(s["global_ok"] for s in before)
    after = run.between(injected + 3.0)
    assert after and not any(s["global_ok"] for s in after)  # no fix, as MAVSDK sees it
    assert {s["mode"] for s in run.between(injected + 4.0)} == {"LAND"}  # PX4 descends
    assert any("Failsafe: no position" in t for t in run.texts)
    assert after[-1]["landed"] in ("LANDING", "ON_GROUND")


def test_follow_me_example_follows_the_target_locations(mavsdk3):
    run = run_example(mavsdk3, "follow_me", "--home", SITL_HOME)
    target = " | follow_me.set_target_location"
    run.expect_steps(
        f"health | arm | follow_me.set_config | takeoff | follow_me.start{target * 3}"
        " | follow_me.stop | land"
    )
    assert not run.failed(), run.failed()
    started, stopped = run.step("follow_me.start")["t"], run.step("follow_me.stop")["t"]
    first_target = next(s["t"] for s in run.steps if s["step"] == "follow_me.set_target_location")
    following = run.between(started + 1.0, stopped - 0.5)
    assert following and {s["mode"] for s in following} == {"FOLLOW_ME"}
    assert all(s["landed"] == "IN_AIR" for s in following)
    last = WAYPOINTS[-1]
    at_first = run.between(first_target - 1.0, first_target)[-1]["position"]
    at_stop = run.between(stopped - 1.0, stopped)[-1]["position"]
    d0, d1 = _distance_m(*at_first[:2], *last), _distance_m(*at_stop[:2], *last)
    assert d0 > 50.0 and d1 < 0.5 * d0, (d0, d1)  # flew towards the targets
    # TARGET_GPS with the target at 480 m AMSL and 8 m above it: PX4's 1 m floor above home
    assert min(s["position"][2] for s in run.between(first_target + 3.0, stopped)) > 0.7
    assert {s["mode"] for s in run.between(stopped + 1.0, run.step("land")["t"] - 0.6)} == {"HOLD"}
    assert run.samples[-1]["mode"] == "LAND"


def test_geofence_example_with_its_zero_radius_circle_is_stored(mavsdk3):
    run = run_example(mavsdk3, "geofence", "--home", SITL_HOME)
    run.expect_steps("home | upload_geofence | download fence")
    assert not run.failed(), run.failed()
    fence = next(r["fence"] for r in run.records if "fence" in r)
    vertex, circle = 5001, 5003  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX / CIRCLE _INCLUSION
    assert [f["command"] for f in fence] == [vertex] * 4 + [circle]
    assert all(f["param1"] == 4 for f in fence[:4])  # four vertices in the polygon
    assert fence[4] == {"command": circle, "x": 0, "y": 0, "param1": 0.0}


def test_mission_example_on_a_far_world_is_refused_as_px4_refuses_it(mavsdk3):
    run = run_example(mavsdk3, "mission")  # open.toml's [home]: about 300 km from Zurich
    run.expect_steps(
        "set_return_to_launch_after_mission | upload_mission | health | arm | start_mission"
    )
    assert [s["step"] for s in run.failed()] == ["start_mission"]
    assert "DENIED" in run.step("start_mission")["error"]
    assert any("Mission rejected: First waypoint too far away" in t for t in run.texts)
    assert any("not possible: First waypoint too far away" in t for t in run.texts)
    assert all(s["landed"] == "ON_GROUND" for s in run.samples)
    assert all(s["mode"] != "MISSION" for s in run.samples)


def test_mission_example_at_px4_sitl_home_flies_returns_and_lands(mavsdk3):
    run = run_example(mavsdk3, "mission", "--home", SITL_HOME, timeout_s=240.0)
    run.expect_steps(
        "set_return_to_launch_after_mission | upload_mission | health | arm | start_mission"
        " | landed after the mission"
    )
    assert not run.failed(), run.failed()
    progress = [r["progress"] for r in run.records if "progress" in r]
    assert progress[-1] == [3, 3]
    flown = run.between(run.step("start_mission")["t"])
    assert max(s["position"][2] for s in flown) > 20.0  # the items' 25 m
    for lat, lon in WAYPOINTS:  # each item passed within 5 m
        assert min(_distance_m(*s["position"][:2], lat, lon) for s in flown) < 5.0
    assert "RETURN_TO_LAUNCH" in {s["mode"] for s in flown}
