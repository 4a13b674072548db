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
too (``pybullet_us_per_control_step``, by PyBullet's function names, whether the
code calls ``p.name`` or a module-level alias): their sum is the part no Python
change can remove, ``pybullet_only_control_steps_per_s`` the rate if everything else
took no time, and ``python_us_per_physics_step`` the rest of a control step spread
over its physics steps. Run from another checkout (``PYTHONPATH=OLD python
tools/bench_sim.py``), the same file measures older code the same way. The timers
cost something of their own: ``instrumented_overhead_pct`` says how much.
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
from sar_common.provenance import machine_info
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


def fly_circles(sim: Simulator, steps: int) -> float:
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
    return steps / fly_circles(sim, steps)


SIM_MODULES = (sim_module, quad_module, lidar_module)
"""The modules whose calls into PyBullet are timed: through ``p.`` and module aliases."""


class _TimedPyBullet:
    """Stands in for the ``pybullet`` module: each function comes back timed."""

    def __init__(self, timed: Callable[[Callable[..., Any]], Callable[..., Any]]) -> None:
        self._timed = timed

    def __getattr__(self, name: str) -> Any:
        value = getattr(p, name)
        if callable(value):
            value = self._timed(value)
        setattr(self, name, value)  # found once, then a plain attribute
        return value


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
    calls: dict[str, float] = {}
    clock = time.perf_counter

    def timed(table: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        table.setdefault(key, 0.0)

        def run(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            out = fn(*args, **kwargs)
            table[key] += clock() - t0
            return out

        return run

    def timed_call(fn: Callable[..., Any]) -> Callable[..., Any]:
        return timed(calls, fn.__name__, fn)

    methods = [(cls, name, stage, vars(cls)[name]) for cls, name, stage in _stage_methods(sim)]
    # every module-level name bound to pybullet or to one of its functions
    bound = [
        (module, name, value)
        for module in SIM_MODULES
        for name, value in vars(module).items()
        if value is p
        or (callable(value) and getattr(p, getattr(value, "__name__", ""), None) is value)
    ]
    sim.reset(seed=seed)
    for cls, name, stage, fn in methods:
        setattr(cls, name, timed(totals, stage, fn))
    for module, name, value in bound:
        setattr(module, name, _TimedPyBullet(timed_call) if value is p else timed_call(value))
    try:
        wall = fly_circles(sim, steps)
    finally:
        for cls, name, _, fn in methods:
            setattr(cls, name, fn)
        for module, name, value in bound:
            setattr(module, name, value)
    totals["physics"] = calls.get("stepSimulation", 0.0)
    totals["events"] -= totals["survivor"]  # the control tick holds the survivor's update
    stages = {k: v / steps * 1e6 for k, v in totals.items()}
    stages["loop"] = wall / steps * 1e6 - sum(stages.values())
    return wall, stages, {k: v / steps * 1e6 for k, v in sorted(calls.items())}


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
    names = sorted({k for c in pybullet for k in c})
    calls = {k: round(statistics.median(c.get(k, 0.0) for c in pybullet), 1) for k in names}
    in_pybullet = statistics.median(sum(c.values()) for c in pybullet)
    python_us = statistics.median(
        1e6 / r - sum(c.values()) for r, c in zip(staged_rates, pybullet, strict=True)
    )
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
        "python_us_per_physics_step": round(python_us / sim.substeps, 2),
        "pybullet_only_control_steps_per_s": round(1e6 / in_pybullet, 1),
        "instrumented_control_steps_per_s": round(staged_med, 1),
        "instrumented_overhead_pct": round(100.0 * (med / staged_med - 1.0), 1),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    sim.close()
    out["machine"] = machine_info()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
