"""Lockstep control steps per second: in-process API vs in-memory MAVLink vs UDP (two processes).

    python tools/bench_mavlink.py --steps 1000 --runs 3

All three run the same episode (mission, seed, airborne, hovering in place)
for the same number of control steps in the same run of this tool:

- ``in_process``: ``uav_sar_sim.sim.Simulator.step()`` called directly.
- ``memory``: ``start_in_process`` and ``MavlinkClient.step()`` over the
  in-memory link (encoded MAVLink both ways, one process).
- ``udp``: ``python -m uav_sar_sim --lockstep`` as a separate process and
  ``MavlinkClient.step()`` over loopback UDP.

Also the round-trip latency of one lockstep step over UDP (setpoint sent to
its telemetry frame parsed, one simulator step included), p50 and p99, and the
in-process step time for comparison. Prints the medians over ``--runs`` as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from agents.mavlink_client import MavlinkClient, VelocitySetpoint
from agents.sim_process import SimProcess
from agents.sim_world import SimWorldControl
from sar_common.cli_help import HelpFormatter

WARMUP = 20


def bench_in_process(mission: str, seed: int, steps: int) -> dict:
    from uav_sar_sim.sim import Simulator
    from uav_sar_sim.state import Setpoint

    sim = Simulator(mission, seed=seed)
    try:
        st = sim.reset(seed=seed, airborne=True)
        x, y, z = st.position
        sim.set_setpoint(Setpoint.hold(x, y, z, st.euler[2]))
        for _ in range(WARMUP):
            sim.step()
        per = []
        t_start = time.perf_counter()
        for _ in range(steps):
            t0 = time.perf_counter()
            sim.step()
            per.append(time.perf_counter() - t0)
        wall = time.perf_counter() - t_start
    finally:
        sim.close()
    return {"steps_per_s": steps / wall, "step_p50_us": _pct(per, 50) * 1e6}


def _client_steps(client: MavlinkClient, steps: int) -> tuple[float, list[float]]:
    world = SimWorldControl(client)
    t = world.reset(airborne=True, offboard=True)
    sp = VelocitySetpoint(0.0, 0.0, 0.0, t.yaw)
    for _ in range(WARMUP):
        client.step(sp)
    per = []
    step = client.step
    clock = time.perf_counter
    t_start = clock()
    for _ in range(steps):
        t0 = clock()
        step(sp)
        per.append(clock() - t0)
    return steps / (clock() - t_start), per


def bench_memory(mission: str, seed: int, steps: int) -> dict:
    from uav_sar_sim.mavlink import start_in_process

    vehicle, endpoint = start_in_process(mission, seed, lockstep=True, autopilot="px4")
    client = MavlinkClient(endpoint, lockstep=True)
    try:
        client.connect(timeout_s=10.0)
        rate, per = _client_steps(client, steps)
    finally:
        client.close()
        vehicle.close()
    return {"steps_per_s": rate, "step_p50_us": _pct(per, 50) * 1e6}


def bench_udp(mission: str, seed: int, steps: int) -> dict:
    client = MavlinkClient("udpin:127.0.0.1:0", lockstep=True)
    sim = SimProcess(client.local_address[1], mission=mission, seed=seed, lockstep=True)
    try:
        sim.start()
        client.connect(timeout_s=30.0)
        rate, per = _client_steps(client, steps)
    finally:
        client.close()
        sim.stop()
    return {
        "steps_per_s": rate,
        "rtt_p50_us": _pct(per, 50) * 1e6,
        "rtt_p99_us": _pct(per, 99) * 1e6,
    }


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100.0 * (len(s) - 1))))]


def _median(runs: list[dict], key: str) -> float:
    return round(statistics.median(r[key] for r in runs), 1)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter)
    p.add_argument("--mission", default="e2", help="mission (name or TOML path)")
    p.add_argument("--seed", type=int, default=0, help="world seed")
    p.add_argument("--steps", type=int, default=1000, help="lockstep control steps per run")
    p.add_argument("--runs", type=int, default=3, help="runs per transport (median reported)")
    args = p.parse_args(argv)

    runs: dict[str, list[dict]] = {"in_process": [], "memory": [], "udp": []}
    for _ in range(args.runs):
        runs["in_process"].append(bench_in_process(args.mission, args.seed, args.steps))
        runs["memory"].append(bench_memory(args.mission, args.seed, args.steps))
        runs["udp"].append(bench_udp(args.mission, args.seed, args.steps))
    ip = _median(runs["in_process"], "steps_per_s")
    mem = _median(runs["memory"], "steps_per_s")
    udp = _median(runs["udp"], "steps_per_s")
    result = {
        "mission": args.mission,
        "seed": args.seed,
        "steps": args.steps,
        "runs": args.runs,
        "in_process_steps_per_s": ip,
        "memory_steps_per_s": mem,
        "udp_steps_per_s": udp,
        "memory_over_in_process": round(mem / ip, 3),
        "udp_over_in_process": round(udp / ip, 3),
        "udp_target_met": udp >= 0.5 * ip,
        "in_process_step_p50_us": _median(runs["in_process"], "step_p50_us"),
        "memory_step_p50_us": _median(runs["memory"], "step_p50_us"),
        "udp_rtt_p50_us": _median(runs["udp"], "rtt_p50_us"),
        "udp_rtt_p99_us": _median(runs["udp"], "rtt_p99_us"),
        "all_runs": runs,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
