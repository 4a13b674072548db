"""A search mission's agent-side settings: the ``[search]`` and ``[camera]`` tables.

``[search]`` is the agent's (the simulator ignores it); of ``[camera]`` the agent reads only
the mount (pitch, stabilised), which on a real drone is the airframe's configuration or the
gimbal's report; the intrinsics come from CAMERA_INFORMATION.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from sar_common.config import ConfigError, is_number, read_mission_toml

OBSTACLE_MARGIN_M = 5.0

_KEYS = {
    "altitude_m",
    "speed_mps",
    "overlap",
    "min_fixes",
    "max_sigma_m",
    "max_time_s",
    "approach_steps",
    "target_height_m",
    "descent",
    "descent_standoff_m",
    "descent_clear_m",
}
DESCENTS = ("near", "launch")


@dataclass(frozen=True)
class SearchConfig:
    altitude_m: float  # survey height above the ground
    speed_mps: float  # survey ground speed
    overlap: float  # of neighbouring lanes' footprints, 0..0.9
    min_fixes: int  # detections fused before the estimate is confident
    max_sigma_m: float  # and its one-sigma radius at most this
    max_time_s: float  # the whole mission, from the reset
    approach_steps: int  # actions the approach policy may take (its training's step limit)
    target_height_m: float  # the plane detections are intersected with
    descent: str  # "near": beside the estimate where the camera sees clear ground; "launch"
    descent_standoff_m: float  # how far from the estimate the vehicle descends ("near")
    descent_clear_m: float  # no obstacle within this of the descent line
    camera_pitch_deg: float
    camera_stabilised: bool
    obstacle_height_m: float  # the world's tallest obstacle ([world] height_m)


def load_search_config(name_or_path: str | os.PathLike[str]) -> SearchConfig:
    """The search settings of a mission file (read as ``mission_info`` reads it: a name in
    the missions folder or a path); errors name the file and the field."""
    path, data = read_mission_toml(name_or_path)
    s = data.get("search")
    if not isinstance(s, dict):
        raise ConfigError(f"{path}: no [search] table: not a search mission (try s1, s2, s3)")
    unknown = set(s) - _KEYS
    if unknown:
        raise ConfigError(f"{path}: [search] unknown key(s): {', '.join(sorted(unknown))}")
    cam = data.get("camera")
    if not isinstance(cam, dict):
        raise ConfigError(f"{path}: a search mission needs a [camera] table")

    def num(table: dict, name: str, key: str, default=None, lo=0.0, hi=float("inf")) -> float:
        v = table.get(key, default)
        if not is_number(v):
            raise ConfigError(f"{path}: [{name}] {key}: expected a number, got {v!r}")
        if not lo <= float(v) <= hi:
            raise ConfigError(f"{path}: [{name}] {key}: {v!r} outside [{lo}, {hi}]")
        return float(v)

    stab = cam.get("stabilised", True)
    if not isinstance(stab, bool):
        raise ConfigError(f"{path}: [camera] stabilised: expected true or false, got {stab!r}")
    world = data.get("world", {})
    cfg = SearchConfig(
        altitude_m=num(s, "search", "altitude_m", lo=2.0, hi=120.0),
        speed_mps=num(s, "search", "speed_mps", lo=0.5, hi=30.0),
        overlap=num(s, "search", "overlap", 0.2, lo=0.0, hi=0.9),
        min_fixes=int(num(s, "search", "min_fixes", 3, lo=1, hi=100)),
        max_sigma_m=num(s, "search", "max_sigma_m", 2.0, lo=0.05),
        max_time_s=num(s, "search", "max_time_s", lo=1.0),
        approach_steps=int(num(s, "search", "approach_steps", 300, lo=1)),
        target_height_m=num(s, "search", "target_height_m", 0.9, lo=0.0, hi=3.0),
        descent=str(s.get("descent", "near")),
        descent_standoff_m=num(s, "search", "descent_standoff_m", 25.0, lo=5.0, hi=100.0),
        descent_clear_m=num(s, "search", "descent_clear_m", 8.0, lo=1.0, hi=50.0),
        camera_pitch_deg=num(cam, "camera", "pitch_deg", 90.0, lo=0.0, hi=90.0),
        camera_stabilised=stab,
        obstacle_height_m=num(world, "world", "height_m", 0.0),
    )
    if cfg.descent not in DESCENTS:
        raise ConfigError(
            f"{path}: [search] descent: {cfg.descent!r} is not one of {list(DESCENTS)}"
        )
    if cfg.altitude_m < cfg.obstacle_height_m + OBSTACLE_MARGIN_M:
        raise ConfigError(
            f"{path}: [search] altitude_m {cfg.altitude_m:g} m: the survey flies over the "
            f"obstacles, so it must clear [world] height_m {cfg.obstacle_height_m:g} m by "
            f"{OBSTACLE_MARGIN_M:g} m (a survey among them is not built)"
        )
    if cfg.camera_pitch_deg < 45.0:
        raise ConfigError(
            f"{path}: [camera] pitch_deg {cfg.camera_pitch_deg:g}: the survey pattern is sized "
            "for a camera looking down (45-90 degrees)"
        )
    return cfg
