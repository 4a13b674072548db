"""The multi-objective reward of eq. 2 with AHP weights chosen by the state's category.

Pure arithmetic on what the agent can know from telemetry: no simulator here. The
four objectives follow what section III-A's text means (see docs/ENVIRONMENT.md),
each normalised to [-1, 0] a step before AHP's weights apply: time the paper's
-dt, energy the power drawn above hovering, obstacles the paper's exp(-d_n) with
its sign fixed, the human the survivor's flight, the unsafe zone and a speed above
the survivor's comfort. Progress toward the survivor enters outside the weighted
sum, at one weight in every state, as a potential difference (F = Phi(s') - Phi(s),
Phi = -k times the distance beyond the arrival radius), so a closed loop earns exactly
nothing from it and its time and energy cost; one terminal reward marks the episode's
single outcome.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from agents.env.ahp import AHPWeights, CategoryThresholds, categorize
from agents.learn.algorithm_config import ConfigError, missions_dir
from sar_common.config import read_table, require_numbers

EQUAL_WEIGHTS = np.full(4, 0.25)


@dataclass(frozen=True)
class RewardConfig:
    """The objectives' scales, the progress potential and the terminal rewards (reward.toml)."""

    time_ref_s: float
    energy_ref_w: float
    obstacle_scale_m: float
    flee_speed_ref_mps: float
    unsafe_proximity_m: float
    unsafe_penalty: float
    comfort_range_m: float
    comfort_time_to_contact_s: float
    speed_excess_ref_mps: float
    progress_per_full_step: float
    arrival_bonus: float
    collision_penalty: float
    human_failure_penalty: float
    out_of_area_penalty: float
    battery_empty_penalty: float


_TABLES = ("objectives", "progress", "terminal")


def load_reward_config(path: str | os.PathLike[str] | None = None) -> RewardConfig:
    """Read and check missions/reward.toml (every field required, none unknown)."""
    path = Path(path) if path is not None else missions_dir() / "reward.toml"
    merged: dict[str, Any] = {}
    for table in _TABLES:
        merged.update(read_table(path, table))
    names = [f.name for f in fields(RewardConfig)]
    values = require_numbers(path, merged, names, minimum=0.0)
    cfg = RewardConfig(**values)
    positive = (
        "time_ref_s",
        "energy_ref_w",
        "obstacle_scale_m",
        "flee_speed_ref_mps",
        "comfort_time_to_contact_s",
        "speed_excess_ref_mps",
    )
    for key in positive:
        if values[key] <= 0.0:
            raise ConfigError(f"{path}: {key} must be positive")
    return cfg


@dataclass(frozen=True)
class StepOutcome:
    """What happened in one control step, as the agent measured it (SI units).

    At most one of the five outcome flags is set: the episode's single outcome
    (``agents.env.outcome.classify`` decides which when several events coincide).
    """

    dt_s: float
    power_w: float
    min_obstacle_m: float
    survivor_distance_m: float
    previous_survivor_distance_m: float
    survivor_speed_mps: float
    uav_speed_mps: float
    arrived: bool = False
    collided: bool = False
    human_failed: bool = False
    out_of_area: bool = False
    battery_empty: bool = False

    @property
    def terminated(self) -> bool:
        return (
            self.arrived
            or self.collided
            or self.human_failed
            or self.out_of_area
            or self.battery_empty
        )


@dataclass(frozen=True)
class RewardTerms:
    """Every term of one step's reward; ``total`` is what the learner sees."""

    label: int
    weights: tuple[float, float, float, float]
    time: float
    energy: float
    obstacle: float
    human: float
    shaping: float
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
            "r_shaping": self.shaping,
            "r_terminal": self.terminal,
            "reward": self.total,
        }


def combine_periods(periods: Sequence[RewardTerms]) -> RewardTerms:
    """One agent step's terms from its control periods' (a step held over several).

    The objectives and their weighted sum are means over the periods, so each stays in
    [-1, 0] a step whatever the step's length; the progress potential's differences add
    up to its difference over the step; the terminal reward is the last period's (the
    only one that can end the episode). One period is returned as it is.
    """
    if not periods:
        raise ValueError("a step has at least one control period")
    if len(periods) == 1:
        return periods[0]
    n = len(periods)
    last = periods[-1]
    weighted = sum(p.total - p.shaping - p.terminal for p in periods) / n
    shaping = sum(p.shaping for p in periods)
    return RewardTerms(
        label=last.label,
        weights=last.weights,
        time=sum(p.time for p in periods) / n,
        energy=sum(p.energy for p in periods) / n,
        obstacle=sum(p.obstacle for p in periods) / n,
        human=sum(p.human for p in periods) / n,
        shaping=shaping,
        terminal=last.terminal,
        total=weighted + shaping + last.terminal,
    )


class Reward:
    """Eq. 2 with weights from AHP (``ahp``) or fixed equal weights (``ahp=None``)."""

    def __init__(
        self,
        config: RewardConfig,
        thresholds: CategoryThresholds,
        ahp: AHPWeights | None = None,
        human_factors: bool = True,
        arrival_radius_m: float = 3.5,
        full_step_m: float = 2.2,
    ) -> None:
        """``arrival_radius_m``: the mission's; progress counts down to it, not inside it.
        ``full_step_m``: the metres one agent step covers at full speed (max speed times the
        step's length; 22 m/s for 0.1 s by default); the potential is scaled so that such a
        step straight at the survivor earns ``progress_per_full_step`` whatever the step's
        length."""
        if not full_step_m > 0.0:
            raise ValueError(f"full_step_m must be positive, got {full_step_m}")
        self.cfg = config
        self.progress_per_m = config.progress_per_full_step / full_step_m
        self.arrival_radius_m = arrival_radius_m
        self.thresholds = thresholds
        self.ahp = ahp
        self.human_factors = human_factors

    def label(self, min_obstacle_m: float, survivor_distance_m: float) -> int:
        """The state's category l1..l4 as 0..3 (paper section III-B-2)."""
        return int(categorize(min_obstacle_m, survivor_distance_m, self.thresholds))

    def potential(self, survivor_distance_m: float) -> float:
        """Phi(s) = -progress_per_m * (distance beyond the arrival radius), m."""
        return -self.progress_per_m * max(survivor_distance_m - self.arrival_radius_m, 0.0)

    def shaping(self, o: StepOutcome) -> float:
        """F = Phi(s') - Phi(s): the metres gained toward the survivor this step, weighted.

        The same weight in every state, so over any stretch of flight it sums to
        Phi(end) - Phi(start): zero over a closed loop, whatever categories it crosses.
        """
        return self.potential(o.survivor_distance_m) - self.potential(
            o.previous_survivor_distance_m
        )

    def objectives(self, o: StepOutcome) -> tuple[float, float, float, float]:
        """R_t, R_e, R_o, R_h for one step, each in [-1, 0] (more negative is worse).

        R_t is the paper's -dt in control periods; R_e the energy drawn above hovering
        (hovering's share is time, which R_t charges) over a hover step's, capped at 1;
        R_o the paper's exp(-d_n) with its sign fixed, d_n in ``obstacle_scale_m``.
        """
        c = self.cfg
        r_time = -o.dt_s / c.time_ref_s
        excess_w = max(o.power_w - c.energy_ref_w, 0.0)
        r_energy = -min(excess_w * o.dt_s / (c.energy_ref_w * c.time_ref_s), 1.0)
        r_obstacle = -math.exp(-o.min_obstacle_m / c.obstacle_scale_m)
        return r_time, r_energy, r_obstacle, self.human(o)

    def comfort_speed(self, survivor_distance_m: float) -> float:
        """The fastest a UAV at this distance may fly without alarming the survivor (m/s).

        A survivor judges an approaching drone by its time to contact: the speed at
        which the UAV would reach them in ``comfort_time_to_contact_s``.
        """
        return survivor_distance_m / self.cfg.comfort_time_to_contact_s

    def human(self, o: StepOutcome) -> float:
        """R_h in [-1, 0]: survivor distress (its flee speed), unsafe proximity, speed above
        comfort, summed and capped at 1."""
        if not self.human_factors:
            return 0.0
        c = self.cfg
        cost = o.survivor_speed_mps / c.flee_speed_ref_mps
        if o.survivor_distance_m < c.unsafe_proximity_m:
            cost += c.unsafe_penalty
        if o.survivor_distance_m < c.comfort_range_m:
            excess = o.uav_speed_mps - self.comfort_speed(o.survivor_distance_m)
            if excess > 0.0:
                cost += excess / c.speed_excess_ref_mps
        return -min(cost, 1.0)

    def terminal(self, o: StepOutcome) -> float:
        """The reward of the episode's outcome, if this step has one."""
        c = self.cfg
        if o.collided:
            return -c.collision_penalty
        if o.human_failed:
            return -c.human_failure_penalty
        if o.out_of_area:
            return -c.out_of_area_penalty
        if o.battery_empty:
            return -c.battery_empty_penalty
        if o.arrived:
            return c.arrival_bonus
        return 0.0

    @staticmethod
    def weighted(weights: Sequence[float], objectives: Sequence[float]) -> float:
        """Eq. 2's scalarisation w . r."""
        return float(sum(wi * ri for wi, ri in zip(weights, objectives, strict=True)))

    def __call__(self, o: StepOutcome) -> RewardTerms:
        label = self.label(o.min_obstacle_m, o.survivor_distance_m)
        w = self.ahp.weights(label) if self.ahp is not None else EQUAL_WEIGHTS
        objs = self.objectives(o)
        weighted = self.weighted(w, objs)
        shaping = self.shaping(o)
        terminal = self.terminal(o)
        return RewardTerms(
            label=label,
            weights=tuple(float(x) for x in w),  # type: ignore[arg-type]
            time=objs[0],
            energy=objs[1],
            obstacle=objs[2],
            human=objs[3],
            shaping=shaping,
            terminal=terminal,
            total=weighted + shaping + terminal,
        )
