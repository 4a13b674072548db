"""What ``fly`` tells the operator about the survivor (agents/fly/fly_survivor.py); the flights
in tests/test_fly.py show the same lines from a real flight."""

from __future__ import annotations

from agents.fly.fly_survivor import HAND_STALE_S, HandPoint, SurvivorWatch


def _walk(watch: SurvivorWatch, speeds: list[float]) -> list[str]:
    """The survivor 40 m north of a vehicle at the origin, moving north at each speed for
    one 0.1 s period."""
    lines, north = [], 40.0
    for v in speeds:
        north += v * 0.1
        lines += watch.update((north, 0.0), (v, 0.0), (0.0, 0.0))
    return lines


def test_the_survivor_moving_running_and_stopping_is_said_once_each() -> None:
    watch = SurvivorWatch()
    assert _walk(watch, [0.0] * 20) == []  # a still survivor: nothing to say
    lines = _walk(watch, [0.4] * 4 + [3.0] * 5 + [0.0] * 5)
    assert lines == [
        "fly: the survivor is moving: 0.4 m/s away from the vehicle, 40.0 m from the vehicle",
        "fly: the survivor is running: 3.0 m/s away from the vehicle, 40.5 m from the vehicle",
        "fly: the survivor stopped, 1.7 m from where fly first saw them, 41.7 m from the vehicle",
    ]


def test_a_survivor_going_far_gets_a_line_every_few_metres() -> None:
    watch = SurvivorWatch()
    lines = _walk(watch, [2.5] * 60)  # 15 m in 6 s
    assert lines[0].startswith("fly: the survivor is moving") and "running" in lines[1]
    gone = [line for line in lines if "has gone" in line]
    assert len(gone) == 2 and gone[0].startswith("fly: the survivor has gone 5.0 m"), lines


def test_a_survivor_coming_closer_is_said_to_come_towards_the_vehicle() -> None:
    watch = SurvivorWatch()
    lines = watch.update((40.0, 0.0), (-1.0, 0.0), (0.0, 0.0))
    assert lines == [
        "fly: the survivor is moving: 1.0 m/s towards the vehicle, 40.0 m from the vehicle"
    ]


def test_an_operators_point_is_said_to_be_fixed_old_and_contradicted() -> None:
    hand = HandPoint("--survivor 49.6000000,6.1000000", given_at_s=10.0, disagree_m=3.5)
    assert "stays fixed" in hand.start_line() and "--survivor 49.6" in hand.start_line()
    point = (30.0, 5.0)
    assert hand.update(20.0, point, None) == []
    assert hand.update(20.0, point, (31.0, 5.0)) == []  # a FOLLOW_TARGET that agrees
    said = hand.update(10.0 + HAND_STALE_S, point, (30.0, 12.0))
    assert said == [
        "fly: the operator's survivor point (--survivor 49.6000000,6.1000000) is 60 s old: "
        "the person may have moved since",
        "fly: warning: FOLLOW_TARGET puts the survivor 7.0 m from the operator's point "
        "(--survivor 49.6000000,6.1000000); flying to the operator's point",
    ]
    assert hand.update(200.0, point, (0.0, 0.0)) == []  # each said once
    arrival = hand.arrival_line(95.0, 2.1, 0.4)
    assert arrival.startswith("fly: at the operator's survivor point (--survivor 49.6")
    assert "given 85 s ago" in arrival and "may be stale" in arrival
    assert "arrived" not in arrival
