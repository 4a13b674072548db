"""tools/reproduce.py: one tiny run/report round trip, skipping finished work, the CI helper."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import cv2
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "reproduce.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("reproduce", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


rp = _load()


def _assert_picture(path: Path) -> None:
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 300
    assert img.std() > 10.0  # not blank


def test_mean_ci_on_known_numbers() -> None:
    mean, half, n = rp.mean_ci([1.0, 2.0, 3.0])
    assert (mean, n) == (2.0, 3) and half == pytest.approx(2.484, abs=1e-3)
    mean, half, n = rp.mean_ci([5.0, None, math.nan])
    assert (mean, n) == (5.0, 1) and math.isnan(half)
    assert math.isnan(rp.mean_ci([])[0])
    assert rp.t_quantile_975(1) == pytest.approx(12.706, abs=1e-3)
    assert rp.t_quantile_975(31) == pytest.approx(2.0395, abs=1e-4)
    assert rp.t_quantile_975(10**6) == pytest.approx(1.95997, abs=1e-4)


def test_run_report_and_skip(tmp_path: Path, capsys) -> None:
    runs, results = tmp_path / "runs", tmp_path / "results"
    common = ["--runs", str(runs), "--results", str(results), "--threads", "1"]
    cell_args = ["--algos", "td3", "--seeds", "0,1", "--steps", "1100", "--episodes", "1"]
    assert rp.main(["run", *cell_args, *common, "--no-progress"]) == 0
    cell_path = results / "cells" / "td3_s0.json"
    cell = json.loads(cell_path.read_text())
    assert (cell["steps"], cell["episodes"], cell["seed_base"]) == (1100, 1, 1_000_000)
    assert set(cell["results"]) == {"e1", "e2", "e3"}
    assert len(cell["git"]["commit"]) == 40 and isinstance(cell["git"]["dirty"], bool)
    assert cell["train_session_wall_s"] > 0 and cell["eval_wall_s"] > 0
    assert (runs / "td3_s0" / "policy.pt").exists()

    assert rp.main(["report", *common]) == 0
    table = (results / "table3.md").read_text()
    row = next(line for line in table.splitlines() if line.startswith("| TD3 (`td3`)"))
    assert row.count("±") == 9 and "| 2 |" in row
    assert "AHP-TD3 (paper)" in table and "92.7" in table and "- ahp_td3_s2" in table
    data = json.loads((results / "table3.json").read_text())
    e2 = data["aggregate"]["td3"]["missions"]["e2"]["success_rate"]
    assert e2["n"] == 2 and len(e2["values"]) == 2
    assert set(data["cells"]) == {"td3_s0", "td3_s1"} and "ddpg_s0" in data["missing"]
    assert data["fig8"]["algos"]["td3"]["steps"] > 0
    _assert_picture(results / "fig7_curves.png")
    _assert_picture(results / "fig8_paths_e2.png")
    capsys.readouterr()

    # the same command again: nothing to do (a subprocess: the script runs as a script)
    mtime = cell_path.stat().st_mtime_ns
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "run", *cell_args, *common],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count(": skip,") == 2 and cell_path.stat().st_mtime_ns == mtime

    # a lost cell file: re-evaluated, but training is not repeated
    (results / "cells" / "td3_s1.json").unlink()
    log_before = (runs / "td3_s1" / "episodes.csv").read_text()
    assert rp.main(["run", "--only", "td3:1", "--steps", "1100", "--episodes", "1", *common]) == 0
    capsys.readouterr()
    assert (runs / "td3_s1" / "episodes.csv").read_text() == log_before
    assert (results / "cells" / "td3_s1.json").exists()

    policy = str(runs / "td3_s0" / "policy.pt")
    assert rp.main(["profiles", "--policy", policy, "--episodes", "1", *common]) == 0
    md = (results / "drone_profiles.md").read_text()
    assert all(f"| {p} |" in md for p in ("A", "B", "C", "D1", "D2"))
    prof = json.loads((results / "drone_profiles.json").read_text())
    assert set(prof["results"]) == {"A", "B", "C", "D1", "D2"}
    assert "human_failure_rate" in prof["results"]["D2"]["e2"]
