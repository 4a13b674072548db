"""The search's numbers, as JSON: detection against altitude and speed, false detections,
geolocation error, the camera's cost per frame, and the real-time factor with the camera on.

    python tools/bench_search.py --trials 40 --missions 3

- ``detection``: single passes over a survivor in a search mission's world (cylinders and
  all; s3's survivor stands beside one). For each survey height and ground speed the
  vehicle passes with the survivor at a random cross-track offset up to half the lane
  spacing the lawnmower leaves at that height (the worst a lawnmower leaves), frames at the
  camera's rate along a straight line through the camera's footprint; every frame is
  rendered, JPEG-coded and decoded, detected, geolocated and fused exactly as the agent
  does. Found: a confident estimate within ``--found-radius`` of the truth. The vehicle is
  placed along the pass kinematically (the gimbal keeps the camera level, and the renderer
  has no motion blur), so speed acts only through the number of looks.
- ``false_detections``: the same passes with the survivor taken out of the world: raw
  fixes and confident estimates per square kilometre of ground imaged.
- ``geolocation_error_m``: each fix's and each found estimate's distance from the truth.
- ``per_frame_ms``: render (PyBullet's tiny renderer and the thermal model), JPEG encode,
  decode and detection, medians of this process's CPU time (``time.process_time``: what a
  frame costs, whatever share of the CPU other load leaves).
- ``missions``: whole s2 missions in one process (physics, MAVLink, camera, detector,
  policy): simulated time over this process's CPU time (the real-time factor one free core
  gives; target 20x) and over wall time (what this machine gave under its load).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time

import cv2
import numpy as np
import pybullet as p

from agents.perception.camera_model import CameraModel
from agents.perception.detector import ThermalDetector
from agents.perception.estimate import SurvivorEstimate
from agents.perception.geolocate import geolocate
from agents.search.report import summarise
from agents.search.search_config import load_search_config
from sar_common.provenance import machine_info
from uav_sar_sim.frames import enu_to_ned
from uav_sar_sim.sim import Simulator


def _median(v):
    return statistics.median(v) if v else math.nan


def _p95(v):
    v = sorted(v)
    return v[min(len(v) - 1, math.ceil(0.95 * len(v)) - 1)] if v else math.nan


def _pass(sim, cam, det, height, speed, offset, heading, timing, found_radius):
    """One straight pass; (found, fixes, error of the estimate, errors of fixes, km2)."""
    cfg = sim.camera.cfg
    sx, sy = sim.layout.survivor
    tn, te, _ = enu_to_ned(sx, sy, 0.0)
    across, along = cam.footprint_m(height)
    half = along / 2.0 + 2.0
    ch, sh = math.cos(heading), math.sin(heading)  # heading: from north, clockwise
    step = speed / cfg.rate_hz
    est = SurvivorEstimate()
    fix_errors = []
    fixes = 0
    t = 0.0
    s = -half
    while s <= half:
        n = tn + s * ch - offset * sh
        e = te + s * sh + offset * ch
        yaw_enu = math.pi / 2.0 - heading
        p.resetBasePositionAndOrientation(
            sim.body,
            [e, n, height],
            p.getQuaternionFromEuler([0.0, 0.0, yaw_enu]),
            physicsClientId=sim.client,
        )
        sim._read_body()
        t0 = time.process_time()
        img = sim.render_camera()
        t1 = time.process_time()
        jpeg = sim.camera.encode(img)
        t2 = time.process_time()
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_UNCHANGED)
        t3 = time.process_time()
        area = (2.5 * cam.fx / height) ** 2
        found = det.detect(img, area)
        t4 = time.process_time()
        timing["render"].append(t1 - t0)
        timing["encode"].append(t2 - t1)
        timing["decode"].append(t3 - t2)
        timing["detect"].append(t4 - t3)
        for d in found:
            fix = geolocate(cam, d.u, d.v, (n, e, -height), (0.0, 0.0, heading), height, t)
            if fix is None:
                continue
            fixes += 1
            est.add(fix)
            fix_errors.append(math.hypot(fix.north - tn, fix.east - te))
        t += 1.0 / cfg.rate_hz
        s += step
    best = est.best
    error = math.hypot(best.mean[0] - tn, best.mean[1] - te) if best is not None else math.inf
    confident = est.confident
    km2 = (2.0 * half + along) * across * 1e-6
    return confident and error <= found_radius, fixes, confident, error, fix_errors, km2


def detection_table(args) -> dict:
    cfg = load_search_config(args.mission)
    det = ThermalDetector()
    rng = np.random.default_rng(args.seed)
    timing = {"render": [], "encode": [], "decode": [], "detect": []}
    table, false_fix, false_est, km2_empty = [], 0, 0, 0.0
    fix_errors, est_errors = [], []
    with Simulator(args.mission, seed=args.seed) as sim:
        c = sim.camera.cfg
        cam = CameraModel(c.width, c.height, c.fx, c.fx, c.pitch_deg, c.stabilised)
        for height in args.heights:
            across = cam.footprint_m(height)[0]
            spacing = across * (1.0 - cfg.overlap)
            for speed in args.speeds:
                hits = 0
                for _ in range(args.trials):
                    sim.reset(seed=int(rng.integers(0, 2**31 - 1)))
                    off = float(rng.uniform(-spacing / 2.0, spacing / 2.0))
                    heading = float(rng.uniform(-math.pi, math.pi))
                    ok, _, _, err, errs, _ = _pass(
                        sim, cam, det, height, speed, off, heading, timing, args.found_radius
                    )
                    hits += ok
                    fix_errors += errs
                    if ok:
                        est_errors.append(err)
                table.append(
                    {
                        "height_m": height,
                        "speed_mps": speed,
                        "lane_spacing_m": round(spacing, 1),
                        "trials": args.trials,
                        "probability_of_detection": hits / args.trials,
                    }
                )
        for _ in range(args.trials):
            sim.reset(seed=int(rng.integers(0, 2**31 - 1)))
            p.resetBasePositionAndOrientation(
                sim.scene.survivor, [5000, 5000, -50], [0, 0, 0, 1], physicsClientId=sim.client
            )
            height = cfg.altitude_m
            spacing = cam.footprint_m(height)[0] * (1.0 - cfg.overlap)
            off = float(rng.uniform(-spacing / 2.0, spacing / 2.0))
            _, fixes, confident, _, _, km2 = _pass(
                sim,
                cam,
                det,
                height,
                cfg.speed_mps,
                off,
                float(rng.uniform(-math.pi, math.pi)),
                timing,
                args.found_radius,
            )
            false_fix += fixes
            false_est += confident
            km2_empty += km2
    ms = {k: round(1e3 * _median(v), 3) for k, v in timing.items()}
    ms["total"] = round(sum(ms.values()), 3)
    return {
        "detection": table,
        "false_detections": {
            "passes": args.trials,
            "km2_imaged": round(km2_empty, 4),
            "fixes": false_fix,
            "confident_estimates": false_est,
            "fixes_per_km2": false_fix / km2_empty,
            "estimates_per_km2": false_est / km2_empty,
        },
        "geolocation_error_m": {
            "fixes": len(fix_errors),
            "fix_median": _median(fix_errors),
            "fix_p95": _p95(fix_errors),
            "estimates": len(est_errors),
            "estimate_median": _median(est_errors),
            "estimate_p95": _p95(est_errors),
        },
        "per_frame_ms": ms,
        "frames_timed": len(timing["render"]),
    }


def missions(args) -> dict:
    from agents.search.runner import SearchRunner

    runner = SearchRunner(args.mission, args.policy, say=lambda s: None)
    sim = runner.port.vehicle.sim

    def truth():
        x, y = sim.survivor.position
        return y, x

    results, rtf, rtf_wall = [], [], []
    try:
        for k in range(args.missions):
            t0, c0 = time.perf_counter(), time.process_time()
            r = runner.episode(args.seed_base + k, truth=truth)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            results.append(r)
            rtf.append(r.mission_time_s / cpu)
            rtf_wall.append(r.mission_time_s / wall)
    finally:
        runner.close()
    out = summarise(results)
    out["real_time_factor_cpu_median"] = _median(rtf)
    out["real_time_factor_cpu_each"] = [round(x, 1) for x in rtf]
    out["real_time_factor_wall_each"] = [round(x, 1) for x in rtf_wall]
    out["real_time_factor_target"] = 20.0
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mission", default="s2", help="search mission whose world and camera")
    ap.add_argument("--policy", default="agents/policies/ahp_td3.pt")
    ap.add_argument("--heights", type=float, nargs="+", default=[55.0, 60.0, 80.0, 100.0, 120.0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[4.0, 8.0, 12.0, 16.0, 20.0])
    ap.add_argument("--trials", type=int, default=40, help="passes per height and speed")
    ap.add_argument("--found-radius", type=float, default=3.0, help="m from the truth")
    ap.add_argument("--missions", type=int, default=3, help="whole missions for the RTF")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seed-base", type=int, default=2_000_000)
    args = ap.parse_args(argv)
    if args.trials < 1 or args.missions < 0:
        ap.error("--trials must be at least 1 and --missions at least 0")
    t0 = time.perf_counter()
    out = {
        "mission": args.mission,
        "cpu": machine_info()["cpu"],
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
    }
    out.update(detection_table(args))
    if args.missions:
        out["missions"] = missions(args)
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
