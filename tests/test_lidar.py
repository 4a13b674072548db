"""The lidar against the analytic distance to each cylinder."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p

from uav_sar_sim.lidar import RAY_START_M, Lidar
from uav_sar_sim.mission import load_mission
from uav_sar_sim.sim import Simulator


def analytic_ranges(x, y, yaw, cylinders, beams, range_m):
    """Nearest ray-circle intersection per beam (beam 0 forward, clockwise)."""
    out = []
    for i in range(beams):
        a = yaw - i * 2 * math.pi / beams
        dx, dy = math.cos(a), math.sin(a)
        best = range_m
        for cx, cy, r in cylinders:
            fx, fy = x - cx, y - cy
            b = fx * dx + fy * dy
            c = fx * fx + fy * fy - r * r
            disc = b * b - c
            if disc >= 0:
                t = -b - math.sqrt(disc)
                if RAY_START_M <= t < best:
                    best = t
        out.append(best)
    return out


def test_scan_matches_geometry_in_many_poses() -> None:
    sim = Simulator("e2", seed=11)
    checked_hits = 0
    rng = np.random.default_rng(0)
    for episode in range(6):
        sim.reset(seed=100 + episode)
        lay = sim.layout
        for _ in range(20):
            # teleport the vehicle to random free poses and scan there
            while True:
                x, y = rng.uniform(-95, 95, 2)
                if lay.clearance(x, y) > 1.0:
                    break
            yaw = float(rng.uniform(-math.pi, math.pi))
            z = 10.0
            orn = p.getQuaternionFromEuler([0, 0, yaw])
            p.resetBasePositionAndOrientation(sim.body, [x, y, z], orn, physicsClientId=sim.client)
            scan = sim.lidar.scan(float(x), float(y), z, yaw, 0.0)
            ref = analytic_ranges(x, y, yaw, lay.cylinders, len(scan.ranges_m), scan.range_max_m)
            np.testing.assert_allclose(scan.ranges_m, ref, atol=0.02)
            checked_hits += sum(r < scan.range_max_m for r in ref)
    assert checked_hits > 100  # the check was not vacuous
    sim.close()


def test_scan_in_flight_matches_the_state() -> None:
    sim = Simulator("e2", seed=5)
    st = sim.step()
    x, y, z = st.position
    ref = analytic_ranges(x, y, st.euler[2], sim.layout.cylinders, 72, st.lidar.range_max_m)
    np.testing.assert_allclose(st.lidar.ranges_m, ref, atol=0.02)
    assert st.lidar.angle_increment_rad == math.radians(5)
    sim.close()


def test_beam_order_is_clockwise_from_the_heading() -> None:
    m = load_mission("e1")
    m = dataclasses.replace(m, world=dataclasses.replace(m.world, cylinders=0))
    sim = Simulator(m, seed=0)
    c = sim.client
    col = p.createCollisionShape(p.GEOM_CYLINDER, radius=1.0, height=50, physicsClientId=c)
    # obstacle 10 m east of the origin; vehicle at the origin facing north (ENU yaw pi/2)
    p.createMultiBody(0, col, -1, [10.0, 0.0, 25.0], physicsClientId=c)
    scan = sim.lidar.scan(0.0, 0.0, 10.0, math.pi / 2, 0.0)
    hit = [i for i, r in enumerate(scan.ranges_m) if r < scan.range_max_m]
    assert 18 in hit  # 90 degrees clockwise from north is east: beam 18 of 72
    assert abs(scan.ranges_m[18] - 9.0) < 0.02
    assert all(abs(i - 18) <= 2 for i in hit)
    sim.close()


def test_noise_is_seeded_and_only_on_returns() -> None:
    m = load_mission("e2")
    cfg = dataclasses.replace(m.lidar, noise_std_m=0.1)
    sim = Simulator(m, seed=3)
    x, y = sim.layout.cylinders[0][0] + sim.layout.cylinders[0][2] + 5.0, sim.layout.cylinders[0][1]
    a = Lidar(sim.client, cfg, np.random.default_rng(1)).scan(x, y, 10, math.pi, 0.0)
    b = Lidar(sim.client, cfg, np.random.default_rng(1)).scan(x, y, 10, math.pi, 0.0)
    exact = sim.lidar.scan(x, y, 10, math.pi, 0.0)
    assert a.ranges_m == b.ranges_m
    diffs = [
        ra - re for ra, re in zip(a.ranges_m, exact.ranges_m, strict=True) if re < exact.range_max_m
    ]
    assert diffs and 0.0 < np.std(diffs) < 0.3
    for ra, re in zip(a.ranges_m, exact.ranges_m, strict=True):
        if re == exact.range_max_m:
            assert ra == re
    sim.close()
