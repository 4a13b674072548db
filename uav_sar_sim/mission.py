"""Mission (scenario) files: the world, the vehicle, sensors, survivor and episode rules."""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

from sar_common.config import read_mission_toml

from .airframe import Airframe, load_airframe
from .camera import CameraConfig, read_camera
from .tomlconfig import ConfigError, Table

_TABLES = (
    "mission",
    "world",
    "placement",
    "uav",
    "sim",
    "lidar",
    "human",
    "episode",
    "home",
    "camera",
)
_OPTIONAL = frozenset({"home", "camera"})
_AGENT_TABLES = frozenset({"reward", "search"})  # read by the agent (agents/mission_info.py)


@dataclass(frozen=True)
class WorldConfig:
    size_m: tuple[float, float]
    cylinders: int
    radius_m: tuple[float, float]
    height_m: float
    min_gap_m: float
    margin_m: float


@dataclass(frozen=True)
class PlacementConfig:
    survivor: str  # "random" or "near_obstacle"
    clearance_m: float  # the start's clearance from cylinder surfaces
    start_survivor_distance_m: tuple[float, float]
    survivor_gap_m: tuple[float, float]
    survivor_clearance_m: float  # a "random" survivor's clearance (default: clearance_m)
    near_obstacle_share: float = 0.0  # of "random" episodes, placed as "near_obstacle" instead


@dataclass(frozen=True)
class UavConfig:
    airframe: Airframe
    altitude_m: float
    max_speed_mps: float
    start_battery: tuple[float, float]


@dataclass(frozen=True)
class SimConfig:
    physics_hz: int
    control_hz: int
    position_loop_hz: int

    @property
    def substeps(self) -> int:
        return self.physics_hz // self.control_hz


@dataclass(frozen=True)
class LidarConfig:
    beams: int
    range_m: float
    rate_hz: float
    noise_std_m: float


@dataclass(frozen=True)
class HumanConfig:
    enabled: bool
    profile: str
    hidden: bool = False  # no FOLLOW_TARGET: the agent has to find the survivor


@dataclass(frozen=True)
class EpisodeConfig:
    max_steps: int
    arrival_radius_m: float
    arrival_speed_mps: float
    arrival_height_m: float = float("inf")  # above the ground; a search flies far above
    periods_per_step: int = 1  # control periods one agent step holds its setpoint for

    @property
    def max_control_steps(self) -> int:
        """The episode's length in control periods (``max_steps`` agent steps)."""
        return self.max_steps * self.periods_per_step


@dataclass(frozen=True)
class HomeConfig:
    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class Mission:
    """A validated mission file."""

    name: str
    description: str
    path: Path
    world: WorldConfig
    placement: PlacementConfig
    uav: UavConfig
    sim: SimConfig
    lidar: LidarConfig
    human: HumanConfig
    episode: EpisodeConfig
    home: HomeConfig
    camera: CameraConfig | None = None

    def with_human_profile(self, profile: str) -> Mission:
        """The same mission with another drone-design profile for the survivor."""
        return replace(self, human=replace(self.human, profile=profile))


def load_mission(name_or_path: str | os.PathLike[str]) -> Mission:
    """Read a mission by name (``"e2"`` -> missions/e2.toml) or path, validating every field."""
    path, data = read_mission_toml(name_or_path)
    unknown = set(data) - set(_TABLES) - _AGENT_TABLES
    if unknown:
        raise ConfigError(f"{path}: unknown table(s): {', '.join(sorted(unknown))}")
    t = {name: Table.root(path, data, name, required=name not in _OPTIONAL) for name in _TABLES}

    w = t["world"]
    size = w.numbers("size_m", 2, lo=10.0)
    world = WorldConfig(
        size_m=(size[0], size[1]),
        cylinders=w.integer("cylinders", lo=0, hi=200),
        radius_m=w.interval("radius_m", lo=0.05),
        height_m=w.number("height_m", lo=0.0, lo_open=True),
        min_gap_m=w.number("min_gap_m", lo=0.0),
        margin_m=w.number("margin_m", lo=0.0),
    )
    p = t["placement"]
    clearance = p.number("clearance_m", lo=0.0)
    placement = PlacementConfig(
        survivor=p.string("survivor", choices=("random", "near_obstacle")),
        clearance_m=clearance,
        start_survivor_distance_m=p.interval("start_survivor_distance_m"),
        survivor_gap_m=p.interval("survivor_gap_m", [1.0, 3.0], lo=0.0),
        survivor_clearance_m=p.number("survivor_clearance_m", clearance, lo=0.0),
        near_obstacle_share=p.number("near_obstacle_share", 0.0, lo=0.0, hi=1.0),
    )
    u = t["uav"]
    airframe_name = u.string("airframe")
    try:
        airframe = load_airframe(airframe_name)
    except ConfigError as exc:
        raise ConfigError(f"{path}: [uav] airframe {airframe_name!r}: {exc}") from None
    altitude = u.number("altitude_m", lo=0.5)
    uav = UavConfig(
        airframe=airframe,
        altitude_m=altitude,
        max_speed_mps=u.number("max_speed_mps", lo=0.0, lo_open=True),
        start_battery=u.interval("start_battery", lo=0.0),
    )
    if uav.start_battery[1] > 1.0:
        raise ConfigError(f"{path}: [uav] start_battery: state of charge above 1")
    s = t["sim"]
    sim = SimConfig(
        physics_hz=s.integer("physics_hz", lo=60, hi=10000),
        control_hz=s.integer("control_hz", lo=1, hi=1000),
        position_loop_hz=s.integer("position_loop_hz", 60, lo=1, hi=10000),
    )
    if sim.physics_hz % sim.control_hz:
        raise ConfigError(f"{path}: [sim] physics_hz must be a multiple of control_hz")
    if sim.physics_hz % sim.position_loop_hz:
        raise ConfigError(f"{path}: [sim] physics_hz must be a multiple of position_loop_hz")
    li = t["lidar"]
    lidar = LidarConfig(
        beams=li.integer("beams", lo=1, hi=2048),
        range_m=li.number("range_m", lo=0.5, hi=655.0),
        rate_hz=li.number("rate_hz", lo=0.0, lo_open=True, hi=float(sim.physics_hz)),
        noise_std_m=li.number("noise_std_m", lo=0.0),
    )
    h = t["human"]
    human = HumanConfig(
        enabled=h.boolean("enabled"), profile=h.string("profile"), hidden=h.boolean("hidden", False)
    )
    e = t["episode"]
    episode = EpisodeConfig(
        max_steps=e.integer("max_steps", lo=1),
        arrival_radius_m=e.number("arrival_radius_m", lo=0.0, lo_open=True),
        arrival_speed_mps=e.number("arrival_speed_mps", lo=0.0, lo_open=True),
        arrival_height_m=(
            e.number("arrival_height_m", lo=0.0, lo_open=True)
            if "arrival_height_m" in data["episode"]
            else float("inf")
        ),
        periods_per_step=e.integer("periods_per_step", 1, lo=1, hi=1000),
    )
    ho = t["home"]
    home = HomeConfig(
        lat_deg=ho.number("lat_deg", 47.397742, lo=-90.0, hi=90.0),
        lon_deg=ho.number("lon_deg", 8.545594, lo=-180.0, hi=180.0),
        alt_m=ho.number("alt_m", 488.0, lo=-500.0, hi=9000.0),
    )
    m = t["mission"]
    mission = Mission(
        name=m.string("name"),
        description=m.string("description", ""),
        path=path,
        world=world,
        placement=placement,
        uav=uav,
        sim=sim,
        lidar=lidar,
        human=human,
        episode=episode,
        home=home,
        camera=read_camera(t["camera"]) if "camera" in data else None,
    )
    for table in t.values():
        table.done()
    if altitude >= world.height_m:
        raise ConfigError(f"{path}: [uav] altitude_m must be below the cylinders' height_m")
    inner = min(world.size_m) / 2.0 - world.margin_m
    if inner <= 0:
        raise ConfigError(f"{path}: [world] margin_m leaves no room inside the area")
    return mission
