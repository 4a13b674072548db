"""Closed-loop behaviour of the cascade on the PyBullet quadrotor."""

from __future__ import annotations

import math

import pytest
from conftest import open_field

from uav_sar_sim.probes.response import record, step_metrics
from uav_sar_sim.sim import Simulator
from uav_sar_sim.state import Setpoint


@pytest.fixture
def sim():
    s = Simulator(open_field(), seed=3)
    yield s
    s.close()


def _heading_velocity(sim: Simulator, speed: float) -> Setpoint:
    yaw = sim.layout.start_yaw
    return Setpoint.velocity(speed * math.cos(yaw), speed * math.sin(yaw), 10.0, yaw)


def test_hover_holds_position(sim: Simulator) -> None:
    x0, y0, z0 = sim.state.position
    t, z = record(
        sim, Setpoint.hold(x0, y0, z0, sim.layout.start_yaw), 10.0, lambda s: s.position[2]
    )
    st = sim.state
    assert max(abs(v - 10.0) for v in z) < 0.05
    assert math.hypot(st.position[0] - x0, st.position[1] - y0) < 0.05
    assert st.speed < 0.05


@pytest.mark.parametrize(
    ("speed", "max_rise", "max_overshoot", "max_settle"),
    [(5.0, 1.5, 10.0, 5.0), (10.0, 2.0, 10.0, 4.0), (22.0, 6.0, 5.0, 8.0)],
)
def test_velocity_step_response(sim, speed, max_rise, max_overshoot, max_settle) -> None:
    t, v = record(sim, _heading_velocity(sim, speed), 14.0, lambda s: s.horizontal_speed)
    r = step_metrics(t, v, 0.0, speed)
    assert 0.3 < r.rise_time_s <= max_rise
    assert r.overshoot_pct <= max_overshoot
    assert r.settling_time_s <= max_settle
    assert r.steady_error < 0.03 * speed


def test_speed_is_capped_at_22(sim: Simulator) -> None:
    t, v = record(sim, _heading_velocity(sim, 40.0), 14.0, lambda s: s.horizontal_speed)
    assert max(v) <= 22.0 * 1.01
    assert abs(sum(v[-10:]) / 10 - 22.0) < 0.2


def test_tilt_limit(sim: Simulator) -> None:
    limit = sim.airframe.max_tilt_rad
    t, tilt = record(
        sim,
        _heading_velocity(sim, 22.0),
        4.0,
        lambda s: math.acos(max(-1.0, min(1.0, math.cos(s.euler[0]) * math.cos(s.euler[1])))),
    )
    assert max(tilt) <= limit + math.radians(3.0)
    assert max(tilt) > 0.5 * limit  # the limit was actually reached for


def test_altitude_hold_in_steady_flight_and_turns(sim: Simulator) -> None:
    record(sim, _heading_velocity(sim, 22.0), 8.0, lambda s: 0.0)  # reach cruise
    zs: list[float] = []
    yaw = sim.layout.start_yaw
    for k in range(6):  # cruise, then hard 90-degree turns at full speed
        a = yaw + k * math.pi / 2
        _, z = record(
            sim,
            Setpoint.velocity(22 * math.cos(a), 22 * math.sin(a), 10.0, a),
            5.0,
            lambda s: s.position[2],
        )
        zs += z
    assert max(abs(z - 10.0) for z in zs) < 0.5


def test_altitude_and_yaw_steps(sim: Simulator) -> None:
    x, y, _ = sim.state.position
    yaw = sim.layout.start_yaw
    t, z = record(sim, Setpoint.position(x, y, 15.0, yaw), 8.0, lambda s: s.position[2])
    r = step_metrics(t, z, 10.0, 15.0)
    assert r.overshoot_pct < 10 and r.steady_error < 0.05 and r.rise_time_s < 3.0
    target = math.atan2(math.sin(yaw + 1.5), math.cos(yaw + 1.5))
    t, psi = record(sim, Setpoint.position(x, y, 15.0, target), 5.0, lambda s: s.euler[2])
    unwrapped = [yaw + math.atan2(math.sin(p - yaw), math.cos(p - yaw)) for p in psi]
    r = step_metrics(t, unwrapped, yaw, yaw + 1.5)
    assert r.rise_time_s < 1.5 and r.overshoot_pct < 10 and r.steady_error < 0.02


def test_disarmed_vehicle_falls(sim: Simulator) -> None:
    sim.disarm()
    for _ in range(5):
        st = sim.step()
    assert st.velocity[2] < -3.0
    assert max(st.rotor_speeds) < 200.0
