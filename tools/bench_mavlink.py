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
in-process step time for comparison. ``*_mavlink_us_per_step`` is what a step
costs over that link beyond ``Simulator.step()`` (from the step rates);
``memory_stages_us`` splits a step over the in-memory link into ``STAGES``
(a second, timed run after the untimed one; "mavlink" there is the step less
``sim_step`` and ``vehicle_step``). ``*_target_met``: the rate is at least
``MEMORY_TARGET`` / ``UDP_TARGET`` of in-process. Prints the medians over
``--runs`` as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from agents.link.mavlink_client import MavlinkClient, VelocitySetpoint
from agents.sim.sim_process import SimProcess
from agents.sim.sim_world import SimWorldControl
from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info

WARMUP = 20
MEMORY_TARGET = 0.85
UDP_TARGET = 0.8
"""Steps per second over the in-memory link and over UDP, as fractions of in-process."""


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
        stages = _stage_costs(vehicle, client, mission, steps)
    finally:
        client.close()
        vehicle.close()
    return {"steps_per_s": rate, "step_p50_us": _pct(per, 50) * 1e6, "stages_us": stages}


STAGES = {
    "agent_encode": "the client packs its SET_POSITION_TARGET_LOCAL_NED (and a GCS HEARTBEAT a "
    "second of vehicle time)",
    "agent_send": "the rest of the client's send: its lock, the link's write and hand-over",
    "vehicle_parse": "the vehicle finds, checks and decodes the packets of the chunk",
    "vehicle_dispatch": "the vehicle's handlers: the setpoint checked, converted, given to "
    "the autopilot",
    "sim_step": "Simulator.step() (the physics, not MAVLink)",
    "vehicle_step": "the autopilot, world-control events, mission and geofence around the step",
    "telemetry_build": "the due streams filled from the simulator's state",
    "telemetry_encode": "the frame's messages packed (Outbox.send)",
    "frame_send": "the frame written to the link (Outbox.flush)",
    "agent_receive": "the client reads the frame off the link",
    "agent_parse": "the client checks and decodes the frame's packets",
    "agent_dispatch": "the client folds each message into its telemetry",
    "agent_snapshot": "the telemetry snapshot step() returns (Telemetry.copy)",
    "agent_other": "the rest of MavlinkClient.step: polling, counting frames owed",
    "observation_build": "the policy's observation from the snapshot (not part of step(); "
    "timed over the run's snapshots afterwards, as numpy's AVX-512 kernels between two "
    "steps slow the second one down)",
}
"""Where a lockstep control step over the in-memory link spends its time (JSON "stages_us")."""


def _stage_costs(vehicle, client: MavlinkClient, mission: str, steps: int) -> dict:
    """Mean microseconds per control step of each of ``STAGES`` over ``steps`` more steps.

    Each stage is timed by wrapping the function that does it, so this run is a
    little slower than the untimed one before it (about a microsecond per
    wrapped call); "wrapped_total" and "step" let a reader see how much.
    """
    import agents.link.mavlink_connection as connection
    from agents.env.mission_info import load_mission_info
    from agents.env.observation import lidar_ranges, observe
    from agents.link.vehicle_telemetry import Telemetry

    clock = time.perf_counter
    acc: dict[str, float] = {}
    undo: list = []

    def wrap(owner, name: str, key: str, on_class: bool = False) -> None:
        inner = getattr(owner, name)

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                acc[key] = acc.get(key, 0.0) + clock() - t0

        if on_class:
            undo.append((owner, name, inner))
        setattr(owner, name, timed)

    wrap(connection, "pack", "encode", on_class=True)
    wrap(client.connection._transport, "write", "write")
    wrap(vehicle, "receive", "receive")
    vehicle.link.set_receiver(vehicle.receive)
    wrap(vehicle.decoder, "decode", "vehicle_parse")
    wrap(vehicle, "advance", "advance")
    wrap(vehicle.sim, "step", "sim_step")
    wrap(vehicle.telemetry, "emit", "emit")
    for box in vehicle.outboxes:
        wrap(box, "send", "telemetry_encode")
    wrap(vehicle, "flush", "flush")
    wrap(client.connection._transport, "read", "agent_receive")
    wrap(client.connection, "_parse", "agent_parse")
    wrap(client.connection, "_dispatch", "agent_dispatch")
    wrap(Telemetry, "copy", "agent_snapshot", on_class=True)
    info = load_mission_info(mission)
    t = client.telemetry
    sp = VelocitySetpoint(0.0, 0.0, 0.0, t.yaw)
    step = client.step
    try:
        for _ in range(WARMUP):
            step(sp)
        acc.clear()
        t_start = clock()
        snapshots = [step(sp) for _ in range(steps)]
        total = clock() - t_start
    finally:
        for owner, name, inner in undo:
            setattr(owner, name, inner)
    t_start = clock()
    for tel in snapshots:
        observe(tel, info, lidar_ranges(tel, info))
    observe_s = clock() - t_start
    g = acc.get
    out = {
        "agent_encode": g("encode", 0.0),
        "agent_send": g("write", 0.0) - g("receive", 0.0),
        "vehicle_parse": g("vehicle_parse", 0.0),
        "vehicle_dispatch": g("receive", 0.0)
        - g("vehicle_parse", 0.0)
        - g("advance", 0.0)
        - g("flush", 0.0),
        "sim_step": g("sim_step", 0.0),
        "vehicle_step": g("advance", 0.0) - g("sim_step", 0.0) - g("emit", 0.0),
        "telemetry_build": g("emit", 0.0) - g("telemetry_encode", 0.0),
        "telemetry_encode": g("telemetry_encode", 0.0),
        "frame_send": g("flush", 0.0),
        "agent_receive": g("agent_receive", 0.0),
        "agent_parse": g("agent_parse", 0.0),
        "agent_dispatch": g("agent_dispatch", 0.0),
        "agent_snapshot": g("agent_snapshot", 0.0),
    }
    out["agent_other"] = total - sum(out.values())
    stages = {k: round(v / steps * 1e6, 1) for k, v in out.items()}
    stages["observation_build"] = round(observe_s / steps * 1e6, 1)
    stages["step"] = round(total / steps * 1e6, 1)
    stages["mavlink"] = round((total - out["sim_step"] - out["vehicle_step"]) / steps * 1e6, 1)
    return stages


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
        "targets": {"memory_over_in_process": MEMORY_TARGET, "udp_over_in_process": UDP_TARGET},
        "memory_target_met": mem >= MEMORY_TARGET * ip,
        "udp_target_met": udp >= UDP_TARGET * ip,
        "memory_mavlink_us_per_step": round(1e6 / mem - 1e6 / ip, 1),
        "udp_mavlink_us_per_step": round(1e6 / udp - 1e6 / ip, 1),
        "in_process_step_p50_us": _median(runs["in_process"], "step_p50_us"),
        "memory_step_p50_us": _median(runs["memory"], "step_p50_us"),
        "udp_rtt_p50_us": _median(runs["udp"], "rtt_p50_us"),
        "udp_rtt_p99_us": _median(runs["udp"], "rtt_p99_us"),
        "memory_stages_us": {
            k: round(statistics.median(r["stages_us"][k] for r in runs["memory"]), 1)
            for k in runs["memory"][0]["stages_us"]
        },
        "all_runs": runs,
    }
    result["machine"] = machine_info()
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
