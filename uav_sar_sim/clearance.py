"""When the vehicle cannot be touching anything, so the contact query can be skipped.

PyBullet reports a contact point only between bodies a few centimetres apart. The
world's bodies are known shapes: the ground plane, vertical cylinders standing on it
and the survivor's capsule. ``Clearance`` keeps a ball around a reference position in
which the vehicle's bounding sphere stays more than ``CONTACT_MARGIN_M`` from all of
them; while the vehicle's centre is inside that ball, no contact point can exist and
``free`` says so with three subtractions. Outside it, the distances are measured again
(a lower bound for each shape) and a new ball is set, or the caller asks PyBullet.
"""

from __future__ import annotations

import math

CONTACT_MARGIN_M = 0.5  # far above PyBullet's contact thresholds (a few cm)


class Clearance:
    """A conservative "nothing is near" test for one vehicle among static shapes."""

    def __init__(
        self,
        cylinders: tuple[tuple[float, float, float], ...],
        cylinder_height_m: float,
        survivor_radius_m: float,
        survivor_height_m: float,
        vehicle_radius_m: float,
    ) -> None:
        """``cylinders`` as (x, y, radius); ``vehicle_radius_m`` bounds the vehicle's shape."""
        self._cylinders = tuple((x, y, r, cylinder_height_m) for x, y, r in cylinders)
        self._reach = vehicle_radius_m + CONTACT_MARGIN_M
        self._survivor = (math.inf, math.inf, survivor_radius_m, survivor_height_m)
        self._ref = (0.0, 0.0, 0.0)
        self._free_r2 = -1.0

    def set_survivor(self, x: float, y: float) -> None:
        """The survivor's body stands at (x, y) from now on."""
        _, _, r, h = self._survivor
        self._survivor = (x, y, r, h)
        self._free_r2 = -1.0

    def free(self, x: float, y: float, z: float) -> bool:
        """True when the vehicle centred at (x, y, z) cannot be touching anything."""
        rx, ry, rz = self._ref
        dx, dy, dz = x - rx, y - ry, z - rz
        if dx * dx + dy * dy + dz * dz < self._free_r2:
            return True
        gap = self.gap(x, y, z)
        if gap <= 0.0:
            self._free_r2 = -1.0
            return False
        self._ref = (x, y, z)
        self._free_r2 = gap * gap
        return True

    def gap(self, x: float, y: float, z: float) -> float:
        """A lower bound on the distance the centre can move before contact is possible."""
        nearest = z  # the ground plane
        for cx, cy, r, top in (*self._cylinders, self._survivor):
            d = math.hypot(x - cx, y - cy) - r
            above = z - top
            if above > d:
                d = above
            if d < nearest:
                nearest = d
        return nearest - self._reach
