"""Reward terms: signs, scales, AHP weighting by category, terminal terms, config errors."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from agents.ahp import CategoryThresholds, load_ahp
from agents.config import ConfigError
from agents.outcome import Outcome, classify
from agents.reward import EQUAL_WEIGHTS, Reward, StepOutcome, load_reward_config

CFG = load_reward_config()
THR = CategoryThresholds(obstacle_near_m=20.0, survivor_near_m=20.0)
BASE = StepOutcome(
    dt_s=0.1,
    power_w=160.0,
    min_obstacle_m=30.0,
    survivor_distance_m=80.0,
    previous_survivor_distance_m=80.0,
    survivor_speed_mps=0.0,
    uav_speed_mps=10.0,
    previous_uav_speed_mps=10.0,
    max_speed_mps=22.0,
)


def test_objective_signs_and_scales() -> None:
    r = Reward(CFG, THR)
    t, e, o, h = r.objectives(BASE)
    assert t == pytest.approx(-1.0) and e == pytest.approx(-1.0)
    assert o == 0.0 and h == 0.0  # far from everything, survivor calm
    # more power costs more; a closer obstacle costs more, none beyond 20 m
    assert r.objectives(dataclasses.replace(BASE, power_w=400.0))[1] < e
    near = [r.objectives(dataclasses.replace(BASE, min_obstacle_m=d))[2] for d in (2, 5, 10, 19)]
    assert near == sorted(near) and all(-1.0 <= v < 0.0 for v in near)
    # the paper's exp(-d) form: obstacle term at 5 m is -exp(-1)
    assert near[1] == pytest.approx(-np.exp(-1.0))


def test_human_term_penalises_fleeing_proximity_and_speed() -> None:
    r = Reward(CFG, THR)
    calm = r.objectives(dataclasses.replace(BASE, survivor_distance_m=10.0, uav_speed_mps=4.0))[3]
    fast = r.objectives(dataclasses.replace(BASE, survivor_distance_m=10.0, uav_speed_mps=15.0))[3]
    flee = r.objectives(
        dataclasses.replace(
            BASE, survivor_distance_m=10.0, uav_speed_mps=15.0, survivor_speed_mps=2.0
        )
    )[3]
    unsafe = r.objectives(dataclasses.replace(BASE, survivor_distance_m=1.5, uav_speed_mps=1.0))[3]
    assert calm == 0.0
    assert fast == pytest.approx(-(15.0 - 5.0) / (20.0 - 5.0))
    assert flee == pytest.approx(fast - 0.5)
    assert unsafe == pytest.approx(-1.0)
    # E1: no human-centric factors at all
    off = Reward(CFG, THR, human_factors=False)
    assert (
        off.objectives(dataclasses.replace(BASE, survivor_distance_m=1.5, survivor_speed_mps=3.0))[
            3
        ]
        == 0.0
    )


def test_labels_and_ahp_weights_follow_the_category() -> None:
    ahp = load_ahp()
    r = Reward(CFG, THR, ahp)
    cases = {(30.0, 80.0): 0, (5.0, 10.0): 1, (30.0, 10.0): 2, (5.0, 80.0): 3}
    for (obstacle, survivor), label in cases.items():
        out = r(
            dataclasses.replace(
                BASE,
                min_obstacle_m=obstacle,
                survivor_distance_m=survivor,
                previous_survivor_distance_m=survivor,
            )
        )
        assert out.label == label
        np.testing.assert_allclose(out.weights, ahp.weights(label))
        objs = (out.time, out.energy, out.obstacle, out.human)
        assert out.total == pytest.approx(CFG.scale * float(np.dot(out.weights, objs)))
        assert r.weighted(out.weights, objs) == pytest.approx(out.total)
    plain = Reward(CFG, THR, None)(BASE)
    np.testing.assert_allclose(plain.weights, EQUAL_WEIGHTS)


def test_progress_and_terminal_terms() -> None:
    r = Reward(CFG, THR)
    closer = r(dataclasses.replace(BASE, previous_survivor_distance_m=82.2))
    away = r(dataclasses.replace(BASE, previous_survivor_distance_m=77.8))
    assert closer.progress == pytest.approx(1.0) and away.progress == pytest.approx(-1.0)
    assert r(dataclasses.replace(BASE, arrived=True)).terminal == CFG.arrival_bonus
    # inside the braking envelope speed costs nothing; above it, shedding speed is progress
    assert r.overspeed(80.0, 22.0) == 0.0
    assert r.overspeed(10.0, 22.0) == pytest.approx(22.0 - 3.0 - math.sqrt(8.0 * 6.5))
    near = dataclasses.replace(BASE, survivor_distance_m=10.0, previous_survivor_distance_m=10.0)
    braking = r(dataclasses.replace(near, previous_uav_speed_mps=20.0, uav_speed_mps=16.0))
    holding = r(dataclasses.replace(near, previous_uav_speed_mps=20.0, uav_speed_mps=20.0))
    assert braking.progress == pytest.approx(2.0 * 4.0 / 2.2) and holding.progress == 0.0
    for flag, penalty in (
        ("collided", CFG.collision_penalty),
        ("human_failed", CFG.human_failure_penalty),
        ("out_of_area", CFG.out_of_area_penalty),
        ("battery_empty", CFG.battery_empty_penalty),
    ):
        assert r(dataclasses.replace(BASE, **{flag: True})).terminal == -penalty
    # hovering through a whole episode costs less than a crash: crashing never pays
    hover = r(dataclasses.replace(BASE, uav_speed_mps=0.0))
    assert -300 * hover.total < CFG.collision_penalty


def test_bad_reward_file_names_the_field(tmp_path: Path) -> None:
    src = (Path(__file__).resolve().parents[1] / "missions" / "reward.toml").read_text()
    bad = tmp_path / "reward.toml"
    bad.write_text(src.replace("energy_ref_w = 160.0", "energy_ref_w = -1"))
    with pytest.raises(ConfigError, match="energy_ref_w"):
        load_reward_config(bad)
    bad.write_text(src.replace("arrival_bonus = 50.0", "arival_bonus = 50.0"))
    with pytest.raises(ConfigError, match="arival_bonus"):
        load_reward_config(bad)


def test_one_outcome_per_step() -> None:
    """Collision beats arrival in the same step; every failure beats an arrival."""
    assert classify(["arrival", "collision"]) is Outcome.COLLISION
    assert classify(["fleeing", "arrival", "human_fail"]) is Outcome.HUMAN_FAILURE
    assert classify(["arrival", "out_area", "batt_empty"]) is Outcome.OUT_OF_AREA
    assert classify(["batt_empty", "arrival"]) is Outcome.BATTERY_EMPTY
    assert classify(["unsafe", "arrival"]) is Outcome.ARRIVAL
    assert classify(["unsafe", "fleeing"]) is None and classify([]) is None
    assert Outcome.ARRIVAL.success and not Outcome.COLLISION.success
