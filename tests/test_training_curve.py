"""tools/training_curve.py: outcome shares per step window, E2 checks, a clear error."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import load_tool

tc = load_tool("training_curve")
HEADER = (
    "episode,step,world_seed,return,length,success,collision,human_failure,flee_events,"
    "out_of_area,battery_empty,path_length_m,energy_j,discomfort_events,wall_s\n"
)


def _run(folder: Path, outcomes: list[str]) -> Path:
    folder.mkdir()
    lines = [HEADER]
    for i, o in enumerate(outcomes):
        flags = {"success": "0", "collision": "0", "human_failure": "0", "out_of_area": "0"}
        if o in flags:
            flags[o] = "1"
        lines.append(
            f"{i + 1},{(i + 1) * 100},{i},-1.0,100,{flags['success']},{flags['collision']},"
            f"{flags['human_failure']},0,{flags['out_of_area']},0,10.0,100.0,0,{i + 1}.0\n"
        )
    (folder / "episodes.csv").write_text("".join(lines))
    (folder / "eval.csv").write_text(
        "step,episode,episodes,success_rate,collision_rate,human_failure_rate,mean_return,wall_s\n"
        "500,5,20,0.25,0.1,0.0,-3.0,9.0\n"
    )
    return folder


def test_windows_count_each_outcome_and_say_whether_success_still_rises(tmp_path: Path) -> None:
    # 12 episodes of 100 steps: windows of 400 steps hold 4 each
    outcomes = ["collision"] * 4 + ["success", "collision", "step", "step"] + ["success"] * 4
    c = tc.curve(_run(tmp_path / "r", outcomes), 400)
    assert [w["episodes"] for w in c["windows"]] == [4, 4, 4]
    assert [w["success"] for w in c["windows"]] == [0.0, 0.25, 1.0]
    assert [w["collision"] for w in c["windows"]] == [1.0, 0.25, 0.0]
    assert c["still_rising"] and c["steps"] == 1200 and c["episodes"] == 12
    assert c["e2_checks"] == [{"step": 500, "success": 0.25, "episodes": 20}]
    falling = tc.curve(_run(tmp_path / "f", outcomes[::-1]), 400)
    assert not falling["still_rising"]


def test_cli_prints_json_plots_and_names_a_missing_run(tmp_path: Path, capsys) -> None:
    run = _run(tmp_path / "r", ["success", "collision"] * 6)
    png = tmp_path / "curve.png"
    assert tc.main([str(run), "--window", "400", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out[0]["success_last_100"] == pytest.approx(0.5) and png.stat().st_size > 1000
    assert tc.main([str(tmp_path / "nothing")]) == 2
    assert "nothing/episodes.csv does not exist" in capsys.readouterr().err
