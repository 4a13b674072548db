"""A grid A* route around the cylinders, for scripted waypoint missions.

Not a learning component: it gives the scripted demo and the tests a collision-free
route so they exercise the vehicle, not a planner.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

from ..layout import WorldLayout


def plan_route(
    layout: WorldLayout,
    start: tuple[float, float],
    goal: tuple[float, float],
    clearance_m: float = 4.0,
    cell_m: float = 2.0,
) -> list[tuple[float, float]]:
    """Waypoints from start to goal keeping ``clearance_m`` from every cylinder surface.

    Raises ValueError when no route exists at that clearance.
    """
    xmin, xmax, ymin, ymax = layout.area
    nx, ny = int((xmax - xmin) / cell_m) + 1, int((ymax - ymin) / cell_m) + 1

    def cell(pt: tuple[float, float]) -> tuple[int, int]:
        return (
            min(nx - 1, max(0, round((pt[0] - xmin) / cell_m))),
            min(ny - 1, max(0, round((pt[1] - ymin) / cell_m))),
        )

    def centre(c: tuple[int, int]) -> tuple[float, float]:
        return xmin + c[0] * cell_m, ymin + c[1] * cell_m

    need = _required_clearance(layout, goal, clearance_m)

    def free(c: tuple[int, int]) -> bool:
        pt = centre(c)
        return layout.clearance(*pt) >= need(pt)

    s, g = cell(start), cell(goal)
    steps = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy]
    frontier = [(0.0, s)]
    came: dict[tuple[int, int], tuple[int, int] | None] = {s: None}
    cost = {s: 0.0}
    while frontier:
        _, cur = heapq.heappop(frontier)
        if cur == g:
            break
        for dx, dy in steps:
            nxt = (cur[0] + dx, cur[1] + dy)
            if not (0 <= nxt[0] < nx and 0 <= nxt[1] < ny) or not (free(nxt) or nxt == g):
                continue
            new = cost[cur] + math.hypot(dx, dy)
            if new < cost.get(nxt, math.inf):
                cost[nxt] = new
                came[nxt] = cur
                heapq.heappush(frontier, (new + math.dist(nxt, g), nxt))
    if g not in came:
        raise ValueError(f"no route from {start} to {goal} with {clearance_m} m clearance")
    cells = []
    node: tuple[int, int] | None = g
    while node is not None:
        cells.append(node)
        node = came[node]
    cells.reverse()
    points = [start] + [centre(c) for c in cells[1:-1]] + [goal]
    return _shortcut(layout, points, need)


def _required_clearance(
    layout: WorldLayout, goal: tuple[float, float], clearance_m: float
) -> Callable[[tuple[float, float]], float]:
    """Full clearance everywhere but near a goal that is itself close to a cylinder."""
    near_goal = min(clearance_m, max(0.8, layout.clearance(*goal) - 0.2))

    def need(pt: tuple[float, float]) -> float:
        return near_goal if math.dist(pt, goal) < 3.0 * clearance_m else clearance_m

    return need


def _visible(
    layout: WorldLayout,
    a: tuple[float, float],
    b: tuple[float, float],
    need: Callable[[tuple[float, float]], float],
) -> bool:
    n = max(2, int(math.dist(a, b) / 0.5))
    for i in range(n + 1):
        pt = (a[0] + (b[0] - a[0]) * i / n, a[1] + (b[1] - a[1]) * i / n)
        if layout.clearance(*pt) < 0.9 * need(pt):
            return False
    return True


def _shortcut(
    layout: WorldLayout,
    points: list[tuple[float, float]],
    need: Callable[[tuple[float, float]], float],
) -> list[tuple[float, float]]:
    """Drop every waypoint the route can skip while keeping the clearance."""
    out = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not _visible(layout, points[i], points[j], need):
            j -= 1
        out.append(points[j])
        i = j
    return out
