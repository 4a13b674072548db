"""A scripted go-to-survivor policy with lidar avoidance, in NED.

Each step it picks a heading by a small vector-field-histogram search over
candidate headings: for every candidate it measures how far a corridor of
half-width ``corridor_m`` is free of lidar returns, and takes the free heading
closest to the survivor's bearing (or the most open one when none is free).
Speed is limited three ways: the cruise speed, the room left to brake before
the nearest return ahead, and a braking profile that ends at ``stop_distance_m``
from the survivor, inside the safe proximity and outside the unsafe one, with
a low speed inside ``slow_radius_m`` so the survivor does not flee.
Altitude is held with a proportional vertical-speed command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents.link.mavlink_client import VelocitySetpoint
from agents.link.vehicle_telemetry import Telemetry

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


@dataclass
class ScriptedConfig:
    """Tuning of ``ScriptedPolicy``; speeds m/s, distances m, accelerations m/s²."""

    altitude_m: float = 10.0
    cruise_speed: float = 12.0
    slow_radius_m: float = 20.0
    slow_speed: float = 6.0
    stop_distance_m: float = 2.8
    final_speed: float = 0.6
    approach_decel: float = 1.5
    brake_decel: float = 3.0
    corridor_m: float = 2.2
    lookahead_m: float = 18.0
    obstacle_margin_m: float = 2.5
    survivor_ignore_m: float = 1.5
    headings: int = 72
    turn_penalty: float = 0.4
    altitude_gain: float = 1.0
    max_climb: float = 2.0


class ScriptedPolicy:
    """Telemetry snapshot in, velocity + yaw setpoint out."""

    def __init__(self, config: ScriptedConfig | None = None, goal_ned: tuple | None = None) -> None:
        self.config = config or ScriptedConfig()
        self.goal_ned = goal_ned
        c = self.config
        self._cand = np.linspace(-math.pi, math.pi, c.headings, endpoint=False)
        self._cos = np.cos(self._cand)
        self._sin = np.sin(self._cand)
        self._last_heading: float | None = None

    def reset(self) -> None:
        """Forget the heading memory (new episode)."""
        self._last_heading = None

    def goal(self, t: Telemetry) -> tuple[float, float] | None:
        """Horizontal goal: the fixed ``goal_ned`` if given, else the survivor."""
        if self.goal_ned is not None:
            return self.goal_ned[0], self.goal_ned[1]
        if t.survivor_known:
            return t.survivor_position_ned[0], t.survivor_position_ned[1]
        return None

    def free_distances(self, t: Telemetry, goal: tuple[float, float] | None) -> np.ndarray:
        """Free corridor length (m) along each candidate heading, ``inf`` where open."""
        c = self.config
        free = np.full(self._cand.shape, np.inf)
        if not t.lidar_ranges_m:
            return free
        r = np.asarray(t.lidar_ranges_m)
        b = np.asarray(t.lidar_bearings_ned())
        ok = np.isfinite(r)
        if not ok.any():
            return free
        r, b = r[ok], b[ok]
        pn = r * np.cos(b)
        pe = r * np.sin(b)
        if goal is not None:
            gn = goal[0] - t.position_ned[0]
            ge = goal[1] - t.position_ned[1]
            far = np.hypot(pn - gn, pe - ge) > c.survivor_ignore_m
            pn, pe = pn[far], pe[far]
            if pn.size == 0:
                return free
        along = np.outer(self._cos, pn) + np.outer(self._sin, pe)
        cross = np.outer(-self._sin, pn) + np.outer(self._cos, pe)
        closest = float(np.sqrt(pn * pn + pe * pe).min())
        w = min(c.corridor_m, max(0.3, 0.8 * closest))
        inside = (np.abs(cross) < w) & (along > 0.0)
        reach = along - np.sqrt(np.maximum(w * w - cross * cross, 0.0))
        reach = np.where(inside, np.maximum(reach, 0.0), np.inf)
        return reach.min(axis=1)

    def __call__(self, t: Telemetry) -> VelocitySetpoint:
        c = self.config
        vd = c.altitude_gain * (-c.altitude_m - t.position_ned[2])
        vd = max(-c.max_climb, min(c.max_climb, vd)) if not math.isnan(vd) else 0.0
        goal = self.goal(t)
        if goal is None or math.isnan(t.position_ned[0]):
            return VelocitySetpoint(0.0, 0.0, vd, t.yaw)
        dn = goal[0] - t.position_ned[0]
        de = goal[1] - t.position_ned[1]
        dist = math.hypot(dn, de)
        goal_bearing = math.atan2(de, dn)

        free = self.free_distances(t, goal)
        need = min(dist, c.lookahead_m)
        diff = np.abs((self._cand - goal_bearing + math.pi) % TWO_PI - math.pi)
        cost = diff.copy()
        if self._last_heading is not None:
            turn = np.abs((self._cand - self._last_heading + math.pi) % TWO_PI - math.pi)
            cost += c.turn_penalty * turn
        direct_free = self._free_along(goal_bearing, free)
        if direct_free >= need:
            heading = goal_bearing
            room = direct_free
        else:
            ok = free >= need
            if ok.any():
                i = int(np.argmin(np.where(ok, cost, np.inf)))
            else:
                i = int(np.argmax(free - 0.5 * cost))
            heading = float(self._cand[i])
            room = float(free[i])
        self._last_heading = heading

        speed = c.cruise_speed
        if dist <= c.slow_radius_m:
            speed = min(speed, c.slow_speed)
        to_stop = dist - c.stop_distance_m
        if to_stop <= 0.0:
            speed = 0.0
        else:
            speed = min(speed, math.sqrt(c.final_speed**2 + 2.0 * c.approach_decel * to_stop))
            speed = min(speed, c.final_speed + 0.8 * to_stop)
        if math.isfinite(room):
            brake = max(room - c.obstacle_margin_m, 0.0)
            creep = c.final_speed if room > 1.0 else 0.0
            speed = min(speed, max(math.sqrt(2.0 * c.brake_decel * brake), creep))
        vn, ve = t.velocity_ned[0], t.velocity_ned[1]
        if vn * vn + ve * ve > 1.0:
            moving = self._free_along(math.atan2(ve, vn), free)
            if math.isfinite(moving):
                brake = max(moving - c.obstacle_margin_m, 0.0)
                speed = min(speed, max(math.sqrt(2.0 * c.brake_decel * brake), c.final_speed))
        return VelocitySetpoint(
            speed * math.cos(heading), speed * math.sin(heading), vd, wrap_pi(heading)
        )

    def _free_along(self, bearing: float, free: np.ndarray) -> float:
        """Free length along an arbitrary bearing: the worse of its two neighbouring candidates."""
        n = self._cand.size
        step = TWO_PI / n
        k = (bearing + math.pi) / step
        i0 = int(math.floor(k)) % n
        i1 = (i0 + 1) % n
        return float(min(free[i0], free[i1]))
