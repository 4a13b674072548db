"""Simulator speed: control steps per second of one process, and where the time goes, as JSON.

    python tools/bench_sim.py --runs 7

Each run resets an E2 episode and flies ``--steps`` control periods (10 Hz control,
240 Hz physics with the attitude and rate loops at the physics rate, 72-beam lidar at
10 Hz) on a slowly turning velocity setpoint at 12 m/s, so the lidar sees cylinders
come and go. The median of the runs is reported, with a bare ``stepSimulation`` of
the same world (the vehicle hovering) as the floor that PyBullet itself sets.

The breakdown comes from separate runs of the same episodes with a timer around
each stage (``stages_us_per_control_step``, medians over the runs): ``physics`` is
PyBullet's step, ``controller`` the cascade, ``forces`` motors and the body wrench,
``body_state`` reading the body back, ``contacts`` contact detection and its events,
``lidar`` the scan, ``survivor`` the human model, ``battery`` the pack, ``events``
the rest of the control tick (arrival, area, battery events) and ``loop`` what no
stage holds (the physics loop itself). Every call into PyBullet inside them is timed
too (``pybullet_us_per_control_step``): their sum is the part no Python change can
remove, and ``pybullet_only_control_steps_per_s`` the rate if everything else took
no time. The timers cost something of their own: ``instrumented_overhead_pct`` says
how much.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import pybullet as p

import uav_sar_sim.lidar as lidar_module
import uav_sar_sim.quadrotor as quad_module
import uav_sar_sim.sim as sim_module
from sar_common.cli_help import HelpFormatter
from uav_sar_sim.sim import Simulator
from uav_sar_sim.state import Setpoint

STAGES = (
    "physics",
    "controller",
    "forces",
    "body_state",
    "contacts",
    "lidar",
    "survivor",
    "battery",
    "events",
)


def fly(sim: Simulator, steps: int) -> float:
    """Fly the benchmark's setpoints for ``steps`` control periods; seconds taken."""
    t0 = time.perf_counter()
    for k in range(steps):
        a = 0.02 * k
        sim.set_setpoint(Setpoint.velocity(12 * math.cos(a), 12 * math.sin(a), 10.0, a))
        sim.step()
    return time.perf_counter() - t0


def run_once(sim: Simulator, seed: int, steps: int) -> float:
    """Control steps per second of one episode."""
    sim.reset(seed=seed)
    return steps / fly(sim, steps)


PYBULLET_CALLS = (
    (sim_module, "_step_simulation"),
    (sim_module, "_get_pose"),
    (sim_module, "_get_velocity"),
    (sim_module, "_to_matrix"),
    (sim_module, "_get_contacts"),
    (quad_module, "_apply_force"),
    (quad_module, "_apply_torque"),
    (lidar_module, "_ray_test_batch"),
)


def _stage_methods(sim: Simulator) -> tuple[tuple[type, str, str], ...]:
    """(class, method, stage) for every timed method of the simulator's parts."""
    return (
        (type(sim.controller), "update", "controller"),
        (type(sim.controller), "update_attitude", "controller"),
        (type(sim.quad), "apply", "forces"),
        (type(sim.battery), "drain", "battery"),
        (type(sim.survivor), "update", "survivor"),
        (type(sim.lidar), "scan", "lidar"),
        (Simulator, "_read_body", "body_state"),
        (Simulator, "_contacts", "contacts"),
        (Simulator, "_control_tick", "events"),
    )


def staged_run(
    sim: Simulator, seed: int, steps: int
) -> tuple[float, dict[str, float], dict[str, float]]:
    """One episode with every stage timed, and every call into PyBullet inside them.

    Returns the seconds taken and two maps of microseconds per control step: per
    stage, and per PyBullet function. Each stage's method is replaced on its class by
    a timed wrapper, and each PyBullet function in the module that calls it; all are
    put back afterwards."""
    totals = dict.fromkeys(STAGES, 0.0)
    calls = {name.lstrip("_"): 0.0 for _, name in PYBULLET_CALLS}
    clock = time.perf_counter

    def timed(table: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            out = fn(*args, **kwargs)
            table[key] += clock() - t0
            return out

        return run

    methods = [(cls, name, stage, vars(cls)[name]) for cls, name, stage in _stage_methods(sim)]
    functions = [(module, name, getattr(module, name)) for module, name in PYBULLET_CALLS]
    sim.reset(seed=seed)
    for cls, name, stage, fn in methods:
        setattr(cls, name, timed(totals, stage, fn))
    for module, name, fn in functions:
        setattr(module, name, timed(calls, name.lstrip("_"), fn))
    try:
        wall = fly(sim, steps)
    finally:
        for cls, name, _, fn in methods:
            setattr(cls, name, fn)
        for module, name, fn in functions:
            setattr(module, name, fn)
    totals["physics"] = calls["step_simulation"]
    totals["events"] -= totals["survivor"]  # the control tick holds the survivor's update
    stages = {k: v / steps * 1e6 for k, v in totals.items()}
    stages["loop"] = wall / steps * 1e6 - sum(stages.values())
    return wall, stages, {k: v / steps * 1e6 for k, v in calls.items()}


def bare_physics(sim: Simulator, steps: int) -> float:
    """Physics steps per second of PyBullet alone, the vehicle held up by its weight."""
    sim.reset(seed=1)
    weight = (0.0, 0.0, sim.airframe.mass_kg * 9.81)
    c, body = sim.client, sim.body
    t0 = time.perf_counter()
    for _ in range(steps):
        p.applyExternalForce(body, -1, weight, sim.pos, p.WORLD_FRAME, c)
        p.stepSimulation(c)
    return steps / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("--mission", default="e2", help="mission (name or TOML path)")
    ap.add_argument("--runs", type=int, default=7, help="timed runs (the median is reported)")
    ap.add_argument("--steps", type=int, default=1000, help="control steps per run")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.steps < 1:
        ap.error("--runs and --steps must be at least 1")
    sim = Simulator(args.mission, seed=0)
    run_once(sim, 0, 100)  # warm up
    rates, staged, pybullet, staged_rates = [], [], [], []
    for seed in range(1, args.runs + 1):
        rates.append(run_once(sim, seed, args.steps))
        wall, stages, calls = staged_run(sim, seed, args.steps)
        staged.append(stages)
        pybullet.append(calls)
        staged_rates.append(args.steps / wall)
    bare = statistics.median(bare_physics(sim, 20000) for _ in range(3))
    med = statistics.median(rates)
    staged_med = statistics.median(staged_rates)
    stages = {k: round(statistics.median(s[k] for s in staged), 1) for k in staged[0]}
    calls = {k: round(statistics.median(c[k] for c in pybullet), 1) for k in pybullet[0]}
    in_pybullet = statistics.median(sum(c.values()) for c in pybullet)
    out = {
        "mission": args.mission,
        "physics_hz": sim.physics_hz,
        "control_hz": sim.mission.sim.control_hz,
        "lidar_beams": sim.mission.lidar.beams,
        "lidar_range_m": sim.mission.lidar.range_m,
        "runs": args.runs,
        "control_steps_per_s": round(med, 1),
        "control_steps_per_s_runs": [round(r, 1) for r in rates],
        "control_step_us": round(1e6 / med, 1),
        "physics_steps_per_s": round(med * sim.substeps, 1),
        "real_time_factor": round(med / sim.mission.sim.control_hz, 1),
        "bare_pybullet_steps_per_s": round(bare, 1),
        "stages_us_per_control_step": stages,
        "pybullet_us_per_control_step": calls,
        "pybullet_share_pct": round(100.0 * in_pybullet * staged_med / 1e6, 1),
        "pybullet_only_control_steps_per_s": round(1e6 / in_pybullet, 1),
        "instrumented_control_steps_per_s": round(staged_med, 1),
        "instrumented_overhead_pct": round(100.0 * (med / staged_med - 1.0), 1),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    sim.close()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
