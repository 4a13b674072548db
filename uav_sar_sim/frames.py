"""Frame conventions and the only place where they are converted.

The physics world is ENU (x east, y north, z up) with an FLU body frame
(x forward, y left, z up). MAVLink is NED (x north, y east, z down) with an FRD
body frame. Yaw in ENU is counter-clockwise from east; yaw in NED is clockwise
from north.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % TWO_PI - math.pi


def enu_to_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Vector or point in ENU -> NED."""
    return y, x, -z


def ned_to_enu(n: float, e: float, d: float) -> tuple[float, float, float]:
    """Vector or point in NED -> ENU."""
    return e, n, -d


def yaw_enu_to_ned(yaw_enu: float) -> float:
    """Heading counter-clockwise from east -> clockwise from north, in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_enu)


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """Heading clockwise from north -> counter-clockwise from east, in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_ned)


def flu_to_frd(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Body vector FLU -> FRD (rates, accelerations)."""
    return x, -y, -z


def euler_enu_to_ned(roll: float, pitch: float, yaw_enu: float) -> tuple[float, float, float]:
    """Roll/pitch/yaw of an FLU body in ENU -> roll/pitch/yaw of the FRD body in NED.

    Roll about the forward axis keeps its sign; pitch (nose up positive in both
    conventions as MAVLink reports it) flips because FLU's y points left; yaw
    changes reference and direction.
    """
    return roll, -pitch, yaw_enu_to_ned(yaw_enu)


class LocalFrame:
    """The autopilot's local NED frame: world NED shifted so that ``origin_ned`` is 0, 0, 0.

    PX4 and ArduPilot put the local origin where the estimator started (the boot
    position), not at a point of the mission. ``origin_ned`` is that point in the
    world's NED frame (the simulator's ENU world seen as NED); vectors (velocities)
    are the same in both frames, only points move.
    """

    __slots__ = ("north", "east", "down")

    def __init__(self, origin_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.north, self.east, self.down = origin_ned

    @property
    def origin_ned(self) -> tuple[float, float, float]:
        """The local origin in the world NED frame (m)."""
        return self.north, self.east, self.down

    def ned(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """A world ENU point -> local NED."""
        return y - self.north, x - self.east, -z - self.down

    def enu(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        """A local NED point -> world ENU (NaN coordinates stay NaN)."""
        return e + self.east, n + self.north, -(d + self.down)

    def to_world_ned(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        """A local NED point -> world NED."""
        return n + self.north, e + self.east, d + self.down


def euler_ned_to_enu(roll: float, pitch: float, yaw_ned: float) -> tuple[float, float, float]:
    """Roll/pitch/yaw of the FRD body in NED -> of the FLU body in ENU (the inverse of above)."""
    return roll, -pitch, yaw_ned_to_enu(yaw_ned)
