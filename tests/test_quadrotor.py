"""The quadrotor's body wrench is the sum of its rotors, drag and damping.

``Quadrotor.apply`` applies one force at the centre of mass and one torque. Here the
same step is taken a second time with each rotor's thrust applied at its own
position in the body frame, as separate PyBullet forces, and the two bodies must
leave the step with the same velocities.
"""

from __future__ import annotations

import math

import pybullet as p
import pytest
from conftest import open_field

from uav_sar_sim.sim import Simulator


def _per_rotor(sim: Simulator, commands: tuple[float, ...]) -> None:
    """The reference: four rotor forces at their positions, drag, then the torques."""
    q, af, c, body = sim.quad, sim.airframe, sim.client, sim.body
    yaw_torque = 0.0
    for i, cmd in enumerate(commands):
        w = q.speeds[i]
        w += (cmd - w) * (q.alpha_up if cmd > w else q.alpha_down)
        q.speeds[i] = w
        f = af.thrust_coefficient * w * w
        yaw_torque -= af.rotor_spin[i] * af.moment_coefficient * f
        x, y = af.rotor_positions_m[i]
        p.applyExternalForce(body, -1, (0.0, 0.0, f), (x, y, 0.0), p.LINK_FRAME, physicsClientId=c)
    vx, vy, vz = sim.vel
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    k = af.drag_quadratic * speed + af.drag_linear
    p.applyExternalForce(body, -1, (-k * vx, -k * vy, -k * vz), sim.pos, p.WORLD_FRAME, c)
    rot, w = sim.rot, sim.ang_vel
    kd = af.drag_angular
    torque = tuple(rot[3 * i + 2] * yaw_torque - kd * w[i] for i in range(3))
    p.applyExternalTorque(body, -1, torque, p.WORLD_FRAME, physicsClientId=c)


def _tumbling(seed: int) -> Simulator:
    sim = Simulator(open_field(), seed=seed)
    orn = p.getQuaternionFromEuler([0.3, -0.2, 1.1])
    p.resetBasePositionAndOrientation(sim.body, (0.0, 0.0, 10.0), orn, sim.client)
    p.resetBaseVelocity(sim.body, (4.0, -2.0, 1.0), (0.5, -0.8, 1.2), sim.client)
    sim._read_body()
    sim.quad.set_rotor_speeds(sim.airframe.hover_rotor_speed)
    return sim


@pytest.mark.parametrize("commands", [(400.0, 700.0, 550.0, 820.0), (900.0, 120.0, 300.0, 0.0)])
def test_one_wrench_moves_the_body_as_four_rotor_forces_do(commands) -> None:
    a, b = _tumbling(1), _tumbling(1)
    a.quad.apply(commands, a.rot, a.pos, a.vel, a.ang_vel)
    _per_rotor(b, commands)
    for sim in (a, b):
        p.stepSimulation(sim.client)
        sim._read_body()
    assert a.quad.speeds == b.quad.speeds
    moved = max(abs(u - v) for u, v in zip(a.ang_vel, (0.5, -0.8, 1.2), strict=True))
    assert moved > 0.01  # the rotors' torques acted
    for got, want in ((a.vel, b.vel), (a.ang_vel, b.ang_vel), (a.pos, b.pos)):
        assert got == pytest.approx(want, abs=1e-12)
    a.close()
    b.close()
