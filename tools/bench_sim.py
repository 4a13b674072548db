"""Simulator speed: physics and control steps per second of one process, as JSON.

Each run resets an E2 episode and flies 1000 control periods (10 Hz control, 240 Hz
physics with the attitude and rate loops at the physics rate, 72-beam lidar at 10 Hz)
on a slowly turning velocity setpoint at 12 m/s, so the lidar sees cylinders come
and go. The median of the runs is reported, with a bare ``stepSimulation`` of the
same world as the floor that PyBullet itself sets.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time

import pybullet as p

from sar_common.cli_help import HelpFormatter
from uav_sar_sim.sim import Simulator
from uav_sar_sim.state import Setpoint


def run_once(sim: Simulator, seed: int, steps: int) -> float:
    sim.reset(seed=seed)
    t0 = time.perf_counter()
    for k in range(steps):
        a = 0.02 * k
        sim.set_setpoint(Setpoint.velocity(12 * math.cos(a), 12 * math.sin(a), 10.0, a))
        sim.step()
    return steps / (time.perf_counter() - t0)


def bare_physics(sim: Simulator, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        p.stepSimulation(physicsClientId=sim.client)
    return steps / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("--mission", default="e2", help="mission (name or TOML path)")
    ap.add_argument("--runs", type=int, default=7, help="timed runs (the median is reported)")
    ap.add_argument("--steps", type=int, default=1000, help="control steps per run")
    args = ap.parse_args(argv)
    sim = Simulator(args.mission, seed=0)
    run_once(sim, 0, 100)  # warm up
    rates = [run_once(sim, seed, args.steps) for seed in range(1, args.runs + 1)]
    sim.reset(seed=1)
    bare = statistics.median(bare_physics(sim, 20000) for _ in range(3))
    med = statistics.median(rates)
    out = {
        "mission": args.mission,
        "physics_hz": sim.physics_hz,
        "control_hz": sim.mission.sim.control_hz,
        "lidar_beams": sim.mission.lidar.beams,
        "lidar_range_m": sim.mission.lidar.range_m,
        "runs": args.runs,
        "control_steps_per_s": round(med, 1),
        "control_steps_per_s_runs": [round(r, 1) for r in rates],
        "physics_steps_per_s": round(med * sim.substeps, 1),
        "real_time_factor": round(med / sim.mission.sim.control_hz, 1),
        "bare_pybullet_steps_per_s": round(bare, 1),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    sim.close()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
