"""Defaults of the MAVLink vehicle, read from ``missions/vehicle.toml``."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..tomlconfig import ConfigError, Table, missions_dir, read_toml

EVERY_STEP = math.inf
"""A stream rate meaning "once every control step"."""

_TABLES = ("identity", "link", "streams", "limits", "faults", "params")


@dataclass(frozen=True)
class Limits:
    """What the vehicle accepts from a client, and small flight-logic constants."""

    max_position_m: float = 10000.0
    max_altitude_m: float = 500.0
    max_yaw_rate_deg_s: float = 200.0
    min_obstacle_distance_cm: int = 10
    takeoff_tolerance_m: float = 0.5


@dataclass(frozen=True)
class FaultSettings:
    """How large an injected failure is where MAV_CMD_INJECT_FAILURE does not say
    (``[faults]`` of vehicle.toml, docs/FAULTS.md)."""

    motor_partial_thrust: float = 0.6
    battery_drop_to: float = 0.06
    gps_drift_north_m_s: float = 0.4
    gps_drift_east_m_s: float = 0.3
    schedule_window_s: tuple[float, float] = (1.0, 8.0)


@dataclass(frozen=True)
class VehicleConfig:
    """Identity, link, stream rates (Hz, ``EVERY_STEP`` or 0), limits and parameters."""

    system_id: int = 1
    world_control_component: int = 25
    survivor_component: int = 26
    endpoint: str = "udpout:127.0.0.1:14540"
    udpout_local_port: int = 14580
    max_datagram_bytes: int = 1400
    max_datagrams_per_wake: int = 64
    log_interval_s: float = 1.0
    command_resend_window_s: float = 3.0
    streams: dict[str, float] = field(default_factory=dict)
    limits: Limits = field(default_factory=Limits)
    faults: FaultSettings = field(default_factory=FaultSettings)
    params: dict[str, dict[str, float]] = field(default_factory=dict)

    def with_system_id(self, system_id: int) -> VehicleConfig:
        """The same configuration for another MAVLink system id."""
        if not 1 <= system_id <= 255:
            raise ValueError(f"system id {system_id} outside 1..255")
        return replace(self, system_id=system_id)


def default_config_path() -> Path:
    """``vehicle.toml`` in the missions folder."""
    return missions_dir() / "vehicle.toml"


def _stream_rate(table: Table, key: str) -> float:
    value = table.raw(key)
    if value == "step":
        return EVERY_STEP
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{table.path}: [streams] {key}: expected Hz or "step", got {value!r}')
    if not math.isfinite(value) or value < 0:
        raise ConfigError(f"{table.path}: [streams] {key}: rate must be finite and >= 0")
    return float(value)


def _faults(table: Table) -> FaultSettings:
    d = FaultSettings()
    window = [
        table.number(key, default, lo=0.0)
        for key, default in zip(
            ("schedule_from_s", "schedule_to_s"), d.schedule_window_s, strict=True
        )
    ]
    if window[1] < window[0]:
        raise ConfigError(
            f"{table.path}: [faults] schedule_to_s must not be before schedule_from_s"
        )
    return FaultSettings(
        motor_partial_thrust=table.number(
            "motor_partial_thrust", d.motor_partial_thrust, lo=0.0, hi=1.0
        ),
        battery_drop_to=table.number("battery_drop_to", d.battery_drop_to, lo=0.0, hi=1.0),
        gps_drift_north_m_s=table.number("gps_drift_north_m_s", d.gps_drift_north_m_s),
        gps_drift_east_m_s=table.number("gps_drift_east_m_s", d.gps_drift_east_m_s),
        schedule_window_s=(window[0], window[1]),
    )


def load_vehicle_config(path: str | os.PathLike[str] | None = None) -> VehicleConfig:
    """Read and validate the vehicle configuration (``missions/vehicle.toml`` by default)."""
    path = Path(path) if path is not None else default_config_path()
    data = read_toml(path)
    unknown = set(data) - set(_TABLES)
    if unknown:
        raise ConfigError(f"{path}: unknown table(s): {', '.join(sorted(unknown))}")
    optional = ("params", "faults")
    t = {name: Table.root(path, data, name, required=name not in optional) for name in _TABLES}
    ident, link, lim = t["identity"], t["link"], t["limits"]
    streams = {key: _stream_rate(t["streams"], key) for key in data["streams"]}
    params: dict[str, dict[str, float]] = {}
    for flavour in data.get("params", {}):
        values = t["params"].raw(flavour)
        sub = Table(path, values, f"params.{flavour}")
        params[flavour] = {key: sub.number(key) for key in values}
    cfg = VehicleConfig(
        system_id=ident.integer("system_id", lo=1, hi=255),
        world_control_component=ident.integer("world_control_component", lo=1, hi=255),
        survivor_component=ident.integer("survivor_component", lo=1, hi=255),
        endpoint=link.string("endpoint"),
        udpout_local_port=link.integer("udpout_local_port", lo=0, hi=65535),
        max_datagram_bytes=link.integer("max_datagram_bytes", lo=300, hi=65000),
        max_datagrams_per_wake=link.integer("max_datagrams_per_wake", lo=1, hi=100000),
        log_interval_s=link.number("log_interval_s", lo=0.0),
        command_resend_window_s=link.number("command_resend_window_s", lo=0.0),
        streams=streams,
        limits=Limits(
            max_position_m=lim.number("max_position_m", lo=1.0),
            max_altitude_m=lim.number("max_altitude_m", lo=1.0),
            max_yaw_rate_deg_s=lim.number("max_yaw_rate_deg_s", lo=1.0),
            min_obstacle_distance_cm=lim.integer("min_obstacle_distance_cm", lo=0, hi=65000),
            takeoff_tolerance_m=lim.number("takeoff_tolerance_m", lo=0.01),
        ),
        faults=_faults(t["faults"]),
        params=params,
    )
    for table in t.values():
        table.done()
    comps = {1, cfg.world_control_component, cfg.survivor_component}
    if len(comps) != 3:
        raise ConfigError(f"{path}: [identity] component ids must differ from each other and 1")
    return cfg
