"""Fly a scripted waypoint mission headless on the in-process API and draw it.

Take off from the ground, follow an A* route around the cylinders to the survivor,
slow down to arrive within the safe distance, hover, land beside it. Prints a JSON
summary and writes a top-down PNG of the world and the path.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

from sar_common.cli_help import HelpFormatter

from .events import EventKind
from .probes.waypoints import plan_route
from .render import save_png, top_down
from .sim import Simulator
from .state import Setpoint

log = logging.getLogger("uav_sar_sim.scripted")


def fly(sim: Simulator, cruise_mps: float = 10.0, max_time_s: float = 120.0) -> dict:
    """Fly the current episode: take off, route to the survivor, arrive, land."""
    lay = sim.layout
    alt = sim.mission.uav.altitude_m
    arrive_r = sim.mission.episode.arrival_radius_m
    sx, sy = lay.survivor
    start = lay.start
    # stop short of the survivor: inside the safe distance, outside the unsafe zone,
    # on the most open side (nearest the start's direction among equals)
    stand_off = 0.8 * arrive_r
    toward = math.atan2(start[1] - sy, start[0] - sx)
    sides = [toward + k * math.pi / 8 for k in range(16)]
    best = max(
        sides,
        key=lambda a: (
            min(lay.clearance(sx + stand_off * math.cos(a), sy + stand_off * math.sin(a)), 4.0),
            math.cos(a - toward),
        ),
    )
    goal = (sx + stand_off * math.cos(best), sy + stand_off * math.sin(best))
    route = plan_route(lay, start, goal, clearance_m=4.0)
    path = [(sim.state.position[0], sim.state.position[1])]
    survivor_path = [sim.survivor.position]
    events: list[str] = []
    sim.arm()
    phase, wp = "takeoff", 1
    yaw = lay.start_yaw
    steps_limit = int(max_time_s / sim.control_period_s)
    energy0 = sim.battery.energy_j
    for _ in range(steps_limit):
        st = sim.state
        x, y, z = st.position
        if phase == "takeoff":
            sim.set_setpoint(Setpoint.position(start[0], start[1], alt, yaw))
            if z > alt - 0.3:
                phase = "route"
        elif phase == "route":
            tx, ty = route[wp]
            dist = math.hypot(tx - x, ty - y)
            last = wp == len(route) - 1
            if dist < 2.5 and not last:
                wp += 1
                continue
            to_goal = math.hypot(goal[0] - x, goal[1] - y) + 1e-9
            speed = min(cruise_mps, 0.6 * to_goal)  # slow approach near the survivor
            yaw = math.atan2(ty - y, tx - x) if dist > 1.0 else yaw
            vx, vy = speed * (tx - x) / max(dist, 1e-9), speed * (ty - y) / max(dist, 1e-9)
            sim.set_setpoint(Setpoint.velocity(vx, vy, alt, yaw))
            if last and dist < 0.5 and st.horizontal_speed < 0.5:
                phase, hover_until = "hover", st.time_s + 3.0
        elif phase == "hover":
            sim.set_setpoint(Setpoint.hold(goal[0], goal[1], alt, yaw))
            if st.time_s >= hover_until:
                phase = "land"
        elif phase == "land":
            sim.set_setpoint(Setpoint(x=goal[0], y=goal[1], vz=-1.0, yaw=yaw))
            if st.on_ground and st.horizontal_speed < 0.2:
                sim.disarm()
                phase = "done"
        st = sim.step()
        path.append((st.position[0], st.position[1]))
        survivor_path.append(st.survivor.position[:2])
        for ev in st.events:
            events.append(f"{ev.time_s:.1f}s {ev.kind.value} {ev.detail}".strip())
            if ev.kind is EventKind.COLLISION:
                phase = "crashed"
        if phase in ("done", "crashed"):
            break
    length = sum(math.dist(a, b) for a, b in zip(path, path[1:], strict=False))
    return {
        "mission": sim.mission.name,
        "seed": sim.seed,
        "outcome": phase if phase in ("done", "crashed") else "timeout",
        "flight_time_s": round(sim.time_s, 2),
        "path_length_m": round(length, 1),
        "energy_j": round(sim.battery.energy_j - energy0, 1),
        "battery_remaining": round(sim.battery.soc, 4),
        "waypoints": [[round(a, 1), round(b, 1)] for a, b in route],
        "events": events,
        "_path": path,
        "_survivor_path": survivor_path,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="uav-sar-fly", description=__doc__.splitlines()[0], formatter_class=HelpFormatter
    )
    ap.add_argument("--mission", default="e2", help="mission name in missions/ or a TOML path")
    ap.add_argument("--seed", type=int, default=0, help="world seed")
    ap.add_argument("--cruise", type=float, default=10.0, help="cruise speed, m/s (0.5 to 22)")
    ap.add_argument(
        "--out", default="out/scripted.png", help="top-down PNG to write (relative: to here)"
    )
    ap.add_argument("--gui", action="store_true", help="open PyBullet's GUI (needs a display)")
    ap.add_argument(
        "--log-level",
        default="INFO",
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="log messages of this level and above to stderr",
    )
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(message)s")
    if not 0.5 <= args.cruise <= 22.0:
        ap.error("--cruise must be between 0.5 and 22 m/s")
    try:
        sim = Simulator(args.mission, seed=args.seed, gui=args.gui)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"uav-sar-fly: {exc}", file=sys.stderr)
        return 2
    with sim:
        sim.reset(seed=args.seed, airborne=False)
        result = fly(sim, cruise_mps=args.cruise)
        title = (
            f"{sim.mission.name} seed {args.seed}: {result['outcome']}, "
            f"{result['flight_time_s']} s, {result['path_length_m']} m"
        )
        img = top_down(
            sim.layout,
            result.pop("_path"),
            result.pop("_survivor_path"),
            title,
            outcome=result["outcome"],
        )
        result["picture"] = str(save_png(img, Path(args.out)))
    print(json.dumps(result, indent=2))
    return 0 if result["outcome"] == "done" else 1


if __name__ == "__main__":
    raise SystemExit(main())
