"""``uav-sar-agent fly`` under injected failures: real processes on loopback, in real time.

A plain PX4-flavoured vehicle (no world control), ``fly`` as a subprocess, and a ground
tool on a second link that sets SYS_FAILURE_EN and sends MAV_CMD_INJECT_FAILURE one
second after ``fly`` entered OFFBOARD (``tools/fly_faults.py``). Each checks what the
operator is told, the exit status, and what the vehicle did on the ground link.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_tool

ROOT = Path(__file__).resolve().parents[1]
POLICY = str(ROOT / "tests" / "data" / "flight_policy.pt")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def _fly(tmp_path: Path, kind: str, seed: int = 0) -> tuple[dict, str]:
    tool = load_tool("fly_faults")
    run = tool.fly_once(POLICY, kind, seed, inject_after_s=1.0, watch_after_s=8.0, log_dir=tmp_path)
    assert run["inject_ack"] == "MAV_RESULT_ACCEPTED", run["ground_timeline"]
    return run, "\n".join(run["fly_lines"])


def _said_within(run: dict, text: str, seconds: float) -> bool:
    """Whether fly said ``text`` within ``seconds`` of the injection."""
    for line in run["fly_lines"]:
        if text in line:
            return float(line.split()[0]) - run["injected_s"] <= seconds
    return False


def _modes_after_injection(run: dict) -> list[str]:
    after = run["injected_s"]
    return [e["mode"] for e in run["ground_timeline"] if "mode" in e and e["t"] >= after]


def test_a_stopped_motor_is_said_and_landed_with_exit_1(tmp_path):
    run, text = _fly(tmp_path, "motor_off")
    assert run["fly_exit"] == 1, text
    assert "err: fly: vehicle: Motor failure: motor 1 off" in text
    assert _said_within(run, "motor outputs reported unhealthy (SYS_STATUS): landing in place", 3.0)
    assert "AUTO.LAND" in _modes_after_injection(run), run["ground_timeline"]
    assert "holding (AUTO.LOITER)" not in text  # no claim of a hold on a falling vehicle


def test_a_gps_loss_is_named_not_taken_for_an_arrival(tmp_path):
    run, text = _fly(tmp_path, "gps_off")
    assert run["fly_exit"] == 1, text
    assert "fly: vehicle: GPS lost: no position fix" in text
    assert _said_within(run, "GPS reported unhealthy (SYS_STATUS): landing in place", 3.0)
    assert "arrived" not in text and "arrival" not in run["events"]
    assert _modes_after_injection(run)[0] == "AUTO.LAND", run["ground_timeline"]


def test_a_stuck_gps_is_caught_as_a_frozen_position_before_a_crash(tmp_path):
    run, text = _fly(tmp_path, "gps_stuck")
    assert run["fly_exit"] == 1, text
    assert _said_within(run, "position frozen: LOCAL_POSITION_NED unchanged for 1.", 3.0), text
    assert "(a stuck GPS?): landing in place" in text
    assert "collision" not in run["events"], run["events"]
    assert "AUTO.LAND" in _modes_after_injection(run)


def test_a_critical_battery_stops_the_policy_and_lands(tmp_path):
    run, text = _fly(tmp_path, "battery_drop")
    assert run["fly_exit"] == 1, text
    assert "fly: vehicle: Critical battery level!" in text
    assert _said_within(run, "battery at its critical level (6%, BATTERY_STATUS)", 3.0), text
    assert "AUTO.LAND" in _modes_after_injection(run)


def test_a_stuck_lidar_is_caught_as_a_frozen_scan_and_held(tmp_path):
    # seed 1: cylinders within the lidar's 30 m all along (on seed 0 the scan that
    # sticks sees nothing, which no check can tell from open ground)
    run, text = _fly(tmp_path, "lidar_stuck", seed=1)
    assert run["fly_exit"] == 1, text
    assert _said_within(run, "range sensor frozen: OBSTACLE_DISTANCE unchanged for 1.", 3.0), text
    assert "(a stuck lidar?): holding (AUTO.LOITER)" in text
    assert run["vehicle_end"] == "holding (AUTO.LOITER)", run["ground_timeline"]


def test_a_lost_link_ends_with_the_vehicles_failsafe_named(tmp_path):
    run, text = _fly(tmp_path, "link_loss")
    assert run["fly_exit"] == 3, text
    assert _said_within(
        run,
        "the vehicle left OFFBOARD (now AUTO.LOITER; the vehicle said: "
        "Failsafe: offboard setpoints lost, holding position): the agent stops",
        4.0,
    ), text
    assert run["vehicle_end"] == "holding (AUTO.LOITER)", run["ground_timeline"]
