"""Failure injection as PX4 SITL has it, and the failsafes that answer a detected failure.

MAV_CMD_INJECT_FAILURE (param1 FAILURE_UNIT, param2 FAILURE_TYPE, param3 instance) is
accepted while SYS_FAILURE_EN is 1 (PX4 only); world control's FAULTS schedule injects
the same failures at set times of every episode, in either flavour. Each failure lives
where it would on a real vehicle:

- motor OFF / WRONG: the simulator's rotor is stopped or weakened (``Simulator.set_motor_limit``);
- battery WRONG: the pack's charge falls at once (``Simulator.drop_battery``);
- GPS OFF / STUCK / WRONG: the positions the telemetry reports (GPS_RAW_INT,
  GLOBAL_POSITION_INT, LOCAL_POSITION_NED) stop, freeze or drift; the vehicle's own
  control keeps its estimate (docs/FAULTS.md says why);
- distance sensor OFF / STUCK: OBSTACLE_DISTANCE stops or repeats its last scan;
- MAVLink signal OFF: nothing from the ground reaches the autopilot.

A failure the autopilot detects (a stopped motor, no GPS, no data link) starts the
flavour's ``FailsafeResponse`` after its delay; the battery's is the commander's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from ..frames import LocalFrame
from ..sim import Simulator
from ..state import LidarScan, VehicleState
from .commander import Commander
from .vehicle_config import FaultSettings

m = mavlink
MOTOR = m.FAILURE_UNIT_SYSTEM_MOTOR
GPS = m.FAILURE_UNIT_SENSOR_GPS
BATTERY = m.FAILURE_UNIT_SYSTEM_BATTERY
DISTANCE = m.FAILURE_UNIT_SENSOR_DISTANCE_SENSOR
LINK = m.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL
OK = m.FAILURE_TYPE_OK
OFF = m.FAILURE_TYPE_OFF
STUCK = m.FAILURE_TYPE_STUCK
WRONG = m.FAILURE_TYPE_WRONG

KINDS: dict[str, tuple[int, int]] = {
    "motor_off": (MOTOR, OFF),
    "motor_partial": (MOTOR, WRONG),
    "gps_off": (GPS, OFF),
    "gps_stuck": (GPS, STUCK),
    "gps_drift": (GPS, WRONG),
    "battery_drop": (BATTERY, WRONG),
    "lidar_off": (DISTANCE, OFF),
    "lidar_stuck": (DISTANCE, STUCK),
    "link_loss": (LINK, OFF),
}
"""The failures by name (world control's FAULTS, ``evaluate --faults``): unit and type."""

_SUPPORTED = {
    MOTOR: (OK, OFF, WRONG),
    GPS: (OK, OFF, STUCK, WRONG),
    BATTERY: (OK, WRONG),
    DISTANCE: (OK, OFF, STUCK),
    LINK: (OK, OFF),
}
_INSTANCES = {MOTOR: 4, GPS: 1, BATTERY: 1, DISTANCE: 1, LINK: 1}
_STATE = {OK: "ok", OFF: "off", STUCK: "stuck", WRONG: "wrong"}

ACCEPTED = m.MAV_RESULT_ACCEPTED
DENIED = m.MAV_RESULT_DENIED
UNSUPPORTED = m.MAV_RESULT_UNSUPPORTED
CRITICAL = m.MAV_SEVERITY_CRITICAL
WARNING = m.MAV_SEVERITY_WARNING

Result = tuple[int, str]


@dataclass(frozen=True)
class ScheduledFault:
    """One failure of a schedule: its name, instance (0 all, else 1-based) and when.

    ``at_s`` seconds after the reset; None: drawn from the episode's seed in the
    ``[faults]`` schedule window."""

    kind: str
    instance: int = 1
    at_s: float | None = None

    def __str__(self) -> str:
        inst = f":{self.instance}" if self.instance != 1 else ""
        at = f"@{self.at_s:g}" if self.at_s is not None else ""
        return f"{self.kind}{inst}{at}"


def parse_schedule(text: str) -> tuple[ScheduledFault, ...]:
    """``KIND[:INSTANCE][@SECONDS]`` items separated by commas ("" or "none": no failure).

    Raises ``ValueError`` naming the item that is wrong."""
    text = text.strip()
    if text in ("", "none"):
        return ()
    out = []
    for item in text.split(","):
        raw = item.strip()
        spec, _, at = raw.partition("@")
        kind, _, inst = spec.partition(":")
        if kind not in KINDS:
            raise ValueError(f"fault {raw!r}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
        try:
            instance = int(inst) if inst else 1
            at_s = float(at) if at else None
        except ValueError:
            raise ValueError(f"fault {raw!r}: expected KIND[:INSTANCE][@SECONDS]") from None
        if not 0 <= instance <= _INSTANCES[KINDS[kind][0]]:
            raise ValueError(f"fault {raw!r}: instance {instance} does not exist")
        if at_s is not None and not (math.isfinite(at_s) and at_s >= 0.0):
            raise ValueError(f"fault {raw!r}: the time must be a number of seconds >= 0")
        out.append(ScheduledFault(kind, instance, at_s))
    return tuple(out)


class Failures:
    """The vehicle's injected failures, their effects and the failsafe timers they start.

    ``report_fault(name)`` and ``report_failsafe(action, cause)`` tell world control
    (which tells the simulation's observers) what was injected and what the vehicle did.
    """

    def __init__(
        self,
        commander: Commander,
        sim: Simulator,
        frame: Callable[[], LocalFrame],
        settings: FaultSettings,
        report_fault: Callable[[str], None],
        world_component: int,
    ) -> None:
        """``frame`` gives the vehicle's current local frame; ``world_component`` is world
        control's component id (its messages pass a lost data link)."""
        self.ap = commander
        self.sim = sim
        self.frame = frame
        self.world_component = world_component
        self.settings = settings
        self.report_fault = report_fault
        self.schedule: tuple[ScheduledFault, ...] = ()
        self.clear()

    # -- episodes ----------------------------------------------------------------------
    def clear(self) -> None:
        """No failure (a new episode: the simulator's reset has healed its rotors)."""
        self.gps = "ok"
        self.lidar = "ok"
        self.link_lost = False
        self.motors = [1.0, 1.0, 1.0, 1.0]
        self.position_fault = False
        self._frozen: tuple[float, ...] | None = None
        self._drift_since = 0.0
        self._scan: LidarScan | None = None
        self._timers: dict[str, float] = {}
        self._causes: dict[str, str] = {}
        self._due: list[tuple[float, ScheduledFault]] = []

    def start_episode(self, seed: int) -> None:
        """Clear every failure and draw this episode's scheduled times from ``seed``."""
        self.clear()
        rng = np.random.default_rng([seed, 28])
        lo, hi = self.settings.schedule_window_s
        due = []
        for fault in self.schedule:
            at = fault.at_s if fault.at_s is not None else float(rng.uniform(lo, hi))
            due.append((at, fault))
        self._due = sorted(due, key=lambda d: d[0])

    # -- injection -----------------------------------------------------------------------
    def inject_command(self, unit: float, ftype: float, instance: float) -> Result:
        """MAV_CMD_INJECT_FAILURE from a client: only where the flavour has it, while
        SYS_FAILURE_EN is 1."""
        ap = self.ap
        if not ap.flavour.failure_injection:
            return UNSUPPORTED, f"no failure injection in {ap.flavour.name}"
        if ap.s.get("failure_injection", 0.0) != 1.0:
            ap.notify(CRITICAL, "Failure injection disabled (SYS_FAILURE_EN)")
            return DENIED, "failure injection disabled (SYS_FAILURE_EN 0)"
        values = (unit, ftype, instance)
        if not all(math.isfinite(x) for x in values):
            return DENIED, "unit, type and instance must be numbers"
        return self.inject(*(int(math.floor(x + 0.5)) for x in values))

    def inject(self, unit: int, ftype: int, instance: int) -> Result:
        """Start (or with FAILURE_TYPE_OK end) one failure; PX4's answers when unsupported."""
        types = _SUPPORTED.get(unit)
        if types is None or ftype not in types:
            return UNSUPPORTED, f"failure unit {unit} type {ftype} not supported"
        if not 0 <= instance <= _INSTANCES[unit]:
            return DENIED, f"failure unit {unit} has no instance {instance}"
        handlers = {
            MOTOR: self._motor,
            GPS: self._gps,
            BATTERY: self._battery,
            DISTANCE: self._distance_sensor,
            LINK: self._link,
        }
        handlers[unit](ftype, instance)
        return ACCEPTED, ""

    def inject_kind(self, fault: ScheduledFault) -> None:
        """A scheduled failure, reported to world control."""
        unit, ftype = KINDS[fault.kind]
        self.inject(unit, ftype, fault.instance)
        self.report_fault(str(fault.kind))

    def _motor(self, ftype: int, instance: int) -> None:
        sim = self.sim
        fraction = {OK: 1.0, OFF: 0.0, WRONG: self.settings.motor_partial_thrust}[ftype]
        for i in range(4) if instance == 0 else (instance - 1,):
            sim.set_motor_limit(i, fraction)
            self.motors[i] = fraction
        ap = self.ap
        if ftype == OFF:
            which = "all motors" if instance == 0 else f"motor {instance}"
            ap.notify(CRITICAL, f"Motor failure: {which} off")
            self._detected("motor", f"{which} failed")
        elif ftype == WRONG:
            ap.notify(WARNING, f"Motor {instance or 'all'}: thrust low")
        elif all(f == 1.0 for f in self.motors):
            self._timers.pop("motor", None)

    def _gps(self, ftype: int, instance: int) -> None:
        st = self.sim.state
        self._frozen = self._true_position(st)
        self._drift_since = st.time_s
        self.gps = _STATE[ftype]
        self.position_fault = ftype != OK
        if ftype == OFF:
            self.ap.notify(CRITICAL, "GPS lost: no position fix")
            self._detected("gps", "no position")
        else:
            self._timers.pop("gps", None)

    def _battery(self, ftype: int, instance: int) -> None:
        if ftype == WRONG:
            self.sim.drop_battery(self.settings.battery_drop_to)
            self.ap.notify(WARNING, "Battery: sudden voltage drop")

    def _distance_sensor(self, ftype: int, instance: int) -> None:
        self.lidar = _STATE[ftype]
        self._scan = self.sim.state.lidar

    def _link(self, ftype: int, instance: int) -> None:
        self.link_lost = ftype == OFF
        if self.link_lost:
            self._detected("datalink", "no data link")
        else:
            self._timers.pop("datalink", None)

    # -- detection and failsafes -------------------------------------------------------
    def _detected(self, failure: str, cause: str) -> None:
        """The autopilot noticed ``failure``: its response starts now or after its delay."""
        ap = self.ap
        response = ap.flavour.failsafe(failure)
        if response is None:
            return
        delay = ap.s.get(response.delay, 0.0) if response.delay else 0.0
        self._timers[failure] = self.sim.time_s + delay
        self._causes[failure] = cause
        if delay <= 0.0:
            self._fire(failure)

    def _fire(self, failure: str) -> None:
        self._timers.pop(failure, None)
        ap = self.ap
        response = ap.flavour.failsafe(failure)
        if response is not None:
            cause = self._causes.get(failure, failure)
            ap.take_failsafe(response.action(ap.s), cause)

    def after_step(self, st: VehicleState) -> None:
        """Scheduled failures that fell due, then failsafe timers that ran out."""
        due = self._due
        while due and st.time_s >= due[0][0]:
            _, fault = due.pop(0)
            self.inject_kind(fault)
        for failure, at in list(self._timers.items()):
            if st.time_s >= at:
                self._fire(failure)

    # -- what the telemetry reports ----------------------------------------------------
    def _true_position(self, st: VehicleState) -> tuple[float, ...]:
        n, e, d = self.frame().ned(*st.position)
        vx, vy, vz = st.velocity
        return n, e, d, vy, vx, -vz

    def position(self, st: VehicleState) -> tuple[float, ...]:
        """North, east, down (local NED) and NED velocity as the GPS-fed estimate says."""
        true = self._true_position(st)
        frozen = self._frozen
        if self.gps in ("off", "stuck") and frozen is not None:
            return (*frozen[:3], 0.0, 0.0, 0.0)
        if self.gps == "wrong":
            s = self.settings
            t = st.time_s - self._drift_since
            dn, de = s.gps_drift_north_m_s, s.gps_drift_east_m_s
            return true[0] + dn * t, true[1] + de * t, true[2], true[3] + dn, true[4] + de, true[5]
        return true

    def scan(self, scan: LidarScan) -> LidarScan | None:
        """The scan OBSTACLE_DISTANCE reports: None while the sensor is off."""
        if self.lidar == "off":
            return None
        if self.lidar == "stuck" and self._scan is not None:
            return LidarScan(
                scan.time_s,
                self._scan.angle_increment_rad,
                self._scan.range_max_m,
                self._scan.ranges_m,
            )
        return scan

    # -- data link -----------------------------------------------------------------------
    def passes(self, msg: mavlink.MAVLink_message) -> bool:
        """Whether ``msg`` reaches the vehicle while the data link is lost: only the
        simulator's own (world control) and the INJECT_FAILURE that ends the loss."""
        component = self.world_component
        if getattr(msg, "target_component", None) == component:
            return True
        return getattr(msg, "command", None) == m.MAV_CMD_INJECT_FAILURE
