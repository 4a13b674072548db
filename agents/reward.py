"""The multi-objective reward of eq. 2 with AHP weights chosen by the state's category.

Pure arithmetic on what the agent can know from telemetry: no simulator here. The
four objectives follow what section III-A's text means (see docs/ENVIRONMENT.md); the
progress and terminal terms are what learning needs to find the survivor at all.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from .ahp import AHPWeights, CategoryThresholds, categorize
from .config import ConfigError, missions_dir
from .tomlread import read_table, require_numbers

EQUAL_WEIGHTS = np.full(4, 0.25)


@dataclass(frozen=True)
class RewardConfig:
    """Scales of the four objectives and the shaping terms (missions/reward.toml)."""

    scale: float
    time_ref_s: float
    energy_ref_w: float
    obstacle_range_m: float
    obstacle_scale_m: float
    flee_speed_ref_mps: float
    unsafe_proximity_m: float
    unsafe_penalty: float
    reaction_range_m: float
    comfort_speed_mps: float
    failure_speed_mps: float
    progress_weight: float
    brake_decel_mps2: float
    overspeed_weight_s: float
    arrival_bonus: float
    collision_penalty: float
    human_failure_penalty: float
    out_of_area_penalty: float
    battery_empty_penalty: float


def load_reward_config(path: str | os.PathLike[str] | None = None) -> RewardConfig:
    """Read and check missions/reward.toml (every field required, none unknown)."""
    path = Path(path) if path is not None else missions_dir() / "reward.toml"
    objectives = read_table(path, "objectives")
    shaping = read_table(path, "shaping")
    merged: dict[str, Any] = {**objectives, **shaping}
    names = [f.name for f in fields(RewardConfig)]
    values = require_numbers(path, merged, names, minimum=0.0)
    cfg = RewardConfig(**values)
    if cfg.comfort_speed_mps >= cfg.failure_speed_mps:
        raise ConfigError(f"{path}: [objectives] comfort_speed_mps must be below failure_speed_mps")
    for key in ("time_ref_s", "energy_ref_w", "obstacle_scale_m", "flee_speed_ref_mps"):
        if values[key] <= 0.0:
            raise ConfigError(f"{path}: {key} must be positive")
    return cfg


@dataclass(frozen=True)
class StepOutcome:
    """What happened in one control step, as the agent measured it (SI units)."""

    dt_s: float
    power_w: float
    min_obstacle_m: float
    survivor_distance_m: float
    previous_survivor_distance_m: float
    survivor_speed_mps: float
    uav_speed_mps: float
    previous_uav_speed_mps: float
    max_speed_mps: float
    arrived: bool = False
    collided: bool = False
    human_failed: bool = False
    out_of_area: bool = False
    battery_empty: bool = False


@dataclass(frozen=True)
class RewardTerms:
    """Every term of one step's reward; ``total`` is what the learner sees."""

    label: int
    weights: tuple[float, float, float, float]
    time: float
    energy: float
    obstacle: float
    human: float
    progress: float
    terminal: float
    total: float

    def as_dict(self) -> dict[str, float]:
        return {
            "label": self.label,
            "w_time": self.weights[0],
            "w_energy": self.weights[1],
            "w_obstacle": self.weights[2],
            "w_human": self.weights[3],
            "r_time": self.time,
            "r_energy": self.energy,
            "r_obstacle": self.obstacle,
            "r_human": self.human,
            "r_progress": self.progress,
            "r_terminal": self.terminal,
            "reward": self.total,
        }


class Reward:
    """Eq. 2 with weights from AHP (``ahp``) or fixed equal weights (``ahp=None``)."""

    def __init__(
        self,
        config: RewardConfig,
        thresholds: CategoryThresholds,
        ahp: AHPWeights | None = None,
        human_factors: bool = True,
        arrival: tuple[float, float] = (3.5, 3.0),
    ) -> None:
        """``arrival``: the mission's arrival radius (m) and speed (m/s)."""
        self.cfg = config
        self.arrival_radius_m, self.arrival_speed_mps = arrival
        self.thresholds = thresholds
        self.ahp = ahp
        self.human_factors = human_factors

    def label(self, min_obstacle_m: float, survivor_distance_m: float) -> int:
        """The state's category l1..l4 as 0..3 (paper section III-B-2)."""
        return int(categorize(min_obstacle_m, survivor_distance_m, self.thresholds))

    def overspeed(self, distance_m: float, speed_mps: float) -> float:
        """How much faster than it could brake to an arrival the UAV flies (m/s, >= 0).

        The braking envelope is the speed from which a constant deceleration
        ``brake_decel_mps2`` ends at the arrival speed on the arrival radius.
        """
        room = max(distance_m - self.arrival_radius_m, 0.0)
        envelope = self.arrival_speed_mps + math.sqrt(2.0 * self.cfg.brake_decel_mps2 * room)
        return max(speed_mps - envelope, 0.0)

    def approach_potential(self, distance_m: float, speed_mps: float) -> float:
        """Minus the distance to the survivor and the overspeed (in metres per m/s).

        Its change is the progress term: metres gained, less speed the UAV could not
        shed before the survivor, so the approach is rewarded for slowing in time.
        """
        return -(distance_m + self.cfg.overspeed_weight_s * self.overspeed(distance_m, speed_mps))

    def objectives(self, o: StepOutcome) -> tuple[float, float, float, float]:
        """R_t, R_e, R_o, R_h for one step, each about [-1, 0] (more negative is worse)."""
        c = self.cfg
        r_time = -o.dt_s / c.time_ref_s
        r_energy = -o.power_w * o.dt_s / (c.energy_ref_w * c.time_ref_s)
        d = o.min_obstacle_m
        r_obstacle = -math.exp(-d / c.obstacle_scale_m) if d < c.obstacle_range_m else 0.0
        r_human = 0.0
        if self.human_factors:
            r_human -= o.survivor_speed_mps / c.flee_speed_ref_mps
            if o.survivor_distance_m < c.unsafe_proximity_m:
                r_human -= c.unsafe_penalty
            if o.survivor_distance_m < c.reaction_range_m:
                excess = o.uav_speed_mps - c.comfort_speed_mps
                if excess > 0.0:
                    r_human -= excess / (c.failure_speed_mps - c.comfort_speed_mps)
        return r_time, r_energy, r_obstacle, r_human

    def weighted(self, weights: Sequence[float], objectives: Sequence[float]) -> float:
        """The objectives' share of eq. 2: ``scale`` times the weighted sum w . r."""
        return self.cfg.scale * float(
            sum(wi * ri for wi, ri in zip(weights, objectives, strict=True))
        )

    def __call__(self, o: StepOutcome) -> RewardTerms:
        label = self.label(o.min_obstacle_m, o.survivor_distance_m)
        w = self.ahp.weights(label) if self.ahp is not None else EQUAL_WEIGHTS
        objs = self.objectives(o)
        weighted = self.weighted(w, objs)
        c = self.cfg
        step_max = max(o.max_speed_mps * o.dt_s, 1e-9)
        before = self.approach_potential(o.previous_survivor_distance_m, o.previous_uav_speed_mps)
        progress = (
            c.progress_weight
            * (self.approach_potential(o.survivor_distance_m, o.uav_speed_mps) - before)
            / step_max
        )
        terminal = 0.0
        if o.arrived:
            terminal += c.arrival_bonus
        if o.collided:
            terminal -= c.collision_penalty
        if o.human_failed:
            terminal -= c.human_failure_penalty
        if o.out_of_area:
            terminal -= c.out_of_area_penalty
        if o.battery_empty:
            terminal -= c.battery_empty_penalty
        return RewardTerms(
            label=label,
            weights=tuple(float(x) for x in w),  # type: ignore[arg-type]
            time=objs[0],
            energy=objs[1],
            obstacle=objs[2],
            human=objs[3],
            progress=progress,
            terminal=terminal,
            total=weighted + progress + terminal,
        )
