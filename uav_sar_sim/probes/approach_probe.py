"""Straight, constant-speed approaches to a survivor: how the human model answers a speed.

The probe flies a point UAV straight at the survivor's current position at one ground
speed from ``start_m`` away (no obstacles, so the bearing does not matter), arrives at ``stop_m``
still at that speed and holds there, following a survivor who runs at most at the
approach speed (or gives up after ``timeout_s``). It drives ``Survivor`` as the
simulator does, once per control period, so the shares it counts (survivors who ran,
who were made uncomfortable, whose mission failed) are the model's own, free of the
quadrotor's acceleration and braking. ``tools/human_response.py`` is its command line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..events import EventKind
from ..survivor import ComfortZone, HumanProfile, Survivor


@dataclass(frozen=True)
class Approach:
    """What one approach did to the survivor."""

    fled: bool
    discomfort: bool
    human_failure: bool
    drift_m: float


def approach(
    profile: HumanProfile,
    speed_mps: float,
    seed: int,
    *,
    start_m: float = 40.0,
    stop_m: float = 3.5,
    dt_s: float = 0.1,
    timeout_s: float = 120.0,
) -> Approach:
    """One straight approach at ``speed_mps``; ``seed`` sets the survivor's tolerance."""
    if not speed_mps > 0.0:
        raise ValueError(f"speed_mps must be > 0, got {speed_mps}")
    if not 0.0 < stop_m < start_m:
        raise ValueError(f"need 0 < stop_m < start_m, got {stop_m}, {start_m}")
    s = Survivor(profile)
    s.reset(0.0, 0.0, seed=seed)
    x, y = -start_m, 0.0  # from the west along the x axis: speeds stay exact in floats
    fled = discomfort = failed = arrived = False
    stop = stop_m * (1.0 + 1e-9)  # just outside, so rounding never puts the UAV inside it
    for _ in range(int(round(timeout_s / dt_s))):
        sx, sy = s.position
        dx, dy = sx - x, sy - y
        d = math.hypot(dx, dy)
        if not arrived:
            # at the approach speed; the last step ends at stop_m, still at that speed
            step = min(speed_mps * dt_s, max(d - stop, 0.0))
            arrived = step < speed_mps * dt_s
            v = speed_mps
        else:
            # holding at stop_m: follows a survivor who runs, at the survivor's pace
            step = min(speed_mps * dt_s, max(d - stop, 0.0))
            v = step / dt_s
        ex, ey = (dx / d, dy / d) if d > 0.0 else (1.0, 0.0)
        x, y = x + step * ex, y + step * ey
        vx, vy = v * ex, v * ey
        events = s.update(dt_s, (x, y), (vx, vy))
        fled = fled or EventKind.SURVIVOR_FLEEING in events
        failed = failed or EventKind.HUMAN_FAILURE in events
        discomfort = discomfort or s.zone is not ComfortZone.COMFORT
        if v == 0.0 and not s.fleeing:
            break
    return Approach(fled, discomfort, failed, s.drift_m)


def response_curve(
    profile: HumanProfile, speeds_mps: list[float], seeds: range, **kwargs: float
) -> dict[str, list[float]]:
    """Shares of approaches (over ``seeds``) that made the survivor flee, uneasy or fail."""
    out: dict[str, list[float]] = {
        "speed_mps": list(speeds_mps),
        "flee": [],
        "discomfort": [],
        "human_failure": [],
        "mean_drift_m": [],
        "model_flee_likelihood": [],
        "safe_radius_m": [],
    }
    n = len(seeds)
    for v in speeds_mps:
        runs = [approach(profile, v, seed, **kwargs) for seed in seeds]
        out["flee"].append(sum(r.fled for r in runs) / n)
        out["discomfort"].append(sum(r.discomfort for r in runs) / n)
        out["human_failure"].append(sum(r.human_failure for r in runs) / n)
        out["mean_drift_m"].append(sum(r.drift_m for r in runs) / n)
        out["model_flee_likelihood"].append(profile.flee_likelihood_at(v))
        out["safe_radius_m"].append(profile.safe_radius_m(v))
    return out
