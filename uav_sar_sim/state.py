"""Plain data the simulator exchanges with its callers: setpoints in, state out.

All vectors are in the physics world frame, ENU (see ``frames``). Using NaN for
an axis that is not commanded follows PX4's trajectory setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .events import Event

NAN = math.nan


@dataclass(frozen=True)
class Setpoint:
    """A multicopter trajectory setpoint; NaN leaves an axis uncontrolled at that level.

    Per axis, a position wins over a velocity; a velocity given together with a
    position is a feed-forward. An acceleration (``ax``, ``ay``, ``az``, m/s^2)
    is a feed-forward to the velocity loop, or on an axis with neither position
    nor velocity the commanded acceleration itself. ``yaw`` is ENU
    (counter-clockwise from east); ``yaw_rate`` is used when ``yaw`` is NaN.
    """

    x: float = NAN
    y: float = NAN
    z: float = NAN
    vx: float = NAN
    vy: float = NAN
    vz: float = NAN
    yaw: float = NAN
    yaw_rate: float = NAN
    ax: float = NAN
    ay: float = NAN
    az: float = NAN

    @staticmethod
    def velocity(vx: float, vy: float, z: float, yaw: float) -> Setpoint:
        """Horizontal velocity, held altitude and heading: what the agent commands."""
        return Setpoint(z=z, vx=vx, vy=vy, yaw=yaw)

    @staticmethod
    def position(x: float, y: float, z: float, yaw: float) -> Setpoint:
        """Go to and hold a point with a heading."""
        return Setpoint(x=x, y=y, z=z, yaw=yaw)

    @staticmethod
    def hold(x: float, y: float, z: float, yaw: float) -> Setpoint:
        """Hold a point with zero velocity feed-forward."""
        return Setpoint(x=x, y=y, z=z, vx=0.0, vy=0.0, vz=0.0, yaw=yaw)


@dataclass(frozen=True)
class AttitudeTarget:
    """An attitude (or body-rate) and collective-thrust target: only the inner loops run.

    ``rotation`` is the desired FLU body-to-ENU rotation, row-major (9 floats),
    or None to fly ``rates`` as body-rate setpoints; with a rotation, ``rates``
    (FLU, rad/s, NaN = none) add a yaw-rate feed-forward. ``thrust`` is the
    collective as a fraction (0..1) of the rotors' maximum.
    """

    rotation: tuple[float, ...] | None
    rates: tuple[float, float, float]
    thrust: float


@dataclass(frozen=True)
class LidarScan:
    """One horizontal scan: beam 0 points forward, beams go clockwise seen from above."""

    time_s: float
    angle_increment_rad: float
    range_max_m: float
    ranges_m: tuple[float, ...]  # range_max_m where nothing was hit

    @property
    def min_range_m(self) -> float:
        return min(self.ranges_m) if self.ranges_m else math.inf


@dataclass(frozen=True)
class SurvivorState:
    """The survivor as the simulator knows it."""

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    drift_m: float  # distance from where the survivor stood at the episode start
    fleeing: bool
    failed: bool
    enabled: bool  # False where the mission omits human factors (E1)


@dataclass(frozen=True)
class BatteryState:
    """Battery as a fuel gauge and a pack: level, voltage, current, energy used."""

    remaining: float  # 0..1 state of charge
    voltage_v: float
    current_a: float
    power_w: float
    energy_used_j: float
    capacity_j: float


@dataclass(frozen=True)
class VehicleState:
    """Full simulator state after a step."""

    time_s: float
    control_step: int
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]  # x, y, z, w; FLU body in ENU
    euler: tuple[float, float, float]  # roll, pitch, yaw (ENU/FLU)
    body_rates: tuple[float, float, float]  # p, q, r in FLU
    rotor_speeds: tuple[float, float, float, float]  # rad/s
    armed: bool
    on_ground: bool
    battery: BatteryState
    lidar: LidarScan
    survivor: SurvivorState
    events: tuple[Event, ...] = field(default=())

    @property
    def speed(self) -> float:
        vx, vy, vz = self.velocity
        return math.sqrt(vx * vx + vy * vy + vz * vz)

    @property
    def horizontal_speed(self) -> float:
        return math.hypot(self.velocity[0], self.velocity[1])
