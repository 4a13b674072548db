"""The uploaded geofence: inclusion and exclusion polygons and circles, and the breach action.

The fence store's items become shapes in the world ENU frame (through the
vehicle's ``GeoOrigin`` and its local frame). As PX4 does, the vehicle must be
inside at least one inclusion shape (when there are any) and outside every
exclusion shape. The check looks ahead to where the vehicle would stop (PX4's
GF_PREDICT), so the action starts before the line is crossed. The action is the flavour's reading
of its fence parameter (PX4 GF_ACTION, default 2 = hold), taken once per
breach, with a STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from ..state import Setpoint, VehicleState
from .commander import Commander
from .geo import GeoOrigin
from .mission_items import FENCE_CIRCLES, FENCE_POLYGONS, MissionItem

m = mavlink

BRAKE_M_S2 = 3.0
"""Deceleration assumed to predict the stopping point."""

_INCLUSIVE = frozenset(
    {m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION}
)

Point = tuple[float, float]


def _inside_polygon(x: float, y: float, poly: list[Point]) -> bool:
    """Even-odd rule."""
    inside = False
    j = len(poly) - 1
    for i, (xi, yi) in enumerate(poly):
        xj, yj = poly[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


class FenceShapes:
    """The fence items as polygons and circles in the local ENU frame."""

    def __init__(self, items: list[MissionItem], geo: GeoOrigin) -> None:
        self.polygons: list[tuple[bool, list[Point]]] = []
        self.circles: list[tuple[bool, float, float, float]] = []
        i = 0
        while i < len(items):
            item = items[i]
            if item.command in FENCE_POLYGONS:
                n = int(item.param1)
                pts = [self._xy(p, geo) for p in items[i : i + n]]
                self.polygons.append((item.command in _INCLUSIVE, pts))
                i += n
                continue
            if item.command in FENCE_CIRCLES and item.param1 > 0.0:
                # a zero radius (MAVSDK's "no circle" placeholder) is stored, encloses nothing
                x, y = self._xy(item, geo)
                self.circles.append((item.command in _INCLUSIVE, x, y, item.param1))
            i += 1

    @staticmethod
    def _xy(item: MissionItem, geo: GeoOrigin) -> Point:
        n, e, _ = geo.to_local(item.lat_deg, item.lon_deg, geo.alt_m)
        x, y, _ = geo.frame.enu(n, e, 0.0)
        return x, y

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def contains(self, x: float, y: float) -> bool:
        """Inside an inclusion shape (if any) and outside every exclusion shape."""
        included = None
        for inclusive, pts in self.polygons:
            inside = _inside_polygon(x, y, pts)
            if inclusive:
                included = bool(included) or inside
            elif inside:
                return False
        for inclusive, cx, cy, r in self.circles:
            inside = math.hypot(x - cx, y - cy) <= r
            if inclusive:
                included = bool(included) or inside
            elif inside:
                return False
        return included is not False


class Geofence:
    """Checks the vehicle against the uploaded fence after every control period.

    ``items`` gives the fence store's items, ``geo`` the vehicle's current ``GeoOrigin``;
    a breach action goes to the ``commander``.
    """

    def __init__(
        self,
        commander: Commander,
        items: Callable[[], list[MissionItem]],
        geo: Callable[[], GeoOrigin],
    ) -> None:
        self.ap = commander
        self.items = items
        self.geo = geo
        self._shapes: FenceShapes | None = None
        self._geo: GeoOrigin | None = None
        self.breached = False
        self._acted = False

    def on_change(self) -> None:
        """The fence store changed: rebuild the shapes on the next check."""
        self._shapes = None
        self._acted = False

    @property
    def shapes(self) -> FenceShapes:
        geo = self.geo()
        if self._shapes is None or self._geo is not geo:
            self._shapes = FenceShapes(self.items(), geo)
            self._geo = geo
        return self._shapes

    def check(self, st: VehicleState) -> None:
        """Update ``breached`` and take the breach action when a breach begins in flight."""
        shapes = self.shapes
        if shapes.empty:
            self.breached = False
            return
        x, y, _ = st.position
        vx, vy, _ = st.velocity
        self.breached = not shapes.contains(x, y)
        ahead = 0.5 / BRAKE_M_S2
        predicted = not shapes.contains(x + vx * abs(vx) * ahead, y + vy * abs(vy) * ahead)
        ap = self.ap
        if not (self.breached or predicted):
            self._acted = False
            return
        if self._acted or not ap.armed or st.on_ground:
            return
        self._acted = True
        self._act((x + vx * abs(vx) * ahead, y + vy * abs(vy) * ahead), st)

    def _act(self, stop: Point, st: VehicleState) -> None:
        """The breach action; a hold holds where the vehicle is predicted to stop."""
        ap = self.ap
        f = ap.flavour
        value = int(ap.s["fence_action"])
        actions = f.fence_actions
        action = actions[value] if 0 <= value < len(actions) else "hold"
        if action == "none":
            return
        crit = m.MAV_SEVERITY_CRITICAL
        if action == "warn":
            ap.notify(crit, "Geofence breached")
        elif action == "rtl":
            ap.notify(crit, "Geofence breached, returning to launch")
            ap.set_mode(f.mode(f.rtl_mode))
        elif action == "land":
            ap.notify(crit, "Geofence breached, landing")
            ap.land()
        else:
            ap.notify(crit, "Geofence breached, holding position")
            ap.set_mode(f.mode(f.hold_mode))
            ap.nav.hold = Setpoint.hold(*stop, st.position[2], st.euler[2])
