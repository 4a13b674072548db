"""The clearance ball that lets the simulator skip PyBullet's contact query.

Skipping must never change what happens: with the ball on or off, the same flights
give the same states and the same contact events at the same physics step, while
the ball skips most of the queries of a flight in the open.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import open_field

import uav_sar_sim.sim as sim_module
from uav_sar_sim.clearance import CONTACT_MARGIN_M, Clearance
from uav_sar_sim.events import EventKind
from uav_sar_sim.sim import Simulator
from uav_sar_sim.state import Setpoint

CYLINDERS = ((0.0, 0.0, 1.0), (10.0, 5.0, 2.0))
HEIGHT = 20.0
VEHICLE_R = 0.35


def _clearance() -> Clearance:
    c = Clearance(CYLINDERS, HEIGHT, 0.25, 1.75, VEHICLE_R)
    c.set_survivor(-8.0, 3.0)
    return c


def _true_distance(x: float, y: float, z: float) -> float:
    """Exact distance from a point outside every shape to the nearest shape."""

    def to_column(cx: float, cy: float, r: float, top: float) -> float:
        dh = max(math.hypot(x - cx, y - cy) - r, 0.0)
        dv = max(z - top, 0.0)
        return math.hypot(dh, dv)

    shapes = [(*c, HEIGHT) for c in CYLINDERS] + [(-8.0, 3.0, 0.25, 1.75)]
    return min([z] + [to_column(*s) for s in shapes])


def test_gap_is_a_lower_bound_on_the_distance_to_contact() -> None:
    rng = np.random.default_rng(0)
    c = _clearance()
    checked = 0
    for x, y, z in rng.uniform((-15, -10, 0.05), (15, 15, 25), size=(3000, 3)):
        if any(math.hypot(x - cx, y - cy) < r and z < HEIGHT for cx, cy, r in CYLINDERS):
            continue
        assert c.gap(x, y, z) <= _true_distance(x, y, z) - VEHICLE_R - CONTACT_MARGIN_M + 1e-12
        checked += 1
    assert checked > 2000


def test_free_far_away_and_not_free_near_each_shape() -> None:
    c = _clearance()
    assert c.free(5.0, -5.0, 10.0)
    assert not c.free(0.0, 1.5, 10.0)  # beside the first cylinder
    assert not c.free(10.0, 5.0, 20.5)  # just above the second
    assert not c.free(-8.0, 3.6, 1.0)  # beside the survivor
    assert not c.free(30.0, 30.0, 0.4)  # low over the ground
    assert c.free(-8.0, 3.0, 3.0)  # well above the survivor


def test_the_ball_follows_the_survivor() -> None:
    c = _clearance()
    assert c.free(-3.0, 3.0, 1.0)  # 5 m from the survivor: a ball of about 4 m
    c.set_survivor(-3.0, 3.5)
    assert not c.free(-3.0, 3.0, 1.0)


def _flight(seed: int, mission, prefilter: bool, fly) -> tuple[list, int]:
    """States and events of a scripted flight, and how often PyBullet was asked."""
    queries = 0
    get_contacts = sim_module._get_contacts

    def counted(*args):
        nonlocal queries
        queries += 1
        return get_contacts(*args)

    sim_module._get_contacts = counted
    try:
        sim = Simulator(mission, seed=seed)
        sim.contact_prefilter = prefilter
        sim.reset(seed=seed, airborne=fly is not _take_off_and_land)
        out = []
        for st in fly(sim):
            out.append(
                (st.position, st.velocity, st.quaternion, st.on_ground, st.lidar.ranges_m)
                + tuple((e.kind, e.time_s, e.detail) for e in st.events)
            )
        sim.close()
    finally:
        sim_module._get_contacts = get_contacts
    return out, queries


def _until_collision(
    sim: Simulator, target: tuple[float, float], speed: float, z: float, steps: int
):
    """Fly straight at ``target`` at ``speed`` and altitude ``z`` until something is hit."""
    tx, ty = target
    for _ in range(steps):
        x, y, _ = sim.pos
        a = math.atan2(ty - y, tx - x)
        sim.set_setpoint(Setpoint.velocity(speed * math.cos(a), speed * math.sin(a), z, a))
        st = sim.step()
        yield st
        if any(e.kind is EventKind.COLLISION for e in st.events):
            return


def _into_nearest_cylinder(sim: Simulator):
    x, y, _ = sim.pos
    cx, cy, _ = min(sim.layout.cylinders, key=lambda c: math.hypot(c[0] - x, c[1] - y) - c[2])
    yield from _until_collision(sim, (cx, cy), 8.0, 10.0, 400)


def _into_the_survivor(sim: Simulator):
    yield from _until_collision(sim, sim.layout.survivor, 3.0, 1.0, 600)


def _take_off_and_land(sim: Simulator):
    x, y, _ = sim.pos
    sim.arm()
    sim.set_setpoint(Setpoint.position(x, y, 3.0, sim.layout.start_yaw))
    for _ in range(60):
        yield sim.step()
    sim.set_setpoint(Setpoint(x=x + 2.0, y=y, vz=-1.0, yaw=sim.layout.start_yaw))
    for _ in range(80):
        yield sim.step()
    sim.disarm()
    sim.set_setpoint(Setpoint.hold(*sim.pos, sim.layout.start_yaw))
    for _ in range(5):
        yield sim.step()


@pytest.mark.parametrize(
    ("mission", "seed", "fly", "events"),
    [
        ("e2", 2, _into_nearest_cylinder, ["hit a cylinder"]),
        (open_field("e1"), 3, _into_the_survivor, ["hit a survivor"]),
        (open_field("e1"), 4, _take_off_and_land, ["left the ground", "touched down"]),
    ],
)
def test_skipping_the_query_changes_nothing(mission, seed, fly, events) -> None:
    with_ball, asked = _flight(seed, mission, True, fly)
    every_step, asked_always = _flight(seed, mission, False, fly)
    assert with_ball == every_step
    seen = [detail for st in with_ball for _, _, detail in st[5:]]
    assert all(any(want in d for d in seen) for want in events), seen
    assert asked_always == 24 * len(every_step)  # one query per physics step
    assert asked < asked_always
