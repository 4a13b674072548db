"""The survivor's answer to approach speed (uav_sar_sim/probes/approach_probe.py, tools/).

The curves must rise with speed and be ordered by design as section II's survey says,
and survivors must react at the speeds trained policies fly near them (median 10.9 m/s,
at most 14.7 m/s within 20 m for the first grid's shipped policy).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import load_tool

from uav_sar_sim.probes.approach_probe import approach, response_curve
from uav_sar_sim.survivor import DESIGN_NAMES, load_profiles

SEEDS = range(150)
SPEEDS = [2.0, 6.0, 10.0, 14.0, 18.0, 22.0]


@pytest.fixture(scope="module")
def curves() -> dict[str, dict[str, list[float]]]:
    profiles = load_profiles()
    return {
        n: response_curve(profiles[n], SPEEDS, SEEDS) for n in ("survey", "paper", *DESIGN_NAMES)
    }


def test_flee_share_rises_with_speed_for_every_design(curves) -> None:
    for name in ("survey", *DESIGN_NAMES):
        flee = curves[name]["flee"]
        assert all(b > a for a, b in zip(flee[:-2], flee[1:-1], strict=True)), (name, flee)
        assert flee[0] < 0.15 and flee[-1] > 0.4, (name, flee)


def test_designs_are_ordered_as_the_survey_says(curves) -> None:
    flee = {n: curves[n]["flee"] for n in DESIGN_NAMES}
    for k, v in enumerate(SPEEDS):
        assert flee["C"][k] < min(flee[n][k] for n in DESIGN_NAMES if n != "C"), v
        assert flee["A"][k] < min(flee[n][k] for n in ("B", "D1", "D2")), v
        assert flee["D1"][k] <= flee["D2"][k], v
        if v >= 6.0:
            assert flee["B"][k] > max(flee[n][k] for n in DESIGN_NAMES if n != "B"), v
    # the counted shares follow each profile's curve
    for name, c in curves.items():
        for share, model in zip(c["flee"], c["model_flee_likelihood"], strict=True):
            assert share == pytest.approx(model, abs=0.09), name


def test_survivors_react_at_the_speeds_policies_fly(curves) -> None:
    survey = dict(zip(SPEEDS, curves["survey"]["flee"], strict=True))
    assert 0.3 < survey[10.0] < 0.7 and 0.45 < survey[14.0] < 0.8
    paper = dict(zip(SPEEDS, curves["paper"]["flee"], strict=True))
    assert paper[10.0] == paper[14.0] == 0.0 and paper[18.0] == 1.0  # the printed threshold


def test_preferred_distance_grows_with_speed_and_failure_is_the_speed_rule(curves) -> None:
    for name in ("survey", *DESIGN_NAMES):
        radius = curves[name]["safe_radius_m"]
        assert radius == sorted(radius) and radius[-1] > radius[0], name
        failure = dict(zip(SPEEDS, curves[name]["human_failure"], strict=True))
        assert failure[22.0] == 1.0, name  # "over 20 m/s within 20 m"
        assert failure[2.0] == 0.0 and list(failure.values()) == sorted(failure.values()), name


def test_fast_approaches_drive_survivors_off_and_slow_ones_do_not(curves) -> None:
    """A runner followed at their own pace runs on for their calm time: past 20 m from 12 m/s."""
    profiles = load_profiles()
    survey = response_curve(profiles["survey"], [2.0, 3.0, 4.0, 12.0, 13.0, 14.0, 15.0], SEEDS)
    failure = dict(zip(survey["speed_mps"], survey["human_failure"], strict=True))
    assert all(failure[v] <= 0.02 for v in (2.0, 3.0, 4.0)), failure
    assert all(failure[v] >= 0.10 for v in (12.0, 13.0, 14.0, 15.0)), failure


def test_an_approach_is_deterministic_per_seed() -> None:
    p = load_profiles()["survey"]
    assert approach(p, 12.0, 5) == approach(p, 12.0, 5)
    outcomes = {approach(p, 12.0, s).fled for s in range(40)}
    assert outcomes == {True, False}
    with pytest.raises(ValueError, match="speed_mps"):
        approach(p, 0.0, 1)


def test_the_tool_writes_json_and_the_picture(tmp_path: Path) -> None:
    tool = load_tool("human_response")
    assert tool.main(["--seeds", "20", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "human_response.json").read_text())
    assert set(data["profiles"]) == {"survey", "paper", *DESIGN_NAMES}
    assert data["profiles"]["B"]["speed_mps"] == [float(v) for v in range(2, 23, 2)]
    assert (tmp_path / "human_response.png").stat().st_size > 10_000
