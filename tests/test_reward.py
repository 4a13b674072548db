"""Reward terms: signs, ranges, AHP weights by category, progress, loops, terminal terms, errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from agents.env.ahp import CategoryThresholds, load_ahp
from agents.env.outcome import Outcome, classify
from agents.env.reward import EQUAL_WEIGHTS, Reward, StepOutcome, load_reward_config
from agents.learn.algorithm_config import ConfigError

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
    assert t == -1.0 and e == 0.0  # hovering power: time, not energy
    assert o == pytest.approx(-np.exp(-30.0)) and h == 0.0  # far from everything, calm survivor
    # power above hovering costs in proportion, capped at one hover step's energy
    assert r.objectives(dataclasses.replace(BASE, power_w=240.0))[1] == pytest.approx(-0.5)
    assert r.objectives(dataclasses.replace(BASE, power_w=100.0))[1] == 0.0
    assert r.objectives(dataclasses.replace(BASE, power_w=900.0))[1] == -1.0
    # the paper's exp(-d_n) with its sign fixed: a closer obstacle costs more, -1 touching it
    near = [r.objectives(dataclasses.replace(BASE, min_obstacle_m=d))[2] for d in (0, 1, 2, 5)]
    assert near == sorted(near) and near[0] == -1.0
    assert near[1:] == pytest.approx([-np.exp(-1.0), -np.exp(-2.0), -np.exp(-5.0)])


def test_every_objective_stays_in_minus_one_to_zero() -> None:
    """Normalised before the weights apply: random steps in every category."""
    rng = np.random.default_rng(0)
    r = Reward(CFG, THR, load_ahp())
    labels = set()
    for _ in range(5000):
        step = dataclasses.replace(
            BASE,
            power_w=float(rng.uniform(0.0, 1000.0)),
            min_obstacle_m=float(rng.uniform(0.0, 40.0)),
            survivor_distance_m=float(rng.uniform(0.0, 200.0)),
            previous_survivor_distance_m=float(rng.uniform(0.0, 200.0)),
            survivor_speed_mps=float(rng.uniform(0.0, 6.0)),
            uav_speed_mps=float(rng.uniform(0.0, 25.0)),
        )
        out = r(step)
        labels.add(out.label)
        assert all(-1.0 <= v <= 0.0 for v in (out.time, out.energy, out.obstacle, out.human))
    assert labels == {0, 1, 2, 3}


def test_human_term_penalises_fleeing_proximity_and_speed() -> None:
    r = Reward(CFG, THR)

    def human(**kw: float) -> float:
        return r.objectives(dataclasses.replace(BASE, **kw))[3]

    assert human(survivor_distance_m=10.0, uav_speed_mps=4.0) == 0.0
    # 10 m away the survivor is comfortable up to 10 m / 2 s = 5 m/s
    assert r.comfort_speed(10.0) == pytest.approx(10.0 / CFG.comfort_time_to_contact_s)
    fast = human(survivor_distance_m=10.0, uav_speed_mps=8.0)
    assert fast == pytest.approx(-(8.0 - 5.0) / CFG.speed_excess_ref_mps)
    assert human(survivor_distance_m=10.0, uav_speed_mps=8.0, survivor_speed_mps=1.0) == (
        pytest.approx(fast - 1.0 / CFG.flee_speed_ref_mps)
    )
    assert human(survivor_distance_m=10.0, uav_speed_mps=20.0) == -1.0  # capped
    assert human(survivor_distance_m=4.5, uav_speed_mps=2.2) == 0.0  # arriving slowly
    # the comfort limit reaches 40 m out, where 20 m/s is allowed; beyond it, nothing
    far = human(survivor_distance_m=39.0, uav_speed_mps=22.0)
    assert far == pytest.approx(-(22.0 - 19.5) / CFG.speed_excess_ref_mps)
    assert human(survivor_distance_m=41.0, uav_speed_mps=22.0) == 0.0
    assert human(survivor_distance_m=1.5, uav_speed_mps=0.5) == -1.0  # the unsafe zone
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
        # eq. 2 over the normalised objectives, plus the progress term beside it
        assert out.total == pytest.approx(float(np.dot(out.weights, objs)) + out.shaping)
        assert out.time == -1.0
    plain = Reward(CFG, THR, None)(BASE)
    np.testing.assert_allclose(plain.weights, EQUAL_WEIGHTS)


def test_ahp_weights_change_a_step_by_a_share_of_its_reward() -> None:
    """In l3 (near the survivor) AHP's w_h = 0.63 makes a fast approach cost far more."""
    fast = dataclasses.replace(
        BASE, survivor_distance_m=10.0, previous_survivor_distance_m=10.0, uav_speed_mps=18.0
    )
    ahp, equal = Reward(CFG, THR, load_ahp())(fast), Reward(CFG, THR)(fast)
    assert ahp.label == 2
    assert ahp.human == equal.human == -1.0  # 18 m/s where 5 m/s is comfortable
    assert ahp.shaping == equal.shaping  # progress weighs the same under every weight set
    gap = (ahp.weights[3] - 0.25) * ahp.human
    assert gap < -0.35 and ahp.total - equal.total < 0.0


def test_progress_is_a_potential_difference_at_one_weight() -> None:
    r = Reward(CFG, THR)
    k = r.progress_per_m
    assert r.potential(80.0) == pytest.approx(-k * (80.0 - r.arrival_radius_m))
    assert r.potential(2.0) == 0.0  # inside the arrival radius: nothing more to gain
    closer = r(dataclasses.replace(BASE, previous_survivor_distance_m=82.2))
    assert closer.shaping == pytest.approx(k * 2.2)  # 22 m/s toward the survivor
    away = r(dataclasses.replace(BASE, previous_survivor_distance_m=77.8))
    assert away.shaping == pytest.approx(-k * 2.2) and r(BASE).shaping == 0.0
    # the same in every category and under every weight set, and at an episode's end
    for weights in (None, load_ahp()):
        for obstacle in (2.0, 30.0):
            step = dataclasses.replace(BASE, previous_survivor_distance_m=82.2)
            step = dataclasses.replace(step, min_obstacle_m=obstacle)
            assert Reward(CFG, THR, weights)(step).shaping == closer.shaping
    for flag in FLAGS:
        end = r(dataclasses.replace(BASE, previous_survivor_distance_m=82.2, **{flag: True}))
        assert end.shaping == closer.shaping


def test_progress_telescopes_over_any_episode() -> None:
    """sum_t F_t = Phi(s_T) - Phi(s_0): the metres gained, however the episode went."""
    r = Reward(CFG, THR)
    rng = np.random.default_rng(0)
    for trial in range(50):
        steps = int(rng.integers(1, 300))
        d = np.concatenate([[rng.uniform(60, 180)], rng.uniform(0.5, 200.0, steps)])
        total = 0.0
        for t in range(steps):
            flags = {"collided": True} if trial % 2 and t == steps - 1 else {}
            step = dataclasses.replace(
                BASE, previous_survivor_distance_m=d[t], survivor_distance_m=d[t + 1], **flags
            )
            total += r(step).shaping
        assert total == pytest.approx(r.potential(d[-1]) - r.potential(d[0]), abs=1e-9)


WEIGHT_SETS = {
    "equal": None,
    "ahp": load_ahp(),
    "ahp_consistent": load_ahp(l4_variant="consistent"),
}
GAMMA = 0.99  # Table II's discount, the learner's


def _loop_returns(r: Reward, steps: list[StepOutcome]) -> tuple[float, float, float, float]:
    """Discounted and plain sums of a loop's reward and of its time cost, sum w_t."""
    ret = plain = cost = plain_cost = 0.0
    for t, step in enumerate(steps):
        out = r(step)
        ret += GAMMA**t * out.total
        plain += out.total
        cost += GAMMA**t * out.weights[0]
        plain_cost += out.weights[0]
    return ret, cost, plain, plain_cost


def _loop(distances: np.ndarray, obstacles: np.ndarray, power: np.ndarray) -> list[StepOutcome]:
    return [
        dataclasses.replace(
            BASE,
            previous_survivor_distance_m=float(distances[t]),
            survivor_distance_m=float(distances[t + 1]),
            min_obstacle_m=float(obstacles[t]),
            power_w=float(power[t]),
            uav_speed_mps=float(abs(distances[t + 1] - distances[t]) / BASE.dt_s),
        )
        for t in range(len(distances) - 1)
    ]


def test_the_in_and_out_loop_near_a_cylinder_earns_nothing() -> None:
    """Approach at 22 m/s in l1, retreat in l4 15 m from a cylinder, back where it began.

    Under the earlier reward (progress inside AHP's R_t) this loop earned +5.85 every 20
    steps under AHP's weights; now it earns no more than minus its time cost under any
    weights, summed plainly and discounted from its start.
    """
    d = np.concatenate([80.0 - 2.2 * np.arange(11), 58.0 + 2.2 * np.arange(1, 11)])
    obstacles = np.array([30.0] * 10 + [15.0] * 10)
    steps = _loop(d, obstacles, np.full(20, 240.0))
    assert d[0] == pytest.approx(d[-1])
    for name, weights in WEIGHT_SETS.items():
        r = Reward(CFG, THR, weights)
        assert [r(s).label for s in steps] == [0] * 10 + [3] * 10
        ret, cost, plain, plain_cost = _loop_returns(r, steps)
        assert ret <= -cost and plain <= -plain_cost, name


def test_no_closed_loop_earns_more_than_its_time_cost() -> None:
    """Random closed loops through every category, at random speeds, powers and survivors."""
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(150):
        n = int(rng.integers(2, 80))
        d0 = float(rng.uniform(0.0, 280.0))
        if rng.random() < 0.5:
            inner = rng.uniform(0.0, 280.0, n - 1)
        else:
            inner = np.clip(d0 + np.cumsum(rng.uniform(-2.2, 2.2, n - 1)), 0.0, 283.0)
        d = np.concatenate([[d0], inner, [d0]])
        obstacles = rng.choice([rng.uniform(0.0, 20.0), rng.uniform(20.0, 40.0)], n)
        steps = _loop(d, obstacles, rng.uniform(100.0, 400.0, n))
        for weights in WEIGHT_SETS.values():
            r = Reward(CFG, THR, weights)
            seen.update(r(s).label for s in steps)
            _, _, plain, plain_cost = _loop_returns(r, steps)
            assert plain <= -plain_cost + 1e-9
    assert seen == {0, 1, 2, 3}


def test_arriving_pays_better_than_crashing_or_hovering_from_any_start() -> None:
    """From 60-180 m at a steady 15 m/s, arriving beats crashing now and hovering forever.

    At 22 m/s the vehicle draws 1.6 times its hover power (measured on the open mission);
    at 15 m/s this takes 1.6 as well, the worse case for arriving.
    """
    for weights in WEIGHT_SETS.values():
        r = Reward(CFG, THR, weights)
        for distance in (60.0, 120.0, 180.0):
            d = np.append(np.arange(distance, 3.5, -1.5), 3.4)
            steps = _loop(d, np.full(len(d), 30.0), np.full(len(d), 256.0))
            steps[-1] = dataclasses.replace(steps[-1], arrived=True)
            arrive = sum(GAMMA**t * r(s).total for t, s in enumerate(steps))
            start = dataclasses.replace(
                BASE, survivor_distance_m=distance, previous_survivor_distance_m=distance
            )
            crash = r(dataclasses.replace(start, collided=True)).total
            hover = r(start).total / (1.0 - GAMMA)  # the same step forever
            assert crash < hover < arrive, (distance, weights)
            assert r(dataclasses.replace(start, human_failed=True)).total < hover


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


@pytest.mark.parametrize(
    "good,bad_text,match",
    [
        ("energy_ref_w = 160.0", "energy_ref_w = -1", "energy_ref_w"),
        ("arrival_bonus = 50.0", "arival_bonus = 50.0", "arival_bonus"),
        ("progress_per_full_step = 1.1", "progress_per_full_step = -1", "progress_per_full_step"),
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
