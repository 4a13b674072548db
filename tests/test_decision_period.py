"""An agent step held over several control periods: time, reward, endings and bad settings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import untrained_agent

from agents.env.mission_info import load_mission_info
from agents.env.reward import RewardTerms, combine_periods
from agents.env.sar_env import SarEnv
from agents.learn.evaluate import evaluate
from agents.learn.policy_io import card_periods
from agents.learn.torch_files import FileError
from sar_common.config import ConfigError
from uav_sar_sim.mission import load_mission

SHIPPED = Path(__file__).resolve().parent.parent / "missions"


@pytest.fixture(scope="module")
def env():
    e = SarEnv("e1", ahp=False)
    yield e
    e.close()


def test_the_papers_worlds_act_every_half_second_and_stream_at_ten_hz() -> None:
    for name in ("train", "e1", "e2", "e3"):
        info = load_mission_info(name)
        mission = load_mission(name)
        assert info.periods_per_step == mission.episode.periods_per_step == 5
        assert info.step_s == pytest.approx(0.5) and mission.sim.control_hz == 10
        assert mission.episode.max_control_steps == 300 * 5  # 300 agent steps, 150 s
    assert load_mission_info("near").periods_per_step == 1  # absent: every period


def test_one_step_flies_its_periods_and_its_reward_is_their_mean(env: SarEnv) -> None:
    env.reset(seed=3)
    _, reward, term, trunc, info = env.step(np.array([0.5, 0.0]))
    assert not (term or trunc)
    assert info["flight_time_s"] == pytest.approx(0.5)
    t = info["terms"]
    assert t["r_time"] == pytest.approx(-1.0)  # -dt / time_ref in each period, their mean
    for key in ("r_energy", "r_obstacle", "r_human"):
        assert -1.0 <= t[key] <= 0.0
    weighted = sum(t[f"w_{k}"] * t[f"r_{k}"] for k in ("time", "energy", "obstacle", "human"))
    assert reward == pytest.approx(weighted + t["r_shaping"] + t["r_terminal"])


def test_the_same_actions_fly_the_same_path_at_either_period() -> None:
    """Five one-period steps and one five-period step send the same setpoints."""
    a = np.array([0.8, 0.0])
    fine = SarEnv("e1", ahp=False, periods_per_step=1)
    try:
        fine.reset(seed=11)
        for _ in range(5):
            obs_fine, _, _, _, info_fine = fine.step(a)
    finally:
        fine.close()
    coarse = SarEnv("e1", ahp=False)
    try:
        coarse.reset(seed=11)
        obs_coarse, _, _, _, info_coarse = coarse.step(a)
    finally:
        coarse.close()
    assert info_coarse["position_ned"] == pytest.approx(info_fine["position_ned"], abs=1e-9)
    assert info_coarse["path_length_m"] == pytest.approx(info_fine["path_length_m"])
    np.testing.assert_allclose(obs_coarse, obs_fine, atol=1e-6)


def test_a_step_ends_at_the_period_its_episode_ends_in(env: SarEnv) -> None:
    env.reset(seed=5)
    steps, term, trunc = 0, False, False
    while not (term or trunc):
        _, _, term, trunc, info = env.step(np.array([1.0, 0.0]))  # straight on at full speed
        steps += 1
    assert term, info["outcome"]  # a cylinder, the survivor or the edge of the area
    periods = round(info["flight_time_s"] * 10)
    assert (steps - 1) * 5 < periods <= steps * 5


def test_combining_periods_means_the_objectives_and_adds_the_progress() -> None:
    def period(time: float, shaping: float, terminal: float) -> RewardTerms:
        w = (0.25, 0.25, 0.25, 0.25)
        weighted = 0.25 * time
        return RewardTerms(
            0, w, time, 0.0, 0.0, 0.0, shaping, terminal, weighted + shaping + terminal
        )

    one = period(-1.0, 0.3, 0.0)
    assert combine_periods([one]) is one
    step = combine_periods(
        [period(-1.0, 0.3, 0.0), period(-0.5, 0.2, 0.0), period(-1.0, 0.1, 50.0)]
    )
    assert step.time == pytest.approx(-2.5 / 3)
    assert step.shaping == pytest.approx(0.6) and step.terminal == 50.0
    assert step.total == pytest.approx(0.25 * -2.5 / 3 + 0.6 + 50.0)
    with pytest.raises(ValueError, match="at least one"):
        combine_periods([])


@pytest.mark.parametrize("bad", ["0", "2.5", '"five"', "true"])
def test_a_bad_period_count_names_the_file_and_field(tmp_path: Path, bad: str) -> None:
    text = (SHIPPED / "e2.toml").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(text.replace("periods_per_step = 5", f"periods_per_step = {bad}", 1))
    with pytest.raises(ConfigError, match=r"bad.toml.*\[episode\] periods_per_step"):
        load_mission_info(path)
    with pytest.raises(ConfigError, match=r"bad.toml.*periods_per_step"):
        load_mission(path)


def test_a_bad_period_count_for_the_environment_is_refused() -> None:
    for bad in (0, -1, 2.0):
        with pytest.raises(ValueError, match="periods_per_step"):
            SarEnv("e1", periods_per_step=bad)  # type: ignore[arg-type]


def test_a_policy_is_flown_with_the_periods_it_was_trained_with() -> None:
    assert card_periods({}) == 1  # written before the field: acted every control period
    assert card_periods({"periods_per_step": 5}) == 5
    for bad in (0, 2.5, "5", True):
        with pytest.raises(FileError, match="periods_per_step"):
            card_periods({"periods_per_step": bad})
    agent = untrained_agent()
    for periods in (1, 5):
        rows = evaluate(agent, ["e1"], 1, per_episode=True, periods_per_step=periods)
        (row,) = rows["e1"]["episodes"]
        assert row["flight_time_s"] <= row["steps"] * periods * 0.1 + 1e-9
        assert row["flight_time_s"] > (row["steps"] - 1) * periods * 0.1 - 1e-9
