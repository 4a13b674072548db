"""The quadrotor's numbers, read from ``missions/airframes/<name>.toml``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .tomlconfig import ConfigError, Table, read_toml, resolve


@dataclass(frozen=True)
class Airframe:
    """Mass properties, rotors, drag, power, battery, limits and controller gains."""

    name: str
    path: Path
    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    collision_half_extents_m: tuple[float, float, float]
    rotor_positions_m: tuple[tuple[float, float], ...]
    rotor_spin: tuple[int, ...]
    thrust_coefficient: float
    moment_coefficient: float
    max_rotor_speed: float
    min_rotor_speed: float
    motor_tau_up_s: float
    motor_tau_down_s: float
    drag_linear: float
    drag_quadratic: float
    drag_angular: float
    shaft_power_coefficient: float
    power_efficiency: float
    avionics_w: float
    battery_cells: int
    battery_capacity_ah: float
    cell_full_v: float
    cell_empty_v: float
    internal_resistance_ohm: float
    max_tilt_rad: float
    max_climb_mps: float
    max_descent_mps: float
    max_horizontal_accel: float
    max_yaw_rate: float
    max_body_rates: tuple[float, float, float]
    position_p: tuple[float, float, float]
    velocity_p: tuple[float, float, float]
    velocity_i: tuple[float, float, float]
    velocity_d: tuple[float, float, float]
    velocity_i_limit: tuple[float, float, float]
    attitude_p: tuple[float, float, float]
    rate_p: tuple[float, float, float]
    rate_i: tuple[float, float, float]
    rate_d: tuple[float, float, float]
    rate_i_limit: tuple[float, float, float]

    @property
    def max_rotor_thrust_n(self) -> float:
        return self.thrust_coefficient * self.max_rotor_speed**2

    @property
    def hover_rotor_speed(self) -> float:
        return math.sqrt(self.mass_kg * 9.81 / (len(self.rotor_spin) * self.thrust_coefficient))


def load_airframe(name_or_path: str | Path) -> Airframe:
    """Read and validate an airframe file (a bare name looks in missions/airframes/)."""
    path = resolve(name_or_path, "airframes")
    data = read_toml(path)
    unknown = set(data) - {"airframe", "rotors", "drag", "power", "battery", "limits", "gains"}
    if unknown:
        raise ConfigError(f"{path}: unknown table(s): {', '.join(sorted(unknown))}")
    af = Table.root(path, data, "airframe")
    ro = Table.root(path, data, "rotors")
    dr = Table.root(path, data, "drag")
    pw = Table.root(path, data, "power")
    bt = Table.root(path, data, "battery")
    li = Table.root(path, data, "limits")
    ga = Table.root(path, data, "gains")

    raw_pos = ro.raw("positions_m")
    if not isinstance(raw_pos, list) or len(raw_pos) != 4:
        raise ConfigError(f"{path}: [rotors] positions_m: expected 4 [x, y] pairs")
    positions = []
    for item in raw_pos:
        if (
            not isinstance(item, list)
            or len(item) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in item)
        ):
            raise ConfigError(f"{path}: [rotors] positions_m: {item!r} is not an [x, y] pair")
        positions.append((float(item[0]), float(item[1])))
    spin_raw = ro.raw("spin")
    if (
        not isinstance(spin_raw, list)
        or len(spin_raw) != 4
        or any(s not in (1, -1) for s in spin_raw)
    ):
        raise ConfigError(f"{path}: [rotors] spin: expected four entries of 1 or -1")
    if sum(spin_raw) != 0:
        raise ConfigError(f"{path}: [rotors] spin: two rotors must spin each way")

    def vec3(table: Table, key: str) -> tuple[float, float, float]:
        return table.numbers(key, 3, lo=0.0)  # type: ignore[return-value]

    result = Airframe(
        name=af.string("name"),
        path=path,
        mass_kg=af.number("mass_kg", lo=0.0, lo_open=True),
        inertia_kgm2=af.numbers("inertia_kgm2", 3, lo=1e-9),  # type: ignore[arg-type]
        collision_half_extents_m=af.numbers("collision_half_extents_m", 3, lo=1e-3),  # type: ignore[arg-type]
        rotor_positions_m=tuple(positions),
        rotor_spin=tuple(int(s) for s in spin_raw),
        thrust_coefficient=ro.number("thrust_coefficient", lo=0.0, lo_open=True),
        moment_coefficient=ro.number("moment_coefficient", lo=0.0, lo_open=True),
        max_rotor_speed=ro.number("max_speed_rad_s", lo=0.0, lo_open=True),
        min_rotor_speed=ro.number("min_speed_rad_s", lo=0.0),
        motor_tau_up_s=ro.number("time_constant_up_s", lo=0.0, lo_open=True),
        motor_tau_down_s=ro.number("time_constant_down_s", lo=0.0, lo_open=True),
        drag_linear=dr.number("linear_ns_m", lo=0.0),
        drag_quadratic=dr.number("quadratic_kg_m", lo=0.0),
        drag_angular=dr.number("angular_nms_rad", lo=0.0),
        shaft_power_coefficient=pw.number("shaft_power_coefficient", lo=0.0),
        power_efficiency=pw.number("efficiency", lo=0.0, hi=1.0, lo_open=True),
        avionics_w=pw.number("avionics_w", lo=0.0),
        battery_cells=bt.integer("cells", lo=1, hi=24),
        battery_capacity_ah=bt.number("capacity_ah", lo=0.0, lo_open=True),
        cell_full_v=bt.number("cell_full_v", lo=0.0, lo_open=True),
        cell_empty_v=bt.number("cell_empty_v", lo=0.0, lo_open=True),
        internal_resistance_ohm=bt.number("internal_resistance_ohm", lo=0.0),
        max_tilt_rad=math.radians(li.number("max_tilt_deg", lo=1.0, hi=80.0)),
        max_climb_mps=li.number("max_climb_mps", lo=0.0, lo_open=True),
        max_descent_mps=li.number("max_descent_mps", lo=0.0, lo_open=True),
        max_horizontal_accel=li.number("max_horizontal_accel_mps2", lo=0.0, lo_open=True),
        max_yaw_rate=math.radians(li.number("max_yaw_rate_deg_s", lo=0.0, lo_open=True)),
        max_body_rates=tuple(math.radians(v) for v in li.numbers("max_body_rate_deg_s", 3, lo=1.0)),  # type: ignore[arg-type]
        position_p=vec3(ga, "position_p"),
        velocity_p=vec3(ga, "velocity_p"),
        velocity_i=vec3(ga, "velocity_i"),
        velocity_d=vec3(ga, "velocity_d"),
        velocity_i_limit=vec3(ga, "velocity_i_limit_mps2"),
        attitude_p=vec3(ga, "attitude_p"),
        rate_p=vec3(ga, "rate_p"),
        rate_i=vec3(ga, "rate_i"),
        rate_d=vec3(ga, "rate_d"),
        rate_i_limit=vec3(ga, "rate_i_limit_rad_s2"),
    )
    for table in (af, ro, dr, pw, bt, li, ga):
        table.done()
    if result.cell_empty_v >= result.cell_full_v:
        raise ConfigError(f"{path}: [battery] cell_empty_v must be below cell_full_v")
    if result.min_rotor_speed >= result.max_rotor_speed:
        raise ConfigError(f"{path}: [rotors] min_speed_rad_s must be below max_speed_rad_s")
    if result.max_rotor_thrust_n * 4 < 1.2 * result.mass_kg * 9.81:
        raise ConfigError(f"{path}: [rotors] rotors cannot lift the airframe with margin")
    return result
