"""A scripted fast approach on the real quadrotor: cruise, brake late, close in, stop.

The vehicle flies at ``cruise_mps`` straight at the survivor's current position and
brakes only as late as its acceleration limit allows (the speed command is the lower
of the cruise speed and ``sqrt(2 a (d - stop_m))`` at ``brake_mps2``), so it stops
``stop_m`` from the survivor and holds. It keeps closing on a survivor who runs, as an
unaware planner would. In E1 (no human factors) such an approach arrives; in E2 the
survivor it frightened keeps running through the braking and the closing that follows,
so a share of episodes end in a human failure instead. ``tools/human_response.py
--scripted`` is its command line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..events import EventKind
from ..mission import Mission
from ..sim import Simulator
from ..state import Setpoint

ENDINGS = {
    EventKind.ARRIVAL: "arrival",
    EventKind.COLLISION: "collision",
    EventKind.HUMAN_FAILURE: "human failure",
    EventKind.OUT_OF_AREA: "out of area",
}


@dataclass(frozen=True)
class ApproachResult:
    """How one scripted approach ended."""

    seed: int
    outcome: str
    time_s: float
    survivor_drift_m: float
    fled: bool


def braking_approach(
    sim: Simulator,
    seed: int,
    *,
    cruise_mps: float = 15.0,
    brake_mps2: float = 4.0,
    stop_m: float = 2.8,
    max_time_s: float = 60.0,
) -> ApproachResult:
    """Fly one episode of ``sim``'s mission from its airborne start; the first ending wins."""
    if not (brake_mps2 > 0.0 and cruise_mps > 0.0):
        raise ValueError(f"need cruise_mps > 0 and brake_mps2 > 0, got {cruise_mps}, {brake_mps2}")
    st = sim.reset(seed=seed)
    z = sim.mission.uav.altitude_m
    fled = False
    for _ in range(int(round(max_time_s / sim.control_period_s))):
        x, y, _ = st.position
        sx, sy, _ = st.survivor.position
        dx, dy = sx - x, sy - y
        d = math.hypot(dx, dy)
        speed = min(cruise_mps, math.sqrt(2.0 * brake_mps2 * max(d - stop_m, 0.0)))
        ex, ey = (dx / d, dy / d) if d > 1e-9 else (0.0, 0.0)
        sim.set_setpoint(Setpoint.velocity(speed * ex, speed * ey, z, math.atan2(dy, dx)))
        st = sim.step()
        for ev in st.events:
            fled = fled or ev.kind is EventKind.SURVIVOR_FLEEING
            if ev.kind in ENDINGS:
                return ApproachResult(seed, ENDINGS[ev.kind], sim.time_s, st.survivor.drift_m, fled)
    return ApproachResult(seed, "step limit", sim.time_s, st.survivor.drift_m, fled)


def compare_worlds(
    missions: dict[str, Mission], seeds: range, **kwargs: float
) -> dict[str, list[ApproachResult]]:
    """The same scripted approach on each mission (same seeds, so the same layouts)."""
    out = {}
    for name, mission in missions.items():
        sim = Simulator(mission, seed=seeds.start)
        try:
            out[name] = [braking_approach(sim, s, **kwargs) for s in seeds]
        finally:
            sim.close()
    return out
