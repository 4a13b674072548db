"""The simulator's API and events: determinism, collisions, arrival, survivor, battery."""

from __future__ import annotations

import dataclasses
import math

import pytest
from conftest import open_field

from uav_sar_sim.events import EventKind
from uav_sar_sim.mission import load_mission
from uav_sar_sim.sim import Simulator
from uav_sar_sim.state import Setpoint


def _kinds(states) -> list[EventKind]:
    return [e.kind for s in states for e in s.events]


def _fly_towards(sim: Simulator, target: tuple[float, float], speed: float, steps: int):
    out = []
    for _ in range(steps):
        x, y, _ = sim.state.position
        d = math.hypot(target[0] - x, target[1] - y) + 1e-9
        a = math.atan2(target[1] - y, target[0] - x)
        v = min(speed, d)
        sim.set_setpoint(Setpoint.velocity(v * math.cos(a), v * math.sin(a), 10.0, a))
        out.append(sim.step())
    return out


def _trajectory(sim: Simulator, seed: int) -> list[tuple]:
    sim.reset(seed=seed)
    traj = []
    for k in range(60):
        a = 0.05 * k
        sim.set_setpoint(Setpoint.velocity(8 * math.cos(a), 8 * math.sin(a), 10.0, a))
        st = sim.step()
        traj.append(st.position + st.velocity + st.quaternion + st.lidar.ranges_m)
    return traj


def test_same_seed_identical_trajectory_even_after_other_episodes() -> None:
    a = Simulator("train", seed=0)
    first = _trajectory(a, 42)
    _trajectory(a, 7)  # an unrelated episode in between
    again = _trajectory(a, 42)
    b = Simulator("train", seed=99)
    other_process_like = _trajectory(b, 42)
    assert first == again == other_process_like
    assert _trajectory(b, 43) != first
    a.close()
    b.close()


def test_reset_without_seed_follows_the_simulators_sequence() -> None:
    a, b = Simulator("train", seed=5), Simulator("train", seed=5)
    assert [a.reset().position for _ in range(3)] == [b.reset().position for _ in range(3)]
    a.close()
    b.close()


def test_step_is_substeps_of_step_physics() -> None:
    a, b = Simulator("e2", seed=1), Simulator("e2", seed=1)
    sp = Setpoint.velocity(3.0, -2.0, 10.0, 0.3)
    a.set_setpoint(sp)
    b.set_setpoint(sp)
    for _ in range(5):
        sa = a.step()
        for _ in range(b.substeps):
            b.step_physics()
    assert sa.position == b.state.position and b.control_step == 5
    assert math.isclose(sa.time_s, 0.5)
    a.close()
    b.close()


def test_collision_with_a_cylinder_is_reported() -> None:
    sim = Simulator("e2", seed=2)
    x, y, _ = sim.state.position
    cx, cy, _ = min(sim.layout.cylinders, key=lambda c: math.hypot(c[0] - x, c[1] - y) - c[2])
    states = _fly_towards(sim, (cx, cy), 8.0, 400)
    kinds = _kinds(states)
    assert EventKind.COLLISION in kinds
    ev = next(e for s in states for e in s.events if e.kind is EventKind.COLLISION)
    assert "cylinder" in ev.detail and ev.kind.terminal
    sim.close()


def test_ground_crash_vs_gentle_landing() -> None:
    sim = Simulator(open_field(), seed=4)
    sim.disarm()
    states = [sim.step() for _ in range(40)]
    assert EventKind.COLLISION in _kinds(states)
    sim.reset(seed=4)
    x, y, _ = sim.state.position
    sim.set_setpoint(Setpoint(x=x, y=y, vz=-1.0, yaw=sim.layout.start_yaw))
    states = [sim.step() for _ in range(150)]
    kinds = _kinds(states)
    assert EventKind.LANDED in kinds and EventKind.COLLISION not in kinds
    assert states[-1].on_ground
    sim.close()


def test_takeoff_from_the_ground() -> None:
    sim = Simulator(open_field(), seed=4)
    st = sim.reset(seed=4, airborne=False)
    assert not st.armed and st.on_ground and st.position[2] < 0.1
    x, y, _ = st.position
    sim.arm()
    sim.set_setpoint(Setpoint.position(x, y, 10.0, sim.layout.start_yaw))
    states = [sim.step() for _ in range(120)]
    assert EventKind.TAKEN_OFF in _kinds(states)
    assert abs(states[-1].position[2] - 10.0) < 0.3
    sim.close()


def test_arrival_needs_proximity_and_low_speed() -> None:
    sim = Simulator(open_field("e1"), seed=6)
    target = sim.layout.survivor
    # fast fly-through: no arrival
    sx, sy = target
    x, y, _ = sim.state.position
    a = math.atan2(sy - y, sx - x)
    far = (sx + 60 * math.cos(a), sy + 60 * math.sin(a))
    fast = _fly_towards(sim, far, 12.0, 200)
    passed = min(math.hypot(s.position[0] - sx, s.position[1] - sy) for s in fast)
    assert passed < 3.0 and EventKind.ARRIVAL not in _kinds(fast)
    sim.reset(seed=6)
    slow = _fly_towards(sim, target, 2.5, 900)
    assert EventKind.ARRIVAL in _kinds(slow)
    st = next(s for s in slow if any(e.kind is EventKind.ARRIVAL for e in s.events))
    assert math.hypot(st.position[0] - sx, st.position[1] - sy) <= 3.5
    sim.close()


def test_survivor_flees_and_mission_fails_when_buzzed_fast() -> None:
    sim = Simulator(open_field("e2"), seed=8)
    sx, sy = sim.layout.survivor
    states = _fly_towards(sim, (sx, sy), 22.0, 200)
    kinds = _kinds(states)
    assert EventKind.HUMAN_FAILURE in kinds
    sim.reset(seed=8)
    # approach at 16 m/s (flee band, below the 20 m/s failure speed)
    states = _fly_towards(sim, (sx, sy), 16.0, 150)
    kinds = _kinds(states)
    assert EventKind.SURVIVOR_FLEEING in kinds
    moved = max(s.survivor.drift_m for s in states)
    assert moved > 1.0
    assert math.dist(sim.survivor.position, (sx, sy)) == pytest.approx(sim.survivor.drift_m)
    sim.close()


def test_e1_survivor_never_reacts() -> None:
    sim = Simulator(open_field("e1"), seed=8)
    sx, sy = sim.layout.survivor
    states = _fly_towards(sim, (sx, sy), 22.0, 200)
    kinds = _kinds(states)
    assert EventKind.HUMAN_FAILURE not in kinds and EventKind.SURVIVOR_FLEEING not in kinds
    assert sim.survivor.position == (sx, sy)
    sim.close()


def test_battery_drains_with_speed_and_reports_empty(tmp_path) -> None:
    sim = Simulator(open_field(), seed=1)
    hover = [sim.step().battery.power_w for _ in range(30)][-1]
    yaw = sim.layout.start_yaw
    sim.set_setpoint(Setpoint.velocity(22 * math.cos(yaw), 22 * math.sin(yaw), 10.0, yaw))
    fast = [sim.step().battery.power_w for _ in range(80)][-1]
    assert 100.0 < hover < 250.0
    assert fast > 2.0 * hover  # tilt, thrust and drag power at full speed
    st = sim.state
    assert 0.0 < st.battery.remaining < sim.layout.start_battery
    assert st.battery.voltage_v < 12.6 and st.battery.current_a > 5.0
    # a nearly empty pack runs out in flight
    m = open_field()
    m = dataclasses.replace(m, uav=dataclasses.replace(m.uav, start_battery=(0.002, 0.002)))
    sim2 = Simulator(m, seed=1)
    states = [sim2.step() for _ in range(100)]
    assert EventKind.BATTERY_EMPTY in _kinds(states)
    assert states[-1].battery.remaining == 0.0
    sim.close()
    sim2.close()


def test_out_of_area_is_reported() -> None:
    sim = Simulator(open_field(), seed=2)
    x, y, _ = sim.state.position
    states = _fly_towards(sim, (x + 400.0, y), 22.0, 250)
    assert EventKind.OUT_OF_AREA in _kinds(states)
    sim.close()


def test_bad_setpoints_are_refused() -> None:
    sim = Simulator("e2", seed=0)
    before = sim.setpoint
    for bad in (Setpoint(vx=math.inf), Setpoint(z=-math.inf), Setpoint(yaw="north")):
        with pytest.raises(ValueError, match="setpoint"):
            sim.set_setpoint(bad)
    assert sim.setpoint == before
    sim.close()


def test_reset_with_another_mission() -> None:
    sim = Simulator("train", seed=0)
    assert len(sim.layout.cylinders) == 12
    sim.reset(seed=0, mission=load_mission("e3"))
    assert len(sim.layout.cylinders) == 15 and sim.mission.name == "e3"
    sim.close()
