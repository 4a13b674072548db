"""What the agent needs to know of a mission, read from its TOML file directly.

The agent does not import the simulator, so it reads the few numbers it needs
(area, altitude, speed cap, lidar range, episode length, human factors, the AHP
category thresholds) from the same mission file the simulator flies.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from agents.env.ahp import CategoryThresholds, load_ahp
from sar_common.config import ConfigError, did_you_mean, read_mission_toml, resolve


@dataclass(frozen=True)
class MissionInfo:
    name: str
    path: Path
    half_size_m: tuple[float, float]
    altitude_m: float
    max_speed_mps: float
    lidar_range_m: float
    lidar_beams: int
    max_steps: int
    control_hz: float
    human_factors: bool
    human_profile: str
    arrival_radius_m: float
    arrival_speed_mps: float
    thresholds: CategoryThresholds
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Latitude, longitude (deg) and altitude AMSL (m) of the mission frame's origin."""
    periods_per_step: int = 1
    """Control periods one agent step holds its setpoint for ([episode] periods_per_step)."""

    @property
    def step_s(self) -> float:
        """The agent's decision period, s."""
        return self.periods_per_step / self.control_hz


def mission_path(name_or_path: str | os.PathLike[str]) -> Path:
    """``"e2"`` -> missions/e2.toml; a path stays a path (``sar_common.config.resolve``, as the
    simulator reads it)."""
    return resolve(name_or_path)


def load_mission_info(name_or_path: str | os.PathLike[str]) -> MissionInfo:
    """Read the agent's view of a mission; a missing field is named with its file."""
    path, data = read_mission_toml(name_or_path)

    def get(table: str, key: str):
        try:
            return data[table][key]
        except (KeyError, TypeError):
            keys = data.get(table) if isinstance(data.get(table), dict) else {}
            hint = did_you_mean(key, keys)
            raise ConfigError(f"{path}: [{table}] {key}: missing{hint}") from None

    size = get("world", "size_m")
    reward = data.get("reward", {})
    unknown = set(reward) - {"obstacle_near_m", "survivor_near_m"}
    if unknown:
        raise ConfigError(f"{path}: [reward] unknown key(s): {', '.join(sorted(unknown))}")
    default = load_ahp().thresholds
    try:
        thresholds = CategoryThresholds(
            obstacle_near_m=float(reward.get("obstacle_near_m", default.obstacle_near_m)),
            survivor_near_m=float(reward.get("survivor_near_m", default.survivor_near_m)),
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: [reward] thresholds: {exc}") from None
    periods = data.get("episode", {}).get("periods_per_step", 1)
    if isinstance(periods, bool) or not isinstance(periods, int) or not 1 <= periods <= 1000:
        raise ConfigError(
            f"{path}: [episode] periods_per_step: expected an integer in [1, 1000], got {periods!r}"
        )
    return MissionInfo(
        name=str(get("mission", "name")),
        path=path,
        half_size_m=(float(size[0]) / 2.0, float(size[1]) / 2.0),
        altitude_m=float(get("uav", "altitude_m")),
        max_speed_mps=float(get("uav", "max_speed_mps")),
        lidar_range_m=float(get("lidar", "range_m")),
        lidar_beams=int(get("lidar", "beams")),
        max_steps=int(get("episode", "max_steps")),
        control_hz=float(get("sim", "control_hz")),
        human_factors=bool(get("human", "enabled")),
        human_profile=str(get("human", "profile")),
        arrival_radius_m=float(get("episode", "arrival_radius_m")),
        arrival_speed_mps=float(get("episode", "arrival_speed_mps")),
        thresholds=thresholds,
        home=(
            float(get("home", "lat_deg")),
            float(get("home", "lon_deg")),
            float(get("home", "alt_m")),
        ),
        periods_per_step=periods,
    )
