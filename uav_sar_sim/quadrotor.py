"""The quadrotor as a PyBullet rigid body: motor lag, per-rotor thrust, drag torques.

Each rotor's thrust acts at its position in the body frame, so roll and pitch torques
come from the rotor layout, not from a shortcut; each rotor's drag torque acts about
the body z axis. The rotors, the airframe drag and the rotational damping are summed
into the equivalent wrench about the centre of mass and applied in the world frame.
"""

from __future__ import annotations

import math

import pybullet as p

from .airframe import Airframe

_apply_force = p.applyExternalForce
_apply_torque = p.applyExternalTorque
_WORLD = p.WORLD_FRAME

# the body's look (visual only) and its contact with the ground and obstacles
ARM_HALF_WIDTH_M = 0.02
ARM_HALF_HEIGHT_M = 0.015
PROP_DISC_RADIUS_M = 0.12
PROP_DISC_THICKNESS_M = 0.01
PROP_DISC_HEIGHT_M = 0.03
ARM_RGBA = [0.8, 0.1, 0.1, 1]
PROP_RGBA = [0.2, 0.2, 0.2, 0.8]
LATERAL_FRICTION = 0.6
RESTITUTION = 0.1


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
        self._rx = tuple(x for x, _ in airframe.rotor_positions_m)
        self._ry = tuple(y for _, y in airframe.rotor_positions_m)
        self._yaw = tuple(-s * self.km for s in airframe.rotor_spin)
        self._drag_q = airframe.drag_quadratic
        self._drag_l = airframe.drag_linear
        self._drag_ang = airframe.drag_angular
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
            halfExtents=[
                [hx, ARM_HALF_WIDTH_M, ARM_HALF_HEIGHT_M],
                [ARM_HALF_WIDTH_M, hy, ARM_HALF_HEIGHT_M],
            ]
            + [[0, 0, 0]] * 4,
            radii=[0, 0] + [PROP_DISC_RADIUS_M] * 4,
            lengths=[0, 0] + [PROP_DISC_THICKNESS_M] * 4,
            rgbaColors=[ARM_RGBA, ARM_RGBA] + [PROP_RGBA] * 4,
            visualFramePositions=[[0, 0, 0], [0, 0, 0]]
            + [[x, y, PROP_DISC_HEIGHT_M] for x, y, _ in self.positions],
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
            lateralFriction=LATERAL_FRICTION,
            restitution=RESTITUTION,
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

        The four rotor thrusts and drag torques, the airframe drag and the rotational
        damping are summed into one force at the centre of mass and one torque, both in
        the world frame: the same wrench as a force at each rotor, in two calls into
        PyBullet instead of six. Returns the sum of cubed rotor speeds and the power the
        airframe loses to drag (W), which the battery model turns into electrical power.
        """
        sp = self.speeds
        au, ad = self.alpha_up, self.alpha_down
        kf = self.kf
        c0, c1, c2, c3 = commands
        w0, w1, w2, w3 = sp
        w0 += (c0 - w0) * (au if c0 > w0 else ad)
        w1 += (c1 - w1) * (au if c1 > w1 else ad)
        w2 += (c2 - w2) * (au if c2 > w2 else ad)
        w3 += (c3 - w3) * (au if c3 > w3 else ad)
        sp[0], sp[1], sp[2], sp[3] = w0, w1, w2, w3
        f0, f1, f2, f3 = kf * w0 * w0, kf * w1 * w1, kf * w2 * w2, kf * w3 * w3
        cubes = w0 * w0 * w0 + w1 * w1 * w1 + w2 * w2 * w2 + w3 * w3 * w3
        # body-frame torque of the rotors: r_i x (0, 0, f_i), and their drag torques
        y0, y1, y2, y3 = self._ry
        x0, x1, x2, x3 = self._rx
        s0, s1, s2, s3 = self._yaw
        tbx = y0 * f0 + y1 * f1 + y2 * f2 + y3 * f3
        tby = -(x0 * f0 + x1 * f1 + x2 * f2 + x3 * f3)
        tbz = s0 * f0 + s1 * f1 + s2 * f2 + s3 * f3
        thrust = f0 + f1 + f2 + f3
        # airframe drag on the centre of mass, world frame
        vx, vy, vz = vel
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        k = self._drag_q * speed + self._drag_l
        drag_power = k * speed * speed
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = rot
        force = (r2 * thrust - k * vx, r5 * thrust - k * vy, r8 * thrust - k * vz)
        kd = self._drag_ang
        wx, wy, wz = ang_vel
        torque = (
            r0 * tbx + r1 * tby + r2 * tbz - kd * wx,
            r3 * tbx + r4 * tby + r5 * tbz - kd * wy,
            r6 * tbx + r7 * tby + r8 * tbz - kd * wz,
        )
        body, c = self.body, self.client
        _apply_force(body, -1, force, pos, _WORLD, c)
        _apply_torque(body, -1, torque, _WORLD, c)
        return cubes, drag_power
