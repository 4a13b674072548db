"""Closed-loop step responses of the vehicle (velocity, altitude, yaw), as JSON.

The numbers in docs/MODEL.md come from this script; tests/test_controller.py holds
the vehicle to bounds on the same measurements.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info
from uav_sar_sim.mission import load_mission
from uav_sar_sim.probes.response import record, step_metrics
from uav_sar_sim.sim import Simulator
from uav_sar_sim.state import Setpoint


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("--seed", type=int, default=3, help="world seed")
    args = ap.parse_args(argv)
    m = load_mission("e1")
    m = dataclasses.replace(m, world=dataclasses.replace(m.world, cylinders=0))
    sim = Simulator(m, seed=args.seed)
    yaw = sim.layout.start_yaw
    out: dict[str, object] = {}
    for speed in (5.0, 10.0, 22.0):
        sim.reset(seed=args.seed)
        sp = Setpoint.velocity(speed * math.cos(yaw), speed * math.sin(yaw), 10.0, yaw)
        t, v = record(sim, sp, 14.0, lambda s: s.horizontal_speed)
        alt_dev = max(abs(s - 10.0) for s in record(sim, sp, 5.0, lambda s: s.position[2])[1])
        out[f"velocity_0_to_{speed:g}_mps"] = step_metrics(t, v, 0.0, speed).as_dict()
        out[f"altitude_error_at_{speed:g}_mps_m"] = round(alt_dev, 4)
    sim.reset(seed=args.seed)
    sp = Setpoint.velocity(40 * math.cos(yaw), 40 * math.sin(yaw), 10.0, yaw)
    _, v = record(sim, sp, 14.0, lambda s: s.horizontal_speed)
    out["commanded_40_mps_peak_speed_mps"] = round(max(v), 3)
    sim.reset(seed=args.seed)
    x, y, _ = sim.state.position
    t, z = record(sim, Setpoint.position(x, y, 15.0, yaw), 8.0, lambda s: s.position[2])
    out["altitude_10_to_15_m"] = step_metrics(t, z, 10.0, 15.0).as_dict()
    t, psi = record(sim, Setpoint.position(x, y, 15.0, yaw + 1.5), 5.0, lambda s: s.euler[2])
    unwrapped = [yaw + math.atan2(math.sin(p - yaw), math.cos(p - yaw)) for p in psi]
    out["yaw_step_1.5_rad"] = step_metrics(t, unwrapped, yaw, yaw + 1.5).as_dict()
    sim.close()
    out["machine"] = machine_info()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
