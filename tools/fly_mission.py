"""Fly one mission to the survivor: the simulator in its own process, the scripted agent here.

    python tools/fly_mission.py --mission e2 --seed 0 --lockstep
    python tools/fly_mission.py --endpoint udpin:0.0.0.0:14540   # a vehicle already running

Starts ``python -m uav_sar_sim`` on loopback (or, with ``--endpoint``, flies a
vehicle that is already running, judging arrival itself), then over MAVLink only: arm,
take off, enter OFFBOARD, fly ``agents.fly.scripted_policy.ScriptedPolicy`` (go to the
survivor, avoid what the lidar sees, slow down near the survivor) until the
simulator reports an episode end or the time runs out. Prints one JSON object:
outcome (``agents.env.outcome.Outcome``: arrival / collision / human failure / battery
empty / out of area / step limit), flight time, path length and the per-step log
(JSON lines). Bad input (an unknown mission, a busy port) is one line on stderr and exit status 2;
SIGINT or SIGTERM stop the simulator and exit on one line.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import sys
import time
from pathlib import Path

from agents.env.mission_info import load_mission_info
from agents.env.outcome import Outcome, classify
from agents.fly.scripted_policy import ScriptedConfig, ScriptedPolicy
from agents.interrupt import Interrupted, signals_raise
from agents.learn.algorithm_config import ConfigError
from agents.link.mavlink_client import MavlinkClient, MavlinkError, VelocitySetpoint
from agents.link.vehicle_telemetry import Telemetry
from agents.sim.sim_process import REPO_ROOT, SimProcess
from agents.sim.sim_world import SimWorldControl
from sar_common.cli_help import HelpFormatter

ARRIVAL_RADIUS_M = 3.5
ARRIVAL_SPEED_MPS = 3.0


def _log_line(t: Telemetry, sp: VelocitySetpoint) -> str:
    n, e, d = t.position_ned
    vn, ve, vd = t.velocity_ned
    return json.dumps(
        {
            "t": t.time_s,
            "pos_ned": [n, e, d],
            "vel_ned": [vn, ve, vd],
            "yaw": t.yaw,
            "cmd": [sp.vn, sp.ve, sp.vd, sp.yaw],
            "lidar_min_m": _finite_or_none(t.lidar_min_range_m()),
            "survivor_ned": list(t.survivor_position_ned[:2]),
            "survivor_m": _finite_or_none(t.survivor_distance_m()),
            "battery": t.battery_remaining,
            "mode": t.mode,
        }
    )


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def fly_to_survivor(
    client: MavlinkClient,
    world: SimWorldControl | None,
    altitude_m: float,
    max_time_s: float,
    log_path: Path,
) -> dict:
    """Take off, fly the scripted policy to the survivor; the outcome as a dict."""
    if not client.lockstep:
        client.request_default_streams()
    client.takeoff(altitude_m, timeout_s=60.0)
    client.start_offboard(VelocitySetpoint(0.0, 0.0, 0.0, client.telemetry.yaw))
    if world is not None:
        world.pop_events()
    policy = ScriptedPolicy(ScriptedConfig(altitude_m=altitude_m))
    t = client.telemetry
    t0 = t.time_s
    path = 0.0
    prev = t.position_ned
    steps = 0
    min_lidar = math.inf
    outcome, event = Outcome.STEP_LIMIT.value, None
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log:
        while t.time_s - t0 < max_time_s:
            sp = policy(t)
            t = client.step(sp, timeout_s=5.0)
            steps += 1
            log.write(_log_line(t, sp) + "\n")
            p = t.position_ned
            path += math.hypot(p[0] - prev[0], p[1] - prev[1])
            prev = p
            min_lidar = min(min_lidar, t.lidar_min_range_m())
            ev = world.terminal_event() if world is not None else None
            if ev is not None:
                event = ev.name
                ended = classify([ev.name])
                outcome = ended.value if ended is not None else ev.name
                break
            if world is None and t.survivor_known:
                if (
                    t.survivor_distance_m() < ARRIVAL_RADIUS_M
                    and t.horizontal_speed < ARRIVAL_SPEED_MPS
                ):
                    outcome = Outcome.ARRIVAL.value
                    break
    if not client.lockstep:
        try:
            client.hold()
        except MavlinkError:
            pass
    return {
        "outcome": outcome,
        "event": event,
        "flight_time_s": round(t.time_s - t0, 3),
        "path_length_m": round(path, 3),
        "steps": steps,
        "final_distance_m": _finite_or_none(round(t.survivor_distance_m(), 3)),
        "min_lidar_m": _finite_or_none(min_lidar),
        "log": str(log_path),
    }


def build_parser() -> argparse.ArgumentParser:
    """The options of ``tools/fly_mission.py``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter)
    p.add_argument("--mission", default="e2", help="mission name in missions/ or a TOML path")
    p.add_argument("--seed", type=int, default=0, help="world seed")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument(
        "--lockstep",
        dest="lockstep",
        action="store_true",
        default=None,
        help="one control period per setpoint (the default with the built-in simulator)",
    )
    clock.add_argument(
        "--realtime",
        dest="lockstep",
        action="store_false",
        help="the simulator runs in real time (the default with --endpoint)",
    )
    p.add_argument(
        "--endpoint",
        default=None,
        help="fly an external vehicle there (udpin:0.0.0.0:14540); no simulator is started, "
        "the survivor comes from its FOLLOW_TARGET; real time unless --lockstep",
    )
    p.add_argument("--port", type=int, default=0, help="UDP port the agent listens on (0: free)")
    p.add_argument(
        "--autopilot", choices=("px4", "ardupilot"), default="px4", help="autopilot to present"
    )
    p.add_argument("--altitude", type=float, default=10.0, help="flight altitude above home, m")
    p.add_argument("--max-time", type=float, default=90.0, help="simulated seconds in OFFBOARD")
    p.add_argument(
        "--log",
        default=None,
        help="per-step log, JSON lines (default: out/fly_mission/MISSION_seedSEED_....jsonl)",
    )
    return p


def _sim_said(path: Path) -> str:
    """The simulator log's last non-empty line, to explain why it went away."""
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "no simulator log"
    return lines[-1] if lines else "empty simulator log"


def main(argv: list[str] | None = None) -> int:
    """Fly; 0 on a flight, 1 on a MAVLink failure, 2 on bad input, 128 + N on signal N."""
    args = build_parser().parse_args(argv)
    if args.lockstep is None:
        args.lockstep = args.endpoint is None
    if args.endpoint is not None:
        return _fly_external(args)
    try:
        load_mission_info(args.mission)
    except (ConfigError, OSError) as exc:
        print(f"fly_mission.py: {exc}", file=sys.stderr)
        return 2
    clock_name = "lockstep" if args.lockstep else "realtime"
    out_dir = REPO_ROOT / "out" / "fly_mission"
    stem = f"{args.mission}_seed{args.seed}_{args.autopilot}_{clock_name}"
    log_path = Path(args.log) if args.log else out_dir / f"{stem}.jsonl"
    sim_log = out_dir / f"{stem}.sim.log"
    wall0 = time.monotonic()
    try:
        client = MavlinkClient(f"udpin:127.0.0.1:{args.port}", lockstep=args.lockstep)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE or "already in use" in str(exc):
            msg = (
                f"UDP port 127.0.0.1:{args.port} is already in use; choose another --port (0: free)"
            )
        else:
            msg = f"cannot listen on UDP 127.0.0.1:{args.port}: {exc.strerror or exc}"
        print(f"fly_mission.py: {msg}", file=sys.stderr)
        return 2
    port = client.local_address[1]
    sim = SimProcess(
        port,
        mission=args.mission,
        seed=args.seed,
        lockstep=args.lockstep,
        autopilot=args.autopilot,
        log_path=sim_log,
    )
    result: dict = {"mission": args.mission, "seed": args.seed, "clock": clock_name}
    code = 0
    try:
        with signals_raise():
            try:
                sim.start()
                client.connect(timeout_s=30.0)
                world = SimWorldControl(client)
                result.update(
                    fly_to_survivor(client, world, args.altitude, args.max_time, log_path)
                )
            except MavlinkError as exc:
                if not sim.running():
                    print(
                        f"fly_mission.py: the simulator exited: {_sim_said(sim_log)}",
                        file=sys.stderr,
                    )
                    return 2
                result.update(outcome="error", error=str(exc))
                code = 1
            finally:
                client.close()
                sim.stop()
    except Interrupted as exc:
        print(f"fly_mission.py: stopped by {exc.name}; the simulator is stopped", file=sys.stderr)
        return exc.exit_code
    result["autopilot"] = args.autopilot
    result["wall_time_s"] = round(time.monotonic() - wall0, 3)
    print(json.dumps(result))
    return code


def _fly_external(args: argparse.Namespace) -> int:
    """The scripted mission on a vehicle this tool did not start (no world control)."""
    log_path = Path(args.log) if args.log else REPO_ROOT / "out" / "fly_mission" / "external.jsonl"
    result: dict = {"endpoint": args.endpoint, "clock": "lockstep" if args.lockstep else "realtime"}
    code = 0
    wall0 = time.monotonic()
    try:
        with MavlinkClient(args.endpoint, lockstep=args.lockstep) as client:
            client.connect(timeout_s=30.0)
            result["autopilot"] = client.autopilot.name.lower()
            result.update(fly_to_survivor(client, None, args.altitude, args.max_time, log_path))
    except MavlinkError as exc:
        result.update(outcome="error", error=str(exc))
        code = 1
    result["wall_time_s"] = round(time.monotonic() - wall0, 3)
    print(json.dumps(result))
    return code


if __name__ == "__main__":
    sys.exit(main())
