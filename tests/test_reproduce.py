"""tools/reproduce.py: one tiny run/report round trip, skipping finished work, results kept."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from reproduction import cli, speed, stats, store, tables

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "reproduce.py"


def _assert_picture(path: Path) -> None:
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 300
    assert img.std() > 10.0  # not blank


def test_mean_ci_on_known_numbers() -> None:
    mean, half, n = stats.mean_ci([1.0, 2.0, 3.0])
    assert (mean, n) == (2.0, 3) and half == pytest.approx(2.484, abs=1e-3)
    mean, half, n = stats.mean_ci([5.0, None, math.nan])
    assert (mean, n) == (5.0, 1) and math.isnan(half)
    assert math.isnan(stats.mean_ci([])[0])
    assert stats.t_quantile_975(1) == pytest.approx(12.706, abs=1e-3)
    assert stats.t_quantile_975(31) == pytest.approx(2.0395, abs=1e-4)
    assert stats.t_quantile_975(10**6) == pytest.approx(1.95997, abs=1e-4)


def _fake_cells(rates: dict[str, list[float]]) -> dict:
    """Cells whose success rate on every world is the given value per seed."""
    return {
        (algo, seed): {
            "steps": 10,
            "episodes": 200,
            "results": {m: {"success_rate": r, "collision_rate": 0.0} for m in store.MISSIONS},
        }
        for algo, values in rates.items()
        for seed, r in enumerate(values)
    }


def test_targets_verdicts() -> None:
    agg = tables.aggregate(
        _fake_cells({"ahp_td3": [0.95, 0.94, 0.96], "td3": [0.80, 0.82, 0.81], "ddpg": [0.2]})
    )
    rows = tables.targets(agg)
    assert [r["mission"] for r in rows] == ["e1", "e2", "e3"]
    e1 = rows[0]
    assert e1["success"]["mean"] == pytest.approx(0.95) and e1["success"]["n"] == 3
    assert e1["success"]["low"] == pytest.approx(0.95 - 2.484 * 0.01, abs=1e-4)
    assert e1["rivals"]["td3"] == {**e1["rivals"]["td3"], "ahead": True, "separated": True}
    assert e1["rivals"]["ddpg"]["ahead"] is True and e1["rivals"]["ddpg"]["separated"] is None
    assert e1["at_or_above_paper"] is True  # 95.0 >= 92.7

    # TD3 with a wide spread: still behind on the mean, but the intervals overlap
    agg = tables.aggregate(_fake_cells({"ahp_td3": [0.95, 0.94, 0.96], "td3": [0.6, 0.99, 0.9]}))
    verdict = tables.targets(agg)[1]["rivals"]["td3"]
    assert verdict["ahead"] is True and verdict["separated"] is False
    assert tables.targets(agg)[1]["rivals"]["ddpg"] == {
        "success": None,
        "ahead": None,
        "separated": None,
        "paired": None,
    }

    agg = tables.aggregate(_fake_cells({"ahp_td3": [0.5, 0.6], "td3": [0.9, 0.91]}))
    row = tables.targets(agg)[2]
    assert row["rivals"]["td3"]["ahead"] is False and row["at_or_above_paper"] is False
    md = "\n".join(tables.targets_markdown(tables.targets(agg)))
    assert "| E3 | 55.0 [" in md and "behind; intervals overlap" in md


def test_run_speed_crossings_and_fall() -> None:
    # 10 failures, 10 successes, 5 failures, 5 successes; an episode ends every 100 steps
    ok = np.array([0] * 10 + [1] * 10 + [0] * 5 + [1] * 5, dtype=float)
    steps = 100 * np.arange(1, len(ok) + 1)
    r = speed.run_speed(ok, steps, window=4)
    # the 4-episode ratio first reaches 0.5 at episode 12 and 0.8 at episode 14
    assert r["steps_to"] == {"0.5": 1200, "0.8": 1400}
    assert r["largest_fall"] == pytest.approx(1.0)  # from 1.0 down to 0.0 at episode 24
    assert r["final_success"] == pytest.approx(1.0) and r["episodes"] == 30
    never = speed.run_speed(np.zeros(10), 100 * np.arange(1, 11), window=4)
    assert never["steps_to"] == {"0.5": None, "0.8": None} and never["largest_fall"] is None
    # a lucky first episode does not count: windows must be full
    early = speed.run_speed(np.array([1.0, 0, 0, 0, 0, 0]), 100 * np.arange(1, 7), window=4)
    assert early["steps_to"]["0.5"] is None


def test_run_report_and_skip(tmp_path: Path, capsys) -> None:
    runs, results = tmp_path / "runs", tmp_path / "results"
    common = ["--runs", str(runs), "--out", str(results), "--threads", "1"]
    cell_args = ["--algos", "td3", "--seeds", "0,1", "--steps", "1100", "--episodes", "1"]
    assert cli.main(["run", *cell_args, *common, "--no-progress"]) == 0
    cell_path = results / "cells" / "td3_s0.json"
    cell = json.loads(cell_path.read_text())
    assert (cell["steps"], cell["episodes"], cell["seed_base"]) == (1100, 1, 1_000_000)
    assert set(cell["results"]) == {"e1", "e2", "e3"}
    for m, column in cell["eval_episodes"].items():  # each episode, for the paired tests
        assert column["seed"] == [1_000_000] and len(column["outcome"]) == 1
        assert float(column["success"][0]) == cell["results"][m]["success_rate"]
        assert "episodes" not in cell["results"][m]
    assert len(cell["git"]["commit"]) == 40 and isinstance(cell["git"]["dirty"], bool)
    assert bool(cell["git"].get("changed")) == cell["git"]["dirty"]  # which files, when dirty
    assert cell["train_session_wall_s"] > 0 and cell["eval_wall_s"] > 0
    assert (runs / "td3_s0" / "policy.pt").exists()

    assert cli.main(["report", *common, "--cells", str(results / "cells"), "--window", "2"]) == 0
    table = (results / "table3.md").read_text()
    rows = [line for line in table.splitlines() if line.endswith("| seeds and episodes |")]
    assert len(rows) == 3  # one per world: mean [interval] over both seeds' episodes
    assert all(r.startswith("| TD3 (`td3`) | 2 |") and r.count(" [") == 3 for r in rows)
    assert "| AHP-TD3 (`ahp_td3`) | 0 | – | 92.7 |" in table and "- ahp_td3_s2" in table
    assert "## Against the targets" in table
    assert all(f"## {h}" in table for h in ("Paired tests", "E2 against E1", "Ablation"))
    data = json.loads((results / "table3.json").read_text())
    e2 = data["aggregate"]["td3"]["missions"]["e2"]["success_rate"]
    assert e2["n"] == 2 and len(e2["values"]) == 2
    assert set(data["cells"]) == {"td3_s0", "td3_s1"} and "ddpg_s0" in data["missing"]
    flown = data["fig8"]["algos"]["td3"]
    assert flown["steps"] > 0  # each step is five 0.1 s periods; the last may end early
    assert (flown["steps"] - 1) * 0.5 < flown["flight_time_s"] <= flown["steps"] * 0.5 + 1e-9
    assert data["fig8"]["survivor_rings_m"]["safe"] == 3.5
    assert data["fig8"]["world_seed"] == 1_000_000  # no AHP-TD3 cell to choose a world by
    assert "no seed-0 AHP-TD3 arrival" in data["fig8"]["world_rule"]
    assert data["meta"]["bootstrap"]["draws"] == 10_000
    (e2e1,) = data["e2_vs_e1"]  # each seed's one E2 episode against its E1 episode
    assert (e2e1["algo"], e2e1["pairs"], e2e1["seeds"]) == ("td3", 2, [0, 1])
    assert all(t["pairs"] == 0 for t in data["paired"])  # no AHP-TD3 cells to pair with
    assert [t["mission"] for t in data["targets"]] == ["e1", "e2", "e3"]
    assert set(data["learning_speed"]["algos"]["td3"]["runs"]) == {"0", "1"}
    assert "## Learning speed (Fig. 7)" in table
    assert data["targets"][1]["success"] is None  # no AHP-TD3 cells in this run
    assert data["cells"]["td3_s0"]["run_dir"] == str(runs.resolve() / "td3_s0")
    assert "eval_episodes" not in data["cells"]["td3_s0"]  # in the cells' files only
    _assert_picture(results / "fig7_curves.png")
    _assert_picture(results / "fig8_paths_e2.png")
    capsys.readouterr()

    # the same report again: the same numbers leave the files, their time and commit too
    then = "2000-01-01T00:00:00+00:00"
    data["meta"]["written"] = then
    (results / "table3.json").write_text(json.dumps(data, indent=2) + "\n")
    stamped = table.replace(table.split("report` at ")[1].split(".\n")[0], then, 1)
    (results / "table3.md").write_text(stamped)
    before = {n: (results / n).read_bytes() for n in ("table3.md", "table3.json")}
    assert cli.main(["report", *common, "--cells", str(results / "cells"), "--window", "2"]) == 0
    assert f"the same report as written at {then}; left as they are" in capsys.readouterr().out
    assert {n: (results / n).read_bytes() for n in before} == before
    assert cli.main(["report", *common, "--cells", str(results / "cells"), "--window", "1"]) == 0
    assert "wrote " in capsys.readouterr().out  # other numbers: written anew
    assert json.loads((results / "table3.json").read_text())["meta"]["written"] != then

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
    assert cli.main(["run", "--only", "td3:1", "--steps", "1100", "--episodes", "1", *common]) == 0
    capsys.readouterr()
    assert (runs / "td3_s1" / "episodes.csv").read_text() == log_before
    assert (results / "cells" / "td3_s1.json").exists()

    policy = str(runs / "td3_s0" / "policy.pt")
    assert cli.main(["profiles", "--policy", policy, "--episodes", "1", *common]) == 0
    md = (results / "drone_profiles.md").read_text()
    names = ("survey", "A", "B", "C", "D1", "D2", "paper")
    assert all(f"| {p} |" in md for p in names)
    prof = json.loads((results / "drone_profiles.json").read_text())
    assert set(prof["results"]) == set(names)
    assert {"human_failure_rate", "flee_rate"} <= set(prof["results"]["D2"]["e2"])


def test_dropped_names_what_a_write_would_lose() -> None:
    old = {"cells": {"a_s0": {"x": 1}, "b_s0": {}}, "speed": {"algos": {"td3": 1, "ddpg": 2}}}
    new = {"cells": {"a_s0": {"x": 2}}, "speed": {"algos": {"td3": 1}}}
    assert store.dropped(old, new, 2) == ["speed.algos.ddpg"]  # b_s0 was empty: nothing lost
    assert store.dropped(old, {"cells": {}}, 1) == ["cells", "speed"]
    assert store.dropped(None, new, 3) == []


def _git(repo: Path, *args: str) -> str:
    proc = subprocess.run(
        ["git", *args], cwd=repo, capture_output=True, text=True, check=True, timeout=120
    )
    return proc.stdout


def test_run_files_prefer_the_run_folder_then_the_shipped_copy(tmp_path: Path) -> None:
    runs, shipped = tmp_path / "runs", tmp_path / "cells"
    (runs / "td3_s1").mkdir(parents=True)
    shipped.mkdir()
    cell = {"algo": "td3", "seed": 1, "run_dir": str(tmp_path / "moved_away")}
    files = store.RunFiles(runs, shipped)
    assert files.path(cell, "episodes.csv") == shipped / "episodes_td3_s1.csv"
    assert files.path(cell, "policy.pt") == shipped / "policy_td3_s1.pt"
    (runs / "td3_s1" / "episodes.csv").write_text("episode\n")
    assert files.path(cell, "episodes.csv") == runs / "td3_s1" / "episodes.csv"
    assert files.path(cell, "policy.pt") == shipped / "policy_td3_s1.pt"


def test_report_and_profiles_keep_the_shipped_results(tmp_path: Path) -> None:
    """On a fresh clone: the README's report leaves git clean; writing results/ is guarded."""
    repo = tmp_path / "repo"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(repo)], check=True, timeout=300)
    env = {**os.environ, "PYTHONPATH": str(repo)}

    def reproduce(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, str(repo / "tools" / "reproduce.py"), *args],
            cwd=repo,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )

    proc = reproduce("report")
    assert proc.returncode == 0, proc.stderr
    assert (repo / "out" / "reproduce" / "table3.md").exists()
    written = json.loads((repo / "out" / "reproduce" / "table3.json").read_text())
    assert str(repo) not in json.dumps(written)  # paths inside the repository are relative
    # No run folders on a fresh clone: the figures come from the files shipped with the cells.
    assert written["learning_speed"]["algos"] and written["fig7"] and written["fig8"]
    pooled = written["failure_modes"]  # from the traces committed beside the cells
    assert all(pooled[a]["worlds"]["e2"]["episodes"] >= 200 for a in ("td3", "ahp_td3"))
    # Fig. 8's world by its rule: the survivor fled from the seed-0 AHP-TD3, which arrived
    shipped_e2 = json.loads((repo / "results/reproduce/cells/ahp_td3_s0.json").read_text())
    shipped_e2 = shipped_e2["eval_episodes"]["e2"]
    k = shipped_e2["seed"].index(written["fig8"]["world_seed"])
    assert shipped_e2["success"][k] and shipped_e2["fled"][k]
    _assert_picture(repo / "out" / "reproduce" / "fig7_curves.png")
    _assert_picture(repo / "out" / "reproduce" / "fig8_paths_e2.png")
    assert _git(repo, "status", "--porcelain") == ""

    shipped = (repo / "results" / "reproduce" / "table3.json").read_bytes()
    proc = reproduce("report", "--out", "results/reproduce")
    assert proc.returncode == 2 and "--write-results" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    records = sorted(tables.load_cells(repo / "results" / "reproduce" / "cells"))
    assert len(records) >= 2
    kept, lost = (store.cell_name(a, s) for a, s in records[:2])
    one = tmp_path / "one_cell"
    one.mkdir()
    (one / f"{kept}.json").write_bytes(
        (repo / "results" / "reproduce" / "cells" / f"{kept}.json").read_bytes()
    )
    proc = reproduce("report", "--cells", str(one), "--out", "results/reproduce", "--write-results")
    assert proc.returncode == 2 and f"cells.{lost}" in proc.stderr and "--force" in proc.stderr
    assert (repo / "results" / "reproduce" / "table3.json").read_bytes() == shipped
    proc = reproduce("profiles", "--out", "results/reproduce", "--profiles", "survey")
    assert proc.returncode == 2 and "--write-results" in proc.stderr
    proc = reproduce(
        "profiles", "--out", "results/reproduce", "--write-results", "--profiles", "survey"
    )
    assert proc.returncode == 2 and "profile A" in proc.stderr, proc.stderr
    assert _git(repo, "status", "--porcelain") == ""


def test_profiles_markdown_is_the_committed_table_of_its_json() -> None:
    """The drone-profiles table in results/ is what the report code writes from the JSON
    beside it (the table is text formatted from the stored numbers: the same on any CPU)."""
    out = ROOT / "results" / "reproduce"
    data = json.loads((out / "drone_profiles.json").read_text())
    md = tables.profiles_markdown(data["results"], data["meta"], data["paired_with_survey"])
    assert md == (out / "drone_profiles.md").read_text()
    head, align = md.split("\n")[-3 - len(data["results"]) : -1 - len(data["results"])]
    assert head.count("|") == align.count("|") and align.startswith("|---|---:|")
