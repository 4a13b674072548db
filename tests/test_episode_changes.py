"""Per-episode evaluations and the tool that compares two of them."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from conftest import load_tool

from agents.cli import main as cli_main

POLICY = Path(__file__).parent / "data" / "flight_policy.pt"
episode_changes = load_tool("episode_changes")


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("eval") / "eval.json"
    args = ["evaluate", str(POLICY), "--missions", "e1", "--episodes", "4", "--no-progress"]
    assert cli_main([*args, "--per-episode", "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_per_episode_rows_are_the_summary(evaluation: dict) -> None:
    res = evaluation["results"]["e1"]
    rows = res["episodes"]
    assert [r["seed"] for r in rows] == list(range(1_000_000, 1_000_004))
    assert all(r["steps"] > 0 for r in rows)
    assert res["success_rate"] == sum(r["success"] for r in rows) / 4
    assert res["mean_reward"] == pytest.approx(sum(r["reward"] for r in rows) / 4)


def test_an_altered_episode_is_found(evaluation: dict, tmp_path: Path, capsys) -> None:
    before, after = tmp_path / "before.json", tmp_path / "after.json"
    before.write_text(json.dumps(evaluation))
    changed = copy.deepcopy(evaluation)
    rows = changed["results"]["e1"]["episodes"]
    rows[1]["reward"] += 1e-9  # the same outcome, not the same episode
    rows[2]["outcome"] = "collision" if rows[2]["outcome"] != "collision" else "arrival"
    rows[2]["success"] = rows[2]["outcome"] == "arrival"
    after.write_text(json.dumps(changed))
    assert episode_changes.main([str(before), str(after)]) == 0
    report = json.loads(capsys.readouterr().out)["e1"]
    assert report["episodes"] == 4 and report["identical"] == 2 and report["same_outcome"] == 3
    assert report["outcome_changed"] == [
        {"seed": rows[2]["seed"], "before": evaluation["results"]["e1"]["episodes"][2]["outcome"],
         "after": rows[2]["outcome"]}
    ]  # fmt: skip
    assert episode_changes.main([str(before), str(before)]) == 0
    same = json.loads(capsys.readouterr().out)["e1"]
    assert same["identical"] == 4 and same["success_after_within_interval"]


def test_an_evaluation_without_episodes_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"meta": {}, "results": {"e1": {"success_rate": 0.5}}}))
    with pytest.raises(SystemExit, match="evaluate with --per-episode"):
        episode_changes.main([str(path), str(path)])
