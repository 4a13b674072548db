"""Failure analysis: the exact McNemar test, the paired comparison, the traces and summaries."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import untrained_agent

from agents.learn.failure_analysis import (
    mcnemar_exact,
    paired_success,
    summarise_world,
    trace_episodes,
)


@pytest.mark.parametrize(
    ("b", "c", "want"),
    [
        (0, 0, 1.0),  # no discordant pair: no evidence
        (1, 0, 1.0),  # one pair: 2 * 1/2, capped
        (5, 0, 2 / 32),
        (0, 5, 2 / 32),
        (10, 2, 2 * (1 + 12 + 66) / 4096),  # P(X <= 2), X ~ Bin(12, 1/2), both tails
        (7, 7, 1.0),
    ],
)
def test_mcnemar_is_the_two_sided_binomial_test_of_the_discordant_pairs(
    b: int, c: int, want: float
) -> None:
    assert mcnemar_exact(b, c) == pytest.approx(want, rel=1e-12)


def test_paired_success_counts_each_seed_once_and_only_shared_seeds() -> None:
    first = [{"seed": s, "outcome": o} for s, o in enumerate(["arrival"] * 6 + ["step limit"] * 2)]
    second = [{"seed": s, "outcome": "arrival" if s in (0, 6) else "collision"} for s in range(9)]
    out = paired_success(first, second)
    assert out["pairs"] == 8  # seed 8 only in the second
    assert out["only_first_succeeded"] == 5 and out["only_second_succeeded"] == 1
    assert out["success_first"] == 0.75 and out["success_second"] == 0.25
    assert out["mcnemar_exact_p"] == pytest.approx(mcnemar_exact(5, 1))


def test_traces_of_real_episodes_add_up() -> None:
    agent = untrained_agent()
    rows = trace_episodes(agent, "e1", 3)
    assert [r["seed"] for r in rows] == [1_000_000, 1_000_001, 1_000_002]
    for r in rows:
        assert sum(r[f"steps_l{k}"] for k in range(1, 5)) == r["steps"]
        assert r["closest_m"] >= 0.0 and r["sign_flips_per_100_steps"] <= 200.0
        assert (r["distance_at_step_limit_m"] is None) == (r["outcome"] != "step limit")
        assert r["survivor_drift_m"] == 0.0  # E1: no human factors, nobody moves
    summary = summarise_world(rows)
    assert math.isclose(sum(summary["outcome_share"].values()), 1.0)
    assert math.isclose(sum(summary["step_share_per_category"].values()), 1.0)
    assert summary["survivor_moved_share"] == 0.0 and summary["median_drift_if_moved_m"] is None
    assert summary["median_closest_m"] == pytest.approx(np.median([r["closest_m"] for r in rows]))


def test_the_tool_records_where_the_policy_lay_without_the_machines_folders(tmp_path) -> None:
    import json
    import shutil
    from pathlib import Path

    import failure_modes

    run = tmp_path / "td3_s7"
    run.mkdir()
    shutil.copy(Path(__file__).parents[1] / "agents" / "policies" / "ahp_td3.pt", run / "policy.pt")
    out = tmp_path / "fm"
    given = [str(run / "policy.pt"), "--missions", "e1", "--episodes", "1", "--out", str(out)]
    assert failure_modes.main(given) == 0
    record = json.loads((out / "td3_s7_policy.json").read_text())
    assert record["policy"] == "td3_s7/policy.pt"
    assert str(tmp_path) not in record["command"]
    assert record["command"].endswith(
        "td3_s7/policy.pt --missions e1 --episodes 1 --out " + out.parent.name + "/fm"
    )
    world = record["worlds"]["e1"]
    assert len(world["episodes"]) == 1
    assert world["summary"]["outcome_share"] == {world["episodes"][0]["outcome"]: 1.0}
    # a missing policy is an error naming it, not a traceback
    assert failure_modes.main([str(run / "nothing.pt"), "--missions", "e1", "--episodes", "1"]) == 2
