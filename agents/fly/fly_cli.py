"""The ``fly`` subcommand of ``uav-sar-agent``: options, their checks, and the run."""

from __future__ import annotations

import argparse
import math
import sys

from agents.fly import policy_flight
from agents.fly.fly_config import (
    SURVIVOR_COMPONENT,
    FlyConfig,
)
from agents.fly.policy_flight import Flight


def parse_pair(text: str, option: str, what: str) -> tuple[float, float]:
    """``"49.61,6.13"`` -> (49.61, 6.13); a one-line ValueError naming the option otherwise."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"{option}: expected {what}, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{option}: expected finite numbers, got {text!r}")
    return a, b


def parse_lat_lon(text: str, option: str) -> tuple[float, float]:
    lat, lon = parse_pair(text, option, "LAT,LON in degrees")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f"{option}: latitude must be in [-90, 90], longitude in [-180, 180]")
    return lat, lon


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The ``fly`` subcommand of ``uav-sar-agent``."""
    f = sub.add_parser(
        "fly",
        help="fly a policy on a MAVLink vehicle (PX4 or ArduPilot) to the survivor",
        description=policy_flight.__doc__.split("\n\n")[0],
    )
    f.add_argument("policy", help="policy.pt or checkpoint.pt (agents/policies/ahp_td3.pt)")
    f.add_argument(
        "--endpoint",
        required=True,
        help="udpin:0.0.0.0:14540 (PX4), udpin:0.0.0.0:14550, tcp:127.0.0.1:5760 (ArduPilot)",
    )
    f.add_argument("--mission", default="e2", help="the mission the policy flies (area, altitude)")
    f.add_argument("--survivor", metavar="LAT,LON", default=None, help="survivor position")
    f.add_argument(
        "--survivor-ne", metavar="N,E", default=None, help="survivor, metres north, east of home"
    )
    f.add_argument(
        "--survivor-component",
        type=int,
        default=SURVIVOR_COMPONENT,
        help="component whose FOLLOW_TARGET is the survivor (26)",
    )
    f.add_argument(
        "--obstacle-component",
        type=int,
        default=None,
        help="component of a companion lidar sending OBSTACLE_DISTANCE (default: the autopilot)",
    )
    f.add_argument(
        "--area-centre",
        metavar="LAT,LON",
        default=None,
        help="centre of the mission area (default: the vehicle's GPS_GLOBAL_ORIGIN)",
    )
    f.add_argument("--altitude", type=float, default=None, help="m above home (mission's)")
    f.add_argument("--max-speed", type=float, default=None, help="m/s cap (mission's maximum)")
    f.add_argument("--max-time", type=float, default=None, help="s of policy flight (mission's)")
    f.add_argument("--fence-margin", type=float, default=2.0, help="m inside the area edge (2)")
    f.add_argument("--standoff", type=float, default=3.0, help="m from the survivor to hold at (3)")
    f.add_argument(
        "--min-clearance",
        type=float,
        default=0.6,
        help="m: hold when the range sensor sees anything nearer (0.6)",
    )
    f.add_argument("--min-battery", type=float, default=0.3, help="to start, 0..1 (0.3)")
    finish = f.add_mutually_exclusive_group()
    finish.add_argument("--land", action="store_true", help="land beside the survivor")
    finish.add_argument("--rtl", action="store_true", help="return to launch after arriving")
    f.add_argument(
        "--rtl-on-interrupt", action="store_true", help="SIGINT/SIGTERM: RTL instead of hold"
    )
    f.add_argument(
        "--lockstep",
        action="store_true",
        help="this project's simulator in lockstep only: one control period per setpoint",
    )
    f.add_argument("--connect-timeout", type=float, default=30.0, help="s (30)")
    f.set_defaults(func=run_from_args)


def run_from_args(args: argparse.Namespace) -> int:
    """``uav-sar-agent fly``: build the configuration (ValueError on bad input) and fly."""
    if args.survivor is not None and args.survivor_ne is not None:
        raise ValueError("give the survivor once: --survivor LAT,LON or --survivor-ne N,E")
    for name in ("fence_margin", "connect_timeout", "min_clearance"):
        if not getattr(args, name) >= 0:
            raise ValueError(f"--{name.replace('_', '-')} must not be negative")
    if not 0.0 <= args.min_battery <= 1.0:
        raise ValueError(f"--min-battery must be in [0, 1], got {args.min_battery:g}")
    cfg = FlyConfig(
        policy=args.policy,
        endpoint=args.endpoint,
        mission=args.mission,
        lockstep=args.lockstep,
        altitude_m=args.altitude,
        max_speed_mps=args.max_speed,
        survivor_geo=parse_lat_lon(args.survivor, "--survivor") if args.survivor else None,
        survivor_ne=(
            parse_pair(args.survivor_ne, "--survivor-ne", "N,E in metres")
            if args.survivor_ne
            else None
        ),
        area_centre=(
            parse_lat_lon(args.area_centre, "--area-centre") if args.area_centre else None
        ),
        finish="land" if args.land else "rtl" if args.rtl else "hold",
        on_interrupt="rtl" if args.rtl_on_interrupt else "hold",
        max_time_s=args.max_time,
        fence_margin_m=args.fence_margin,
        standoff_m=args.standoff,
        min_clearance_m=args.min_clearance,
        min_battery=args.min_battery,
        connect_timeout_s=args.connect_timeout,
        survivor_component=args.survivor_component,
        obstacle_component=args.obstacle_component,
    )
    return Flight(
        cfg,
        lambda line: print(line, flush=True),
        lambda line: print(line, file=sys.stderr, flush=True),
    ).run()
