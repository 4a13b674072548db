"""The quadrotor as a PyBullet rigid body: motor lag, per-rotor thrust, drag torques.

Forces are applied per rotor at the rotor positions (body frame), so roll and pitch
torques come from the physics, not from a shortcut. Rotor drag (yaw) torque, airframe
drag and rotational damping are applied in the world frame.
"""

from __future__ import annotations

import math

import pybullet as p

from .airframe import Airframe


class Quadrotor:
    """A quadrotor body in a PyBullet client, with four first-order motors."""

    def __init__(self, client: int, airframe: Airframe, physics_dt: float) -> None:
        self.client = client
        self.af = airframe
        self.dt = physics_dt
        self.kf = airframe.thrust_coefficient
        self.km = airframe.moment_coefficient
        self.positions = tuple((x, y, 0.0) for x, y in airframe.rotor_positions_m)
        self.spin = airframe.rotor_spin
        self.alpha_up = 1.0 - math.exp(-physics_dt / airframe.motor_tau_up_s)
        self.alpha_down = 1.0 - math.exp(-physics_dt / airframe.motor_tau_down_s)
        self.body = -1
        self.speeds = [0.0, 0.0, 0.0, 0.0]

    def spawn(self, position: tuple[float, float, float], yaw: float) -> int:
        """Create the body (after a resetSimulation) and return its id."""
        af, c = self.af, self.client
        hx, hy, hz = af.collision_half_extents_m
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[hx, hy, hz], physicsClientId=c)
        vis = p.createVisualShapeArray(
            shapeTypes=[p.GEOM_BOX, p.GEOM_BOX] + [p.GEOM_CYLINDER] * 4,
            halfExtents=[[hx, 0.02, 0.015], [0.02, hy, 0.015]] + [[0, 0, 0]] * 4,
            radii=[0, 0] + [0.12] * 4,
            lengths=[0, 0] + [0.01] * 4,
            rgbaColors=[[0.8, 0.1, 0.1, 1], [0.8, 0.1, 0.1, 1]] + [[0.2, 0.2, 0.2, 0.8]] * 4,
            visualFramePositions=[[0, 0, 0], [0, 0, 0]]
            + [[x, y, 0.03] for x, y, _ in self.positions],
            physicsClientId=c,
        )
        orn = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        self.body = p.createMultiBody(
            baseMass=af.mass_kg,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=position,
            baseOrientation=orn,
            physicsClientId=c,
        )
        p.changeDynamics(
            self.body,
            -1,
            localInertiaDiagonal=list(af.inertia_kgm2),
            linearDamping=0.0,
            angularDamping=0.0,
            lateralFriction=0.6,
            restitution=0.1,
            physicsClientId=c,
        )
        self.speeds = [0.0, 0.0, 0.0, 0.0]
        return self.body

    def set_rotor_speeds(self, speed: float) -> None:
        """Start the motors at a common speed (e.g. hover for an airborne start)."""
        self.speeds = [speed] * 4

    def apply(
        self,
        commands: tuple[float, float, float, float],
        rot: tuple[float, ...],
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        ang_vel: tuple[float, float, float],
    ) -> tuple[float, float]:
        """Advance the motors one step toward ``commands`` (rad/s) and apply the forces.

        Returns the sum of cubed rotor speeds and the power the airframe loses to drag
        (W), which the battery model turns into electrical power.
        """
        sp = self.speeds
        au, ad = self.alpha_up, self.alpha_down
        kf, km = self.kf, self.km
        body, c = self.body, self.client
        frame = p.LINK_FRAME
        yaw_torque = 0.0
        cubes = 0.0
        for i in range(4):
            w = sp[i]
            cmd = commands[i]
            w += (cmd - w) * (au if cmd > w else ad)
            sp[i] = w
            f = kf * w * w
            cubes += w * w * w
            yaw_torque -= self.spin[i] * km * f
            p.applyExternalForce(
                body, -1, (0.0, 0.0, f), self.positions[i], frame, physicsClientId=c
            )
        # airframe drag on the centre of mass, world frame
        vx, vy, vz = vel
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        k = self.af.drag_quadratic * speed + self.af.drag_linear
        drag_power = k * speed * speed
        if k > 0.0:
            p.applyExternalForce(
                body, -1, (-k * vx, -k * vy, -k * vz), pos, p.WORLD_FRAME, physicsClientId=c
            )
        # rotor drag torque about body z, plus rotational damping, in the world frame
        kd = self.af.drag_angular
        tx = rot[2] * yaw_torque - kd * ang_vel[0]
        ty = rot[5] * yaw_torque - kd * ang_vel[1]
        tz = rot[8] * yaw_torque - kd * ang_vel[2]
        p.applyExternalTorque(body, -1, (tx, ty, tz), p.WORLD_FRAME, physicsClientId=c)
        return cubes, drag_power
