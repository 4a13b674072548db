"""tools/same_run.py: two run folders compared tensor by tensor and row by row."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from conftest import load_tool

same_run = load_tool("same_run")


def run_folder(path: Path, weight: float, wall: str = "1.0") -> Path:
    path.mkdir()
    state = {"actor": {"w": torch.full((3, 2), weight)}, "rng": [torch.arange(4)]}
    torch.save(state, path / "policy.pt")
    torch.save({"agent": state, "step": 10}, path / "checkpoint.pt")
    (path / "episodes.csv").write_text(f"episode,step,return,wall_s\n1,10,-3.5,{wall}\n")
    return path


def test_equal_runs_differing_only_in_wall_time(tmp_path: Path, capsys) -> None:
    a, b = run_folder(tmp_path / "a", 0.5), run_folder(tmp_path / "b", 0.5, wall="9.9")
    assert same_run.main([str(a), str(b)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["equal"] and out["policy.pt"]["tensors"] == 2
    assert out["checkpoint.pt"]["tensors"] == 2 and out["episodes.csv"]["rows"] == 1


def test_one_different_weight_is_named(tmp_path: Path, capsys) -> None:
    a, b = run_folder(tmp_path / "a", 0.5), run_folder(tmp_path / "b", 0.5000001)
    assert same_run.main([str(a), str(b)]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["policy.pt"]["differ"] == ["/actor/w"]
    assert out["checkpoint.pt"]["differ"] == ["/agent/actor/w"]
    assert out["episodes.csv"]["equal"] and not out["equal"]


def test_unfinished_run_is_refused(tmp_path: Path, capsys) -> None:
    a = run_folder(tmp_path / "a", 0.5)
    (tmp_path / "b").mkdir()
    assert same_run.main([str(a), str(tmp_path / "b")]) == 2
    assert (
        "no policy.pt, checkpoint.pt, episodes.csv (not a finished run)" in capsys.readouterr().err
    )
    with pytest.raises(SystemExit):
        same_run.main([str(a)])
