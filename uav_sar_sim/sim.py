"""The simulator's in-process API: build a world, reset episodes, step the physics.

No MAVLink here: the MAVLink vehicle sits on this API. See docs/SIM_API.md.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pybullet as p

from .battery import Battery
from .camera import Camera
from .clearance import Clearance
from .controller import MulticopterController
from .events import Event, EventKind
from .layout import WorldLayout, generate_layout
from .lidar import Lidar
from .mission import Mission, load_mission
from .quadrotor import Quadrotor
from .state import AttitudeTarget, Setpoint, VehicleState
from .survivor import HumanProfile, Survivor, load_profiles
from .tomlconfig import ConfigError, missions_dir
from .world import SURVIVOR_HEIGHT_M, SURVIVOR_RADIUS_M, Scene, build_scene, move_survivor

_get_pose = p.getBasePositionAndOrientation
_get_velocity = p.getBaseVelocity
_to_matrix = p.getMatrixFromQuaternion
_step_simulation = p.stepSimulation
_get_contacts = p.getContactPoints

GRAVITY = 9.81
HARD_LANDING_MPS = 2.0  # vertical speed above which touching the ground is a crash
GROUND_SLIDE_MPS = 1.5  # horizontal speed above which touching the ground is a crash


def _body_rates(rot: tuple[float, ...], ang: tuple[float, float, float]) -> tuple[float, ...]:
    """World-frame angular velocity -> body rates (R^T w), R row-major as PyBullet gives it."""
    wx, wy, wz = ang
    return (
        rot[0] * wx + rot[3] * wy + rot[6] * wz,
        rot[1] * wx + rot[4] * wy + rot[7] * wz,
        rot[2] * wx + rot[5] * wy + rot[8] * wz,
    )


def mission_profile(mission: Mission) -> HumanProfile:
    """The survivor profile the mission's ``[human] profile`` names, from the missions
    folder's humans.toml; ConfigError naming the file when it is not there."""
    path = missions_dir() / "humans.toml"
    profiles = load_profiles(path)
    name = mission.human.profile
    if name not in profiles:
        raise ConfigError(
            f"{mission.path}: [human] profile {name!r} is not in {path} "
            f"(known: {', '.join(sorted(profiles))})"
        )
    return profiles[name]


class Simulator:
    """One quadrotor, a cylinder world and a survivor in a PyBullet client."""

    def __init__(self, mission: Mission | str, seed: int = 0, gui: bool = False) -> None:
        self.mission = mission if isinstance(mission, Mission) else load_mission(mission)
        if gui and not os.environ.get("DISPLAY"):
            raise RuntimeError("--gui needs a display (DISPLAY is not set); run headless instead")
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not connect to PyBullet")
        self.gui = gui
        # skip PyBullet's contact query while nothing is within reach (uav_sar_sim/
        # clearance.py); set False when bodies of your own are added to the client
        self.contact_prefilter = True
        self._seeds = np.random.default_rng(seed)
        self.seed = seed
        self._configure(self.mission)
        self.reset(seed=seed)

    # -- construction ---------------------------------------------------------------
    def _configure(self, mission: Mission) -> None:
        self.mission = mission
        self.physics_hz = mission.sim.physics_hz
        self.physics_dt_s = 1.0 / self.physics_hz
        self.control_period_s = 1.0 / mission.sim.control_hz
        self.substeps = mission.sim.substeps
        af = mission.uav.airframe
        self.airframe = af
        self.quad = Quadrotor(self.client, af, self.physics_dt_s)
        self._outer_every = mission.sim.physics_hz // mission.sim.position_loop_hz
        self.controller = MulticopterController(
            af, mission.uav.max_speed_mps, outer_ratio=self._outer_every
        )
        self.battery = Battery(af)
        self.profile = mission_profile(mission)
        self.survivor = Survivor(
            self.profile, enabled=mission.human.enabled, clearance_m=SURVIVOR_RADIUS_M
        )
        self._lidar_every = max(1, round(self.physics_hz / mission.lidar.rate_hz))
        self.camera = (
            Camera(self.client, mission.camera, np.random.default_rng(0))
            if mission.camera is not None
            else None
        )
        self._kf = af.thrust_coefficient
        self._w_min = af.min_rotor_speed
        self._w_max = af.max_rotor_speed

    def reset(
        self,
        seed: int | None = None,
        mission: Mission | str | None = None,
        airborne: bool = True,
    ) -> VehicleState:
        """Start a new episode; the same mission and seed give the same episode, bit for bit."""
        if mission is not None:
            self._configure(mission if isinstance(mission, Mission) else load_mission(mission))
        if seed is None:
            seed = int(self._seeds.integers(0, 2**31 - 1))
        else:
            self._seeds = np.random.default_rng(seed)
        self.seed = seed
        self.layout: WorldLayout = generate_layout(self.mission, seed)
        self._rng = np.random.default_rng([seed, 1])
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -GRAVITY, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt_s, deterministicOverlappingPairs=1, physicsClientId=c
        )
        if self.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=c)
        self.scene: Scene = build_scene(c, self.layout)
        self._obstacle_bodies = frozenset(self.scene.cylinders) | {self.scene.survivor}
        self._clearance = Clearance(
            self.layout.cylinders,
            self.layout.cylinder_height_m,
            SURVIVOR_RADIUS_M,
            SURVIVOR_HEIGHT_M,
            math.hypot(*self.airframe.collision_half_extents_m),
        )
        self._clearance.set_survivor(*self.layout.survivor)
        sx, sy = self.layout.start
        yaw = self.layout.start_yaw
        alt = self.mission.uav.altitude_m
        hz = self.airframe.collision_half_extents_m[2]
        z0 = alt if airborne else hz + 0.001
        self.body = self.quad.spawn((sx, sy, z0), yaw)
        if self.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=c)
        self.armed = airborne
        if airborne:
            self.quad.set_rotor_speeds(self.airframe.hover_rotor_speed)
        self.controller.reset(yaw)
        self.setpoint = Setpoint.hold(sx, sy, z0, yaw) if airborne else Setpoint()
        self.battery.reset(self.layout.start_battery)
        self.survivor.reset(
            *self.layout.survivor,
            obstacles=self.layout.cylinders,
            bounds=self.layout.area,
            seed=seed,
        )
        self.time_s = 0.0
        self.control_step = 0
        self.physics_step_count = 0
        self._substep = 0
        self._events: list[Event] = []
        self._step_events: tuple[Event, ...] = ()
        self._in_contact: set[int] = set() if airborne else {self.scene.ground}
        self.on_ground = not airborne
        self._arrived = False
        self._outside = False
        self._battery_reported = False
        self._rotor_limits: tuple[float, float, float, float] | None = None
        self.lidar = Lidar(c, self.mission.lidar, self._rng)
        self._read_body()
        self.scan = self.lidar.scan(*self.pos, self.yaw, 0.0)
        if self.camera is not None:
            self.camera.rng = np.random.default_rng([seed, 2])
            self.camera.set_scene(self.scene.ground, self.scene.cylinders, self.scene.survivor)
        self._state: VehicleState | None = None
        return self.state

    # -- commands -----------------------------------------------------------------------
    def arm(self) -> None:
        """Spin the motors up (to idle); the controller takes over."""
        if not self.armed:
            self.armed = True
            self.controller.reset(self.yaw)

    def disarm(self) -> None:
        """Stop the motors. In the air the vehicle falls: the caller decides when that is safe."""
        self.armed = False

    def set_motor_limit(self, index: int, fraction: float) -> None:
        """Let rotor ``index`` (0-based) give at most ``fraction`` of its maximum thrust.

        0 stops the rotor (a failed motor or ESC), a value in (0, 1) is a weak motor or a
        damaged propeller, 1 heals it. The mixer does not know: it commands what it always
        does and the rotor gives what it can. A reset heals every rotor.
        """
        if not 0 <= index < 4:
            raise ValueError(f"rotor index must be 0..3, got {index!r}")
        if not (isinstance(fraction, (int, float)) and 0.0 <= fraction <= 1.0):
            raise ValueError(f"thrust fraction must be in [0, 1], got {fraction!r}")
        limits = list(self._rotor_limits or (self._w_max,) * 4)
        limits[index] = self._w_max * math.sqrt(fraction)
        healthy = all(w >= self._w_max for w in limits)
        self._rotor_limits = None if healthy else tuple(limits)  # type: ignore[assignment]

    @property
    def motor_limits(self) -> tuple[float, float, float, float]:
        """Each rotor's thrust fraction as ``set_motor_limit`` left it (1.0: healthy)."""
        if self._rotor_limits is None:
            return (1.0, 1.0, 1.0, 1.0)
        return tuple((w / self._w_max) ** 2 for w in self._rotor_limits)  # type: ignore[return-value]

    def drop_battery(self, remaining: float) -> None:
        """The pack's charge falls at once to ``remaining`` (0..1) if it holds more: a cell
        failing or a connector heating up, as a sudden drop in flight."""
        if not (isinstance(remaining, (int, float)) and 0.0 <= remaining <= 1.0):
            raise ValueError(f"remaining charge must be in [0, 1], got {remaining!r}")
        self.battery.soc = min(self.battery.soc, float(remaining))
        self.battery.voltage_v = min(self.battery.voltage_v, self.battery.open_circuit_v)
        self._state = None

    def set_setpoint(self, sp: Setpoint | AttitudeTarget) -> None:
        """Replace the controller's setpoint; NaN means "not controlled", inf is an error.

        An ``AttitudeTarget`` flies the attitude and rate loops only."""
        if type(sp) is AttitudeTarget:
            values = (*(sp.rotation or ()), *sp.rates, sp.thrust)
            if any(math.isinf(v) for v in values) or math.isnan(sp.thrust):
                raise ValueError("attitude target must be finite (rates may be NaN)")
            self.setpoint = sp
            return
        for name in ("x", "y", "z", "vx", "vy", "vz", "yaw", "yaw_rate", "ax", "ay", "az"):
            v = getattr(sp, name)
            if not isinstance(v, (int, float)) or math.isinf(v):
                raise ValueError(f"setpoint {name} must be a finite number or NaN, got {v!r}")
        self.setpoint = sp

    # -- stepping -----------------------------------------------------------------------
    def _read_body(self) -> None:
        c, b = self.client, self.body
        pos, orn = _get_pose(b, c)
        vel, ang = _get_velocity(b, c)
        rot = _to_matrix(orn)
        self.pos, self.orn, self.vel, self.ang_vel, self.rot = pos, orn, vel, ang, rot

    @property
    def yaw(self) -> float:
        """Heading (rad, ENU) of the body after the last physics step."""
        rot = self.rot
        return math.atan2(rot[3], rot[0])

    def step_physics(self) -> None:
        """Advance one physics step: control cascade, motors, forces, contacts, battery."""
        self._advance(1)

    def _advance(self, steps: int) -> None:
        """Run ``steps`` physics steps; the hot loop, with its lookups hoisted out."""
        c = self.client
        dt = self.physics_dt_s
        controller, quad, battery = self.controller, self.quad, self.battery
        update, update_attitude, apply = (
            controller.update,
            controller.update_attitude,
            quad.apply,
        )
        drain, contacts, read_body = battery.drain, self._contacts, self._read_body
        step_simulation = _step_simulation
        kf, lo, hi = self._kf, self._w_min, self._w_max
        outer_every, lidar_every, substeps = self._outer_every, self._lidar_every, self.substeps
        sqrt = math.sqrt
        idle = (0.0, 0.0, 0.0, 0.0)
        for _ in range(steps):
            pos, vel, rot, ang = self.pos, self.vel, self.rot, self.ang_vel
            armed = self.armed
            if armed and battery.soc > 0.0:
                rates = _body_rates(rot, ang)
                sp = self.setpoint
                if type(sp) is AttitudeTarget:
                    f0, f1, f2, f3 = update_attitude(sp, rot, rates, dt)
                else:
                    outer = self.physics_step_count % outer_every == 0
                    f0, f1, f2, f3 = update(sp, pos, vel, rot, rates, dt, outer)
                w0, w1, w2, w3 = sqrt(f0 / kf), sqrt(f1 / kf), sqrt(f2 / kf), sqrt(f3 / kf)
                cmds = (
                    lo if w0 < lo else hi if w0 > hi else w0,
                    lo if w1 < lo else hi if w1 > hi else w1,
                    lo if w2 < lo else hi if w2 > hi else w2,
                    lo if w3 < lo else hi if w3 > hi else w3,
                )
                limits = self._rotor_limits
                if limits is not None:
                    cmds = tuple(c if c < m else m for c, m in zip(cmds, limits, strict=True))
            else:
                cmds = idle
            cubes, drag_power = apply(cmds, rot, pos, vel, ang)
            step_simulation(c)
            drain(cubes, drag_power, dt, armed)
            count = self.physics_step_count + 1
            self.physics_step_count = count
            self.time_s = count * dt
            read_body()
            contacts(vel)
            if count % lidar_every == 0:
                self.scan = self.lidar.scan(*self.pos, self.yaw, self.time_s)
            self._substep += 1
            if self._substep >= substeps:
                self._substep = 0
                self.control_step += 1
                self._control_tick()

    def _contacts(self, vel_before: tuple[float, float, float]) -> None:
        """Contact events of the step just taken; ``vel_before`` is the velocity before it."""
        if not self._in_contact and self.contact_prefilter and self._clearance.free(*self.pos):
            return
        contacts = _get_contacts(self.body, -1, -1, -1, self.client)
        touching = {cp[2] for cp in contacts}
        ground = self.scene.ground
        for other in touching - self._in_contact:
            if other in self._obstacle_bodies:
                what = "survivor" if other == self.scene.survivor else "cylinder"
                self._emit(EventKind.COLLISION, f"hit a {what}")
            elif other == ground:
                vz = -vel_before[2]
                vh = math.hypot(vel_before[0], vel_before[1])
                if vz > HARD_LANDING_MPS or vh > GROUND_SLIDE_MPS:
                    self._emit(
                        EventKind.COLLISION,
                        f"hit the ground at {vz:.1f} m/s down, {vh:.1f} m/s across",
                    )
                else:
                    self._emit(EventKind.LANDED, "touched down")
        if ground in self._in_contact and ground not in touching:
            self._emit(EventKind.TAKEN_OFF, "left the ground")
        self._in_contact = touching
        self.on_ground = ground in touching

    def _control_tick(self) -> None:
        """Once per control period: survivor, arrival, geofence, battery."""
        x, y, _ = self.pos
        vx, vy, _ = self.vel
        for kind in self.survivor.update(self.control_period_s, (x, y), (vx, vy)):
            self._emit(kind, "")
        sx, sy = self.survivor.position
        if self.survivor.enabled and self.survivor.speed > 0.0:
            move_survivor(self.client, self.scene, sx, sy)
            self._clearance.set_survivor(sx, sy)
        dist = math.hypot(x - sx, y - sy)
        ep = self.mission.episode
        if (
            not self._arrived
            and not self.on_ground
            and dist <= ep.arrival_radius_m
            and math.hypot(vx, vy) <= ep.arrival_speed_mps
            and self.pos[2] <= ep.arrival_height_m
        ):
            self._arrived = True
            self._emit(EventKind.ARRIVAL, f"{dist:.1f} m from the survivor")
        xmin, xmax, ymin, ymax = self.layout.area
        outside = not (xmin <= x <= xmax and ymin <= y <= ymax)
        if outside and not self._outside:
            self._emit(EventKind.OUT_OF_AREA, f"at ({x:.1f}, {y:.1f})")
        self._outside = outside
        if self.battery.empty and not self._battery_reported:
            self._battery_reported = True
            self._emit(EventKind.BATTERY_EMPTY, "")

    def _emit(self, kind: EventKind, detail: str) -> None:
        self._events.append(Event(kind, self.time_s, detail))

    def step(self) -> VehicleState:
        """Advance one control period; the returned state carries that period's events."""
        self._advance(self.substeps - self._substep)
        self._step_events = tuple(self._events)
        self._events.clear()
        self._state = None
        return self.state

    def render_camera(self) -> np.ndarray:
        """The vehicle camera's frame now (the mission's ``[camera]``; RuntimeError without)."""
        cam = self.camera
        if cam is None:
            raise RuntimeError(f"mission {self.mission.name} has no [camera]")
        return cam.render(self.pos, cam.orientation(self.rot, self.yaw))

    # -- state --------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        """Full state after the last step (built on demand, cached until the next step)."""
        if self._state is None or self._state.time_s != self.time_s:
            self._state = self._build_state()
        return self._state

    def _build_state(self) -> VehicleState:
        rates = _body_rates(self.rot, self.ang_vel)
        return VehicleState(
            time_s=self.time_s,
            control_step=self.control_step,
            position=tuple(self.pos),  # type: ignore[arg-type]
            velocity=tuple(self.vel),  # type: ignore[arg-type]
            quaternion=tuple(self.orn),  # type: ignore[arg-type]
            euler=tuple(p.getEulerFromQuaternion(self.orn)),  # type: ignore[arg-type]
            body_rates=rates,
            rotor_speeds=tuple(self.quad.speeds),  # type: ignore[arg-type]
            armed=self.armed,
            on_ground=self.on_ground,
            battery=self.battery.state(),
            lidar=self.scan,
            survivor=self.survivor.state(0.0),
            events=self._step_events,
        )

    def close(self) -> None:
        """Disconnect from PyBullet; the simulator cannot be used afterwards."""
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
