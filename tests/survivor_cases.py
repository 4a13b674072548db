"""What the survivor tests share: the paper's printed numbers and event names."""

from __future__ import annotations

from uav_sar_sim.events import EventKind

DT = 0.1  # the simulator's 10 Hz control period
KMH = 1.0 / 3.6
PAPER_NUMBERS = {
    "unsafe_proximity_m": 2.0,
    "safe_proximity_m": 3.5,
    "reaction_range_m": 20.0,
    "failure_drift_m": 20.0,
    "failure_range_m": 20.0,
    "failure_approach_speed_mps": 20.0,
}
FLEES = EventKind.SURVIVOR_FLEEING
FAILS = EventKind.HUMAN_FAILURE
UNSAFE = EventKind.UNSAFE_PROXIMITY
