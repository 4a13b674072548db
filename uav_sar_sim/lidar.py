"""A levelled 2D lidar: one horizontal scan is one ``rayTestBatch`` call.

Beam 0 points along the vehicle's heading and beams go clockwise seen from above,
the order of MAVLink's OBSTACLE_DISTANCE. Rays start just outside the airframe so
the vehicle never sees itself. The rays' ends are built in two reused arrays.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from .mission import LidarConfig
from .state import LidarScan

_ray_test_batch = p.rayTestBatch

RAY_START_M = 0.35  # outside the airframe's collision box, whatever its tilt


class Lidar:
    """Horizontal scanner with ``beams`` rays over 360 degrees, optional Gaussian noise."""

    def __init__(self, client: int, config: LidarConfig, rng: np.random.Generator) -> None:
        self.client = client
        self.beams = config.beams
        self.range_m = config.range_m
        self.noise = config.noise_std_m
        self.rng = rng
        self.increment = 2.0 * math.pi / config.beams
        # clockwise from the heading: body angle -i * increment (ENU is counter-clockwise)
        self._offsets = -self.increment * np.arange(config.beams, dtype=float)
        self._span = self.range_m - RAY_START_M
        self._starts = np.empty((config.beams, 3))
        self._ends = np.empty((config.beams, 3))

    def scan(self, x: float, y: float, z: float, yaw: float, time_s: float) -> LidarScan:
        """Cast all beams from (x, y, z) around heading ``yaw`` (ENU)."""
        r0, r1 = RAY_START_M, self.range_m
        angles = yaw + self._offsets
        ca, sa = np.cos(angles), np.sin(angles)
        starts, ends = self._starts, self._ends
        starts[:, 0] = x + r0 * ca
        starts[:, 1] = y + r0 * sa
        starts[:, 2] = z
        ends[:, 0] = x + r1 * ca
        ends[:, 1] = y + r1 * sa
        ends[:, 2] = z
        hits = _ray_test_batch(starts, ends, physicsClientId=self.client)
        span = self._span
        ranges = [r0 + h[2] * span if h[0] >= 0 else r1 for h in hits]
        if self.noise > 0.0:
            # noise on returns only: a beam that saw nothing keeps reporting max range
            arr = np.asarray(ranges)
            hit = arr < r1
            arr[hit] = np.clip(arr[hit] + self.rng.normal(0.0, self.noise, int(hit.sum())), 0, r1)
            ranges = arr.tolist()
        return LidarScan(
            time_s=time_s,
            angle_increment_rad=self.increment,
            range_max_m=r1,
            ranges_m=tuple(ranges),
        )

    def empty_scan(self, time_s: float) -> LidarScan:
        """A scan that saw nothing (before the first scan of an episode)."""
        return LidarScan(time_s, self.increment, self.range_m, (self.range_m,) * self.beams)
