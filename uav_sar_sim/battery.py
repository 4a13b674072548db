"""Battery and power: rotor shaft power grows with the cube of rotor speed.

Electrical power P = (k_p * sum(w_i^3) + F_drag . v) / efficiency + avionics: the
rotors' induced and profile power (hover-like, cubic in rotor speed) plus the power
they spend pushing the airframe through the air. Hover costs what it costs to hold
the weight; fast flight more (more tilt and thrust, and drag power growing as v^3).
The pack is an open-circuit voltage linear in state of charge with an internal
resistance; charge is counted in ampere-hours.
"""

from __future__ import annotations

import math

from .airframe import Airframe
from .state import BatteryState


class Battery:
    """A lithium pack drained by the rotors' power draw."""

    def __init__(self, airframe: Airframe) -> None:
        af = airframe
        self.k_p = af.shaft_power_coefficient
        self.eff = af.power_efficiency
        self.avionics = af.avionics_w
        self.cells = af.battery_cells
        self.capacity_c = af.battery_capacity_ah * 3600.0
        self.v_full = af.cell_full_v * af.battery_cells
        self.v_empty = af.cell_empty_v * af.battery_cells
        self.r_int = af.internal_resistance_ohm
        nominal_v = 0.5 * (self.v_full + self.v_empty)
        self.capacity_j = self.capacity_c * nominal_v
        self.reset(1.0)

    def reset(self, soc: float) -> None:
        """Start an episode at a state of charge in [0, 1]."""
        self.soc = min(max(soc, 0.0), 1.0)
        self.energy_j = 0.0
        self.power_w = self.avionics
        self.current_a = 0.0
        self.voltage_v = self.open_circuit_v

    @property
    def open_circuit_v(self) -> float:
        return self.v_empty + (self.v_full - self.v_empty) * self.soc

    @property
    def empty(self) -> bool:
        return self.soc <= 0.0

    def drain(self, rotor_speed_cubes: float, drag_power_w: float, dt: float, armed: bool) -> None:
        """Integrate one step of power draw; the pack sags under load."""
        shaft = self.k_p * rotor_speed_cubes + drag_power_w
        power = self.avionics + (shaft / self.eff if armed else 0.0)
        soc = self.soc
        v_empty = self.v_empty
        v_oc = v_empty + (self.v_full - v_empty) * soc
        r = self.r_int
        disc = v_oc * v_oc - 4.0 * r * power
        if r > 0.0 and disc > 0.0:
            current = (v_oc - math.sqrt(disc)) / (2.0 * r)
        else:
            current = power / max(v_oc, 1e-3)
        self.power_w = power
        self.current_a = current
        self.voltage_v = v_oc - r * current
        self.energy_j += power * dt
        if soc > 0.0:
            soc -= current * dt / self.capacity_c
            self.soc = soc if soc > 0.0 else 0.0

    def state(self) -> BatteryState:
        return BatteryState(
            remaining=self.soc,
            voltage_v=self.voltage_v,
            current_a=self.current_a,
            power_w=self.power_w,
            energy_used_j=self.energy_j,
            capacity_j=self.capacity_j,
        )
