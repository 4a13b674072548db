"""The MAVLink client against the simulator in another process: real-time and lockstep
flights, both autopilot flavours, refusals, world control and a scripted agent."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from agents.fly.scripted_policy import ScriptedPolicy
from agents.link.mavlink_client import CommandRejected, MavlinkClient, VelocitySetpoint
from agents.link.mavlink_modes import Autopilot
from agents.link.vehicle_telemetry import MSG_ATTITUDE
from agents.sim.sim_process import SimProcess
from agents.sim.sim_world import SimWorldControl
from uav_sar_sim.mavlink import start_in_process

MAV_CMD_MISSION_START = 300

REPO = Path(__file__).resolve().parent.parent


@contextmanager
def vehicle_process(**kw) -> Iterator[tuple[MavlinkClient, SimProcess]]:
    """The simulator as a child process and a connected client; both gone afterwards."""
    client = MavlinkClient("udpin:127.0.0.1:0", lockstep=kw.get("lockstep", True))
    sim = SimProcess(client.local_address[1], **kw)
    try:
        sim.start()
        client.connect(timeout_s=30.0)
        yield client, sim
    finally:
        client.close()
        code = sim.stop()
        assert code is not None and not sim.running()


def _clear_goal(t, distance_m: float) -> tuple[float, float]:
    """A point ``distance_m`` away along a bearing whose lidar beams and neighbours see nothing."""
    r = t.lidar_ranges_m
    n = len(r)
    clear = [
        i for i in range(n) if all(math.isinf(r[(i + k) % n]) for k in (-3, -2, -1, 0, 1, 2, 3))
    ]
    assert clear, "no clear direction in the lidar scan"
    b = t.lidar_bearings_ned()[clear[0]]
    return t.position_ned[0] + distance_m * math.cos(b), t.position_ned[1] + distance_m * math.sin(
        b
    )


def _toward(t, goal_ne: tuple[float, float], alt_m: float, vmax: float = 4.0) -> VelocitySetpoint:
    dn = goal_ne[0] - t.position_ned[0]
    de = goal_ne[1] - t.position_ned[1]
    d = math.hypot(dn, de)
    v = min(vmax, 0.8 * d)
    k = v / d if d > 1e-6 else 0.0
    vd = max(-2.0, min(2.0, -alt_m - t.position_ned[2]))
    return VelocitySetpoint(dn * k, de * k, vd, t.yaw)


@pytest.mark.timeout(120)
def test_px4_realtime_flight_hold_on_setpoint_loss_land_disarm():
    with vehicle_process(mission="e1", seed=2, lockstep=False) as (c, _):
        assert c.autopilot is Autopilot.PX4 and c.target_component == 1
        results = c.request_default_streams()
        assert results[MSG_ATTITUDE] == "MAV_RESULT_ACCEPTED"
        c.poll(0.3)
        t = c.telemetry
        assert t.survivor_known and math.isfinite(t.origin_lat_deg)
        assert t.on_ground and not t.armed and t.mode == "AUTO.LOITER"
        c.arm()
        c.takeoff(5.0, timeout_s=30.0)
        t = c.telemetry
        assert t.in_air and t.altitude_m > 4.4
        goal = _clear_goal(t, 10.0)
        c.start_offboard(VelocitySetpoint(0.0, 0.0, 0.0, t.yaw))
        c.wait_until(lambda t: c.in_mode("OFFBOARD"), 3.0, "OFFBOARD")
        for _ in range(150):
            t = c.step(_toward(t, goal, 5.0))
            if math.hypot(goal[0] - t.position_ned[0], goal[1] - t.position_ned[1]) < 0.5:
                break
        assert math.hypot(goal[0] - t.position_ned[0], goal[1] - t.position_ned[1]) < 0.5
        assert abs(t.altitude_m - 5.0) < 0.5
        c.wait_until(lambda t: c.in_mode("HOLD"), 5.0, "HOLD after setpoint loss")
        assert any("setpoints lost" in text for _, text in c.statustexts)
        c.land(timeout_s=40.0)
        assert c.telemetry.on_ground
        c.disarm()
        c.wait_until(lambda t: not t.armed, 3.0, "disarmed")


@pytest.mark.timeout(60)
def test_ardupilot_flavour_guided_takeoff_flight_land():
    with vehicle_process(mission="e1", seed=3, autopilot="ardupilot") as (c, _):
        assert c.autopilot is Autopilot.ARDUPILOT
        hover = VelocitySetpoint(0.0, 0.0, 0.0, c.telemetry.yaw)
        c.takeoff(8.0)
        t = c.telemetry
        assert c.in_mode("GUIDED") and t.armed and t.altitude_m > 7.4
        goal = _clear_goal(t, 8.0)
        c.start_offboard(hover)
        for _ in range(100):
            t = c.step(_toward(t, goal, 8.0))
        assert math.hypot(goal[0] - t.position_ned[0], goal[1] - t.position_ned[1]) < 0.5
        c.land()
        c.wait_until(lambda t: not t.armed, 5.0, "disarm on touchdown")


def _scripted_episode(c: MavlinkClient, steps: int) -> list:
    """Arm, take off, OFFBOARD, then the scripted policy: every frame's snapshot."""
    frames = []
    hover = VelocitySetpoint(0.0, 0.0, 0.0, c.telemetry.yaw)

    def tick() -> None:
        frames.append(c.step(hover))

    c.arm()
    c.takeoff(10.0, tick=tick)
    c.start_offboard(hover)
    policy = ScriptedPolicy()
    t = c.telemetry
    for _ in range(steps):
        t = c.step(policy(t))
        frames.append(t)
    return frames


@pytest.mark.timeout(120)
def test_lockstep_is_deterministic_and_memory_link_matches_udp():
    runs = []
    for _ in range(2):
        with vehicle_process(mission="e2", seed=11) as (c, _):
            runs.append(_scripted_episode(c, 80))
    vehicle, endpoint = start_in_process("e2", 11, lockstep=True, autopilot="px4")
    try:
        c = MavlinkClient(endpoint, lockstep=True)
        c.connect(timeout_s=5.0)
        memory = _scripted_episode(c, 80)
        c.close()
    finally:
        vehicle.close()
    assert len(runs[0]) > 100
    assert runs[0] == runs[1]
    assert [f.position_ned for f in memory] == [f.position_ned for f in runs[0]]
    assert [f.velocity_ned for f in memory] == [f.velocity_ned for f in runs[0]]
    assert memory == runs[0]
    assert runs[0][-1].time_s > runs[0][0].time_s


@pytest.mark.timeout(60)
def test_vehicle_refusals_raise_named_errors():
    with vehicle_process(mission="e1", seed=0) as (c, _):
        with pytest.raises(
            CommandRejected, match="MAV_CMD_MISSION_START rejected: MAV_RESULT_DENIED"
        ):
            c.command_long(MAV_CMD_MISSION_START)
        with pytest.raises(CommandRejected) as err:
            c.takeoff(1000.0, wait=False)  # above the 500 m ceiling
        assert err.value.result_name == "MAV_RESULT_DENIED"
        assert "MAV_CMD_NAV_TAKEOFF" in str(err.value)
        with pytest.raises(CommandRejected, match="MAV_CMD_DO_SET_MODE.*no setpoints"):
            c.set_mode("OFFBOARD")


@pytest.mark.timeout(60)
def test_world_control_reset_step_events():
    with vehicle_process(mission="e2", seed=0) as (c, _):
        world = SimWorldControl(c)
        t = world.reset(seed=5, airborne=True, offboard=True)
        assert t.armed and t.altitude_m == pytest.approx(10.0, abs=0.2)
        assert [e.name for e in world.pop_events()] == ["reset"]
        assert world.status()["seed"] == 5
        t1 = world.step(3)
        assert t1.time_s == pytest.approx(t.time_s + 0.3)
        t2 = world.reset(seed=5, airborne=True, offboard=True)
        assert t2.position_ned == t.position_ned
        assert t2.survivor_position_ned == t.survivor_position_ned
        assert c.in_mode("OFFBOARD")


@pytest.mark.timeout(120)
def test_scripted_agent_reaches_survivor_in_lockstep():
    out = subprocess.run(
        [sys.executable, str(REPO / "tools" / "fly_mission.py"), "--mission", "e2", "--seed", "0"],
        capture_output=True,
        text=True,
        timeout=100,
        cwd=REPO,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["outcome"] == "arrival", result
    assert result["final_distance_m"] < 3.5
    assert 0 < result["path_length_m"] < 300 and result["flight_time_s"] > 0
    assert Path(result["log"]).is_file()
