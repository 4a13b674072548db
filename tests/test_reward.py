"""Reward terms: signs, scales, AHP weights by category, shaping, terminal terms, config errors."""

from __future__ import annotations

import dataclasses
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
)
FLAGS = ("arrived", "collided", "human_failed", "out_of_area", "battery_empty")


def test_objective_signs_and_scales() -> None:
    r = Reward(CFG, THR)
    t, e, o, h = r.objectives(BASE)
    assert t == pytest.approx(-1.0) and e == 0.0  # hovering power: time, not energy
    assert o == 0.0 and h == 0.0  # far from everything, survivor calm
    # power above hovering costs in proportion; a closer obstacle costs more, none beyond 20 m
    assert r.objectives(dataclasses.replace(BASE, power_w=240.0))[1] == pytest.approx(-0.5)
    assert r.objectives(dataclasses.replace(BASE, power_w=100.0))[1] == 0.0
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
    unsafe = r.objectives(dataclasses.replace(BASE, survivor_distance_m=1.5, uav_speed_mps=0.5))[3]
    assert calm == 0.0
    # 10 m away the survivor is comfortable up to 10 m / 2 s = 5 m/s
    assert r.comfort_speed(10.0) == pytest.approx(10.0 / CFG.comfort_time_to_contact_s)
    assert fast == pytest.approx(-(15.0 - 10.0 / 2.0) / CFG.speed_excess_ref_mps)
    slow_near = dataclasses.replace(BASE, survivor_distance_m=4.5, uav_speed_mps=2.2)
    assert r.objectives(slow_near)[3] == 0.0  # arriving slowly is comfortable
    fast_near = dataclasses.replace(BASE, survivor_distance_m=4.5, uav_speed_mps=8.0)
    assert r.objectives(fast_near)[3] == pytest.approx(-(8.0 - 2.25) / CFG.speed_excess_ref_mps)
    # the comfort limit reaches 40 m out, where 20 m/s is allowed; beyond it, nothing
    far = dataclasses.replace(BASE, survivor_distance_m=39.0, uav_speed_mps=22.0)
    assert r.objectives(far)[3] == pytest.approx(-(22.0 - 19.5) / CFG.speed_excess_ref_mps)
    beyond = dataclasses.replace(BASE, survivor_distance_m=41.0, uav_speed_mps=22.0)
    assert r.objectives(beyond)[3] == 0.0
    assert flee == pytest.approx(fast - 0.5)  # 2 m/s of flight over the 4 m/s reference
    assert unsafe == pytest.approx(-1.0)
    # E1: no human-centric factors at all
    off = Reward(CFG, THR, human_factors=False)
    calm_off = dataclasses.replace(BASE, survivor_distance_m=1.5, survivor_speed_mps=3.0)
    assert off.objectives(calm_off)[3] == 0.0


def test_labels_and_ahp_weights_follow_the_category() -> None:
    ahp = load_ahp()
    r = Reward(CFG, THR, ahp)
    cases = {(30.0, 80.0): 0, (5.0, 10.0): 1, (30.0, 10.0): 2, (5.0, 80.0): 3}
    for (obstacle, survivor), label in cases.items():
        step = dataclasses.replace(
            BASE,
            min_obstacle_m=obstacle,
            survivor_distance_m=survivor,
            previous_survivor_distance_m=survivor,
        )
        out = r(step)
        assert out.label == label
        np.testing.assert_allclose(out.weights, ahp.weights(label))
        objs = (out.time, out.energy, out.obstacle, out.human)
        # eq. 2 unscaled (the shaping is off)
        assert out.total == pytest.approx(float(np.dot(out.weights, objs)) + out.shaping)
        assert out.shaping == 0.0 and out.time == pytest.approx(-1.0)
    plain = Reward(CFG, THR, None)(BASE)
    np.testing.assert_allclose(plain.weights, EQUAL_WEIGHTS)


def test_ahp_weights_change_a_step_by_a_share_of_its_reward() -> None:
    """In l3 (near the survivor) AHP's w_h = 0.63 makes a fast approach cost far more."""
    fast = dataclasses.replace(
        BASE, survivor_distance_m=10.0, previous_survivor_distance_m=10.0, uav_speed_mps=18.0
    )
    ahp, equal = Reward(CFG, THR, load_ahp())(fast), Reward(CFG, THR)(fast)
    assert ahp.label == 2
    assert ahp.human == equal.human < -0.7  # 18 m/s where 5 m/s is comfortable
    gap = (ahp.weights[3] - 0.25) * ahp.human
    assert gap < -0.25 and ahp.total - equal.total < 0.0


def test_time_efficiency_is_the_change_of_the_estimated_mission_time() -> None:
    """R_t = -(dt - gained / v_m) / dt: hovering -1, closing at v_m 0, away costs more."""
    assert CFG.mission_speed_mps == 5.0  # PX4's default cruise speed, MPC_XY_CRUISE
    r = Reward(CFG, THR)
    v = CFG.mission_speed_mps
    step = v * BASE.dt_s
    hover = r.objectives(BASE)[0]
    at_speed = r.objectives(dataclasses.replace(BASE, previous_survivor_distance_m=80.0 + step))
    full = r.objectives(dataclasses.replace(BASE, previous_survivor_distance_m=82.2))[0]
    away = r.objectives(dataclasses.replace(BASE, previous_survivor_distance_m=77.8))[0]
    assert hover == pytest.approx(-1.0) and at_speed[0] == pytest.approx(0.0, abs=1e-12)
    assert full == pytest.approx(-1.0 + 2.2 / step)  # 22 m/s toward the survivor
    assert away == pytest.approx(-1.0 - 2.2 / step) and away < hover < full
    # a survivor driven off costs time as well: the distance grows while hovering
    fled = r.objectives(dataclasses.replace(BASE, previous_survivor_distance_m=79.6))[0]
    assert fled < hover
    # over a whole episode R_t sums to minus the steps plus the metres gained at v_m
    d = np.linspace(120.0, 3.0, 61)
    total = sum(
        r.objectives(
            dataclasses.replace(BASE, previous_survivor_distance_m=a, survivor_distance_m=b)
        )[0]
        for a, b in zip(d[:-1], d[1:], strict=True)
    )
    assert total == pytest.approx(-60 + (120.0 - 3.0) / step)


SHAPED = dataclasses.replace(CFG, shaping_per_m=0.45)


def test_shaping_is_off_by_default_and_a_discounted_potential_difference() -> None:
    assert CFG.shaping_per_m == 0.0
    closing = dataclasses.replace(BASE, previous_survivor_distance_m=82.2)
    assert Reward(CFG, THR)(closing).shaping == 0.0
    r = Reward(SHAPED, THR)
    g = SHAPED.gamma
    assert r.potential(80.0) == pytest.approx(-0.45 * (80.0 - r.arrival_radius_m))
    assert r.potential(2.0) == 0.0  # inside the arrival radius
    closer = r(dataclasses.replace(BASE, previous_survivor_distance_m=82.2))
    assert closer.shaping == pytest.approx(g * r.potential(80.0) - r.potential(82.2))
    away = r(dataclasses.replace(BASE, previous_survivor_distance_m=77.8))
    assert away.shaping < 0.0 < closer.shaping
    # Phi = 0 at a terminal state, whatever the distance
    for flag in FLAGS:
        end = r(dataclasses.replace(BASE, **{flag: True}))
        assert end.shaping == pytest.approx(-r.potential(80.0))


def test_shaping_telescopes_over_any_episode() -> None:
    """sum_t gamma^t F_t = gamma^T Phi(s_T) - Phi(s_0), Phi(s_T) = 0 when terminated."""
    r = Reward(SHAPED, THR)
    g = SHAPED.gamma
    rng = np.random.default_rng(0)
    for trial in range(50):
        steps = int(rng.integers(1, 300))
        d = np.concatenate([[rng.uniform(60, 180)], rng.uniform(0.5, 200.0, steps)])
        terminated = bool(trial % 2)
        total = 0.0
        for t in range(steps):
            last = t == steps - 1
            flags = {"collided": True} if terminated and last else {}
            step = dataclasses.replace(
                BASE, previous_survivor_distance_m=d[t], survivor_distance_m=d[t + 1], **flags
            )
            total += g**t * r(step).shaping
        phi_end = r.potential(d[-1], terminal=terminated)
        assert total == pytest.approx(g**steps * phi_end - r.potential(d[0]), abs=1e-9)
        if terminated:
            assert phi_end == 0.0


def test_terminal_rewards_and_one_outcome_per_step() -> None:
    r = Reward(CFG, THR)
    assert r(dataclasses.replace(BASE, arrived=True)).terminal == CFG.arrival_bonus
    for flag, penalty in (
        ("collided", CFG.collision_penalty),
        ("human_failed", CFG.human_failure_penalty),
        ("out_of_area", CFG.out_of_area_penalty),
        ("battery_empty", CFG.battery_empty_penalty),
    ):
        assert r(dataclasses.replace(BASE, **{flag: True})).terminal == -penalty
    # collision beats arrival in the same step; every failure beats an arrival
    assert classify(["arrival", "collision"]) is Outcome.COLLISION
    assert classify(["fleeing", "arrival", "human_fail"]) is Outcome.HUMAN_FAILURE
    assert classify(["arrival", "out_area", "batt_empty"]) is Outcome.OUT_OF_AREA
    assert classify(["batt_empty", "arrival"]) is Outcome.BATTERY_EMPTY
    assert classify(["unsafe", "arrival"]) is Outcome.ARRIVAL
    assert classify(["unsafe", "fleeing"]) is None and classify([]) is None
    assert Outcome.ARRIVAL.success and not Outcome.COLLISION.success


def test_arriving_pays_better_than_crashing_from_any_start() -> None:
    """From 60-180 m at a steady 15 m/s, arriving beats crashing now under any weights.

    At 22 m/s the vehicle draws 1.6 times its hover power (measured on the open mission);
    closing at 15 m/s, R_t earns 2 a step.
    """
    ahp = load_ahp()
    cruise = [-1.0 + 1.5 / (CFG.mission_speed_mps * 0.1), -0.6, 0.0, 0.0]
    g = CFG.gamma
    for distance in (60.0, 120.0, 180.0):
        steps = int(distance / 1.5)
        for weights in (*(ahp.weights(label) for label in range(4)), EQUAL_WEIGHTS):
            cost = float(np.dot(weights, cruise)) * (1.0 - g**steps) / (1.0 - g)
            arrive = cost + g**steps * CFG.arrival_bonus
            assert arrive > -CFG.collision_penalty, (distance, weights)
            assert arrive > -CFG.human_failure_penalty and arrive > -CFG.out_of_area_penalty
            # crashing now never beats hovering on for the whole discounted horizon
            hover = float(np.dot(weights, [-1.0, 0.0, 0.0, 0.0])) / (1.0 - g)
            assert -CFG.collision_penalty < hover < arrive, (distance, weights)


@pytest.mark.parametrize(
    "good,bad_text,match",
    [
        ("energy_ref_w = 160.0", "energy_ref_w = -1", "energy_ref_w"),
        ("arrival_bonus = 50.0", "arival_bonus = 50.0", "arival_bonus"),
        ("gamma = 0.99", "gamma = 1.5", "gamma"),
        ("mission_speed_mps = 5.0", "mission_speed_mps = 0.0", "mission_speed_mps"),
        ("[terminal]", "[finish]", r"\[terminal\]"),
    ],
)
def test_bad_reward_file_names_the_field(
    tmp_path: Path, good: str, bad_text: str, match: str
) -> None:
    src = (Path(__file__).resolve().parents[1] / "missions" / "reward.toml").read_text()
    assert good in src
    bad = tmp_path / "reward.toml"
    bad.write_text(src.replace(good, bad_text))
    with pytest.raises(ConfigError, match=match):
        load_reward_config(bad)
