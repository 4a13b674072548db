"""The observation vector and the lidar ranges, against the plain numpy formulation they
replaced (same floats bit for bit), with unknown, infinite and out-of-range inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agents.env.ahp import CategoryThresholds, categorize
from agents.env.mission_info import load_mission_info
from agents.env.observation import lidar_ranges, observe, survivor_offset
from agents.link.vehicle_telemetry import Telemetry

INFO = load_mission_info("e2")


def reference_ranges(tel: Telemetry) -> np.ndarray:
    r = np.asarray(tel.lidar_ranges_m, dtype=np.float64)
    if r.size != INFO.lidar_beams:
        return np.full(INFO.lidar_beams, INFO.lidar_range_m)
    return np.where(np.isfinite(r), np.minimum(r, INFO.lidar_range_m), INFO.lidar_range_m)


def reference_observe(tel: Telemetry) -> np.ndarray:
    hx, hy = INFO.half_size_m
    side, diag, vmax = 2.0 * max(hx, hy), 2.0 * math.hypot(hx, hy), INFO.max_speed_mps
    n, e, _ = tel.position_ned
    vn, ve, _ = tel.velocity_ned
    dn, de = survivor_offset(tel)
    c, s = math.cos(tel.yaw), math.sin(tel.yaw)
    fwd, right = c * dn + s * de, -s * dn + c * de
    svn, sve, _ = tel.survivor_velocity_ned
    b = tel.battery_remaining
    head = np.array(
        [
            *(n / hx, e / hy, vn / vmax, ve / vmax, s, c, 1.0 if math.isnan(b) else b),
            *(svn / 4.0, sve / 4.0, tel.survivor_position_ned[0] / hx),
            *(tel.survivor_position_ned[1] / hy, fwd / side, right / side),
            *(math.hypot(dn, de) / diag, fwd / 20.0, right / 20.0),
            *((c * vn + s * ve) / vmax, (-s * vn + c * ve) / vmax),
        ]
    )
    obs = np.concatenate([head, reference_ranges(tel) / INFO.lidar_range_m])
    np.nan_to_num(obs, copy=False, nan=0.0)
    return np.clip(obs, -1.0, 1.0).astype(np.float32)


def telemetries(count: int, seed: int) -> list[Telemetry]:
    """Random snapshots, some with unknown (NaN), infinite, negative-zero and far values."""
    rng = np.random.default_rng(seed)
    specials = [math.nan, math.inf, -math.inf, -0.0, 0.0, 1e6, -1e6]
    out = []
    for i in range(count):
        scale = 400.0 if i % 3 else 5.0

        def v3(scale: float = scale) -> tuple[float, float, float]:
            return tuple(float(x) for x in rng.normal(0.0, scale, 3))  # type: ignore[return-value]

        ranges = [float(x) for x in rng.uniform(0.0, 40.0, INFO.lidar_beams)]
        tel = Telemetry(
            position_ned=v3(),
            velocity_ned=v3(8.0),
            attitude=(0.0, 0.0, float(rng.uniform(-4.0, 4.0))),
            battery_remaining=float(rng.uniform(0.0, 1.0)),
            lidar_ranges_m=tuple(ranges),
        )
        tel.survivor_position_ned = v3()
        tel.survivor_velocity_ned = v3(2.0)
        if i % 4 == 0:  # special values in a few fields and beams
            for _ in range(3):
                ranges[int(rng.integers(len(ranges)))] = specials[int(rng.integers(4))]
            tel.lidar_ranges_m = tuple(ranges)
            tel.battery_remaining = math.nan
            tel.survivor_velocity_ned = (math.nan, math.nan, math.nan)
            tel.position_ned = (specials[i % len(specials)], -0.0, 0.0)
        if i % 7 == 0:
            tel.lidar_ranges_m = tuple(ranges[:10])  # wrong beam count: all at range
        out.append(tel)
    return out


def test_observation_and_ranges_equal_the_numpy_formulation_bit_for_bit() -> None:
    tels = telemetries(600, seed=4)
    assert any(not math.isfinite(r) for t in tels for r in t.lidar_ranges_m)
    for tel in tels:
        ranges = lidar_ranges(tel, INFO)
        assert ranges.dtype == np.float64
        assert ranges.tobytes() == reference_ranges(tel).tobytes()
        obs = observe(tel, INFO)
        assert obs.dtype == np.float32 and obs.shape == (18 + INFO.lidar_beams,)
        assert obs.tobytes() == reference_observe(tel).tobytes()
        assert observe(tel, INFO, ranges).tobytes() == obs.tobytes()


def test_lidar_ranges_leaves_the_telemetry_untouched() -> None:
    tel = telemetries(1, seed=5)[0]
    beams = np.array(tel.lidar_ranges_m)
    beams[[0, 5]] = math.inf, math.nan
    kept = beams.copy()
    r = lidar_ranges(dataclasses.replace(tel, lidar_ranges_m=beams), INFO)  # type: ignore[arg-type]
    assert r[0] == r[5] == INFO.lidar_range_m
    assert beams.tobytes() == kept.tobytes()


def test_categorize_one_state_agrees_with_the_array_rule() -> None:
    th = CategoryThresholds(obstacle_near_m=20.0, survivor_near_m=30.0)
    values = [0.0, 19.999, 20.0, 20.001, 29.999, 30.0, 31.0, math.inf]
    for o in values:
        for s in values:
            one = categorize(o, s, th)
            assert type(one) is int
            assert one == int(categorize(np.array([o]), np.array([s]), th)[0])
            assert one == categorize(np.float64(o), s, th)
    with pytest.raises(ValueError, match="NaN"):
        categorize(math.nan, 5.0, th)
    with pytest.raises(ValueError, match="NaN"):
        categorize(5.0, math.nan, th)
