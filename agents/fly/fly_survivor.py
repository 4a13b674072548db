"""What ``fly`` tells the operator about the survivor while it flies.

From FOLLOW_TARGET it sees the person: a line when they start to move, when they
run, when they stop, and for every ``MOVED_M`` they have gone. A position the
operator gave by hand (``--survivor``, ``--survivor-ne``) is fixed: fly cannot
see the person leave it, so it says so at the start, when the point grows old,
when a FOLLOW_TARGET on the link disagrees with it, and on arrival.
"""

from __future__ import annotations

import math

MOVING_MPS = 0.3
"""Above this the survivor is moving (FOLLOW_TARGET's velocity)."""
STILL_MPS = 0.15
"""Below this again the survivor has stopped."""
RUNNING_MPS = 2.0
"""Above this the survivor runs (a walk is about 1.4 m/s)."""
MOVED_M = 5.0
"""A survivor this far from where the last line placed them gets a new line."""
HAND_STALE_S = 60.0
"""An operator's point this old (flight clock) is called possibly stale."""


def _direction(rel_ne: tuple[float, float], vel_ne: tuple[float, float]) -> str:
    """How the survivor's velocity points with respect to the vehicle (``rel_ne``:
    survivor minus vehicle)."""
    d = math.hypot(*rel_ne)
    v = math.hypot(*vel_ne)
    if d < 1e-6 or v < 1e-6:
        return ""
    c = (rel_ne[0] * vel_ne[0] + rel_ne[1] * vel_ne[1]) / (d * v)
    if c > 0.7:
        return " away from the vehicle"
    if c < -0.7:
        return " towards the vehicle"
    return " across the vehicle's path"


class SurvivorWatch:
    """Lines about a survivor seen on FOLLOW_TARGET, from one control period to the next."""

    def __init__(self) -> None:
        self.state = "still"
        self._first: tuple[float, float] | None = None
        self._last_said: tuple[float, float] | None = None

    def update(
        self, pos_ne: tuple[float, float], vel_ne: tuple[float, float], uav_ne: tuple[float, float]
    ) -> list[str]:
        """The lines this period calls for (none, mostly)."""
        if self._first is None:
            self._first = self._last_said = pos_ne
        rel = (pos_ne[0] - uav_ne[0], pos_ne[1] - uav_ne[1])
        gap = math.hypot(*rel)
        speed = math.hypot(*vel_ne)
        lines = []
        if self.state == "still" and speed >= MOVING_MPS:
            self.state = "moving"
            lines.append(
                f"fly: the survivor is moving: {speed:.1f} m/s{_direction(rel, vel_ne)}, "
                f"{gap:.1f} m from the vehicle"
            )
        if self.state == "moving" and speed >= RUNNING_MPS:
            self.state = "running"
            lines.append(
                f"fly: the survivor is running: {speed:.1f} m/s{_direction(rel, vel_ne)}, "
                f"{gap:.1f} m from the vehicle"
            )
        if self.state != "still" and speed < STILL_MPS:
            self.state = "still"
            went = math.hypot(pos_ne[0] - self._first[0], pos_ne[1] - self._first[1])
            lines.append(
                f"fly: the survivor stopped, {went:.1f} m from where fly first saw them, "
                f"{gap:.1f} m from the vehicle"
            )
        moved = math.hypot(pos_ne[0] - self._last_said[0], pos_ne[1] - self._last_said[1])
        if moved >= MOVED_M and not lines:
            went = math.hypot(pos_ne[0] - self._first[0], pos_ne[1] - self._first[1])
            lines.append(
                f"fly: the survivor has gone {went:.1f} m from where fly first saw them "
                f"({speed:.1f} m/s), {gap:.1f} m from the vehicle"
            )
        if lines:
            self._last_said = pos_ne
        return lines


class HandPoint:
    """Lines about a survivor position the operator gave, which nothing updates."""

    def __init__(self, source: str, given_at_s: float, disagree_m: float) -> None:
        """``source`` names the option (``--survivor LAT,LON``), ``given_at_s`` is the flight
        clock when fly took it, ``disagree_m`` how far a FOLLOW_TARGET may be from it."""
        self.source = source
        self.given_at_s = given_at_s
        self.disagree_m = disagree_m
        self._aged = False
        self._disagreed = False

    def start_line(self) -> str:
        return (
            f"fly: the survivor's position is the operator's ({self.source}) and stays fixed: "
            "fly cannot see the person move from it"
        )

    def update(
        self, now_s: float, point_ne: tuple[float, float], seen_ne: tuple[float, float] | None
    ) -> list[str]:
        """Lines when the point grows old or a FOLLOW_TARGET (``seen_ne``) disagrees with it."""
        lines = []
        age = now_s - self.given_at_s
        if not self._aged and age >= HAND_STALE_S:
            self._aged = True
            lines.append(
                f"fly: the operator's survivor point ({self.source}) is {age:.0f} s old: "
                "the person may have moved since"
            )
        if seen_ne is not None and not self._disagreed:
            off = math.hypot(seen_ne[0] - point_ne[0], seen_ne[1] - point_ne[1])
            if off > self.disagree_m:
                self._disagreed = True
                lines.append(
                    f"fly: warning: FOLLOW_TARGET puts the survivor {off:.1f} m from the "
                    f"operator's point ({self.source}); flying to the operator's point"
                )
        return lines

    def arrival_line(self, now_s: float, distance: float, speed: float) -> str:
        """What "arrived" means here: at the operator's point, which may be stale."""
        age = now_s - self.given_at_s
        return (
            f"fly: at the operator's survivor point ({self.source}, given {age:.0f} s ago): "
            f"{distance:.1f} m from it at {speed:.1f} m/s; the point may be stale, the "
            "survivor may have moved since: look before taking them to be here"
        )
