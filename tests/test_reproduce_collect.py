"""``reproduce.py collect``: a finished cell comes into the cells folder whole and once,
its policy traced beside it by the real failure-modes tool; a cell still training leaves
its logs in ``in_training/``; the tables of both READMEs are rewritten between their
markers and the prose around them kept; and the shipped cells folder is what collect
writes from its own records."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
from pathlib import Path

import pytest

from reproduction import cli, collect
from sar_common.provenance import cpu_kind

SHIPPED = Path(__file__).resolve().parents[1] / "results" / "reproduce" / "cells"
PROSE_HEAD = "# Cells\n\nWritten by hand.\n\n"
PROSE_TAIL = "\n\nWhat the table says: also by hand.\n"


def _readme(path: Path, inside: str = "| old | table |") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(PROSE_HEAD + collect.BEGIN + "\n" + inside + "\n" + collect.END + PROSE_TAIL)


def _grid(tmp_path: Path, name: str = "ahp_td3_s0") -> collect.Folders:
    """A finished cell as ``run`` leaves it (record, run folder), a cell in training, and
    the shipped folders' READMEs, all from the committed files."""
    f = collect.Folders(
        runs=tmp_path / "runs",
        records=tmp_path / "out" / "cells",
        cells=tmp_path / "results" / "cells",
        in_training=tmp_path / "results" / "in_training",
    )
    run = f.runs / name
    run.mkdir(parents=True)
    for filename, prefix in collect.COPIED:
        ext = filename.rpartition(".")[2]
        shutil.copyfile(SHIPPED / f"{prefix}_{name}.{ext}", run / filename)
    record = json.loads((SHIPPED / f"{name}.json").read_text())
    record["run_dir"] = str(run)
    f.records.mkdir(parents=True)
    (f.records / f"{name}.json").write_text(json.dumps(record))
    training = f.runs / "td3_s2"
    training.mkdir()  # its first 300 episodes: a finished cell's log, which always ships
    rows = (SHIPPED / "episodes_td3_s0.csv").read_text().splitlines(keepends=True)[:301]
    (training / "episodes.csv").write_text("".join(rows))
    _readme(f.cells / "README.md")
    _readme(f.in_training / "README.md")
    (f.in_training / f"episodes_{name}.csv").write_text("left from its training\n")
    return f


def test_the_shipped_cells_readme_tables_are_what_collect_writes_from_its_records() -> None:
    readme = SHIPPED / "README.md"
    tables = collect.cells_tables(collect.finished_cells(SHIPPED), SHIPPED)
    assert collect.splice(readme, tables) == readme.read_text()


def test_the_cells_table_says_which_cpu_kind_finished_each_cell() -> None:
    cells = collect.finished_cells(SHIPPED)
    lines = collect.cells_tables(cells, SHIPPED)
    first = lines[2 : lines.index("")]  # the training table, below its head and alignment
    rows = {r.split(" | ")[0][2:]: r.split(" | ")[2] for r in first}
    assert rows and set(rows) == set(cells)
    for name, kind in rows.items():
        assert kind == ("AVX-512" if cells[name]["machine"]["avx512"] else "no AVX-512"), name
    assert cpu_kind(None) == cpu_kind({}) == "?"


def test_a_finished_cell_comes_in_whole_and_once_and_a_training_cell_leaves_its_log(
    tmp_path: Path,
) -> None:
    f = _grid(tmp_path)
    result = collect.collect(f, episodes=1, force=False)

    name = "ahp_td3_s0"
    assert (f.cells / f"{name}.json").read_bytes() == (f.records / f"{name}.json").read_bytes()
    for filename, prefix in collect.COPIED:
        ext = filename.rpartition(".")[2]
        assert (f.cells / f"{prefix}_{name}.{ext}").read_bytes() == (
            f.runs / name / filename
        ).read_bytes()
    traces = json.loads((f.cells / f"failure_modes_{name}.json").read_text())
    policy = f.cells / f"policy_{name}.pt"
    assert traces["policy_sha256"] == hashlib.sha256(policy.read_bytes()).hexdigest()
    assert sorted(traces["worlds"]) == ["e1", "e2", "e3"]
    assert all(len(w["episodes"]) == 1 for w in traces["worlds"].values())
    assert traces["command"].startswith("python tools/failure_modes.py ")
    assert traces["command"].endswith(" --episodes 1")
    assert not (f.in_training / f"episodes_{name}.csv").exists()
    assert f"failure_modes_{name}.json" in result["written"][name]

    readme = (f.cells / "README.md").read_text()
    assert readme.startswith(PROSE_HEAD) and readme.endswith(PROSE_TAIL)
    assert "| old | table |" not in readme
    row = f"| {name} | `8df1139` | no AVX-512 | plateau (+1.99 points) | 300,171 | 3411 |"
    assert row in readme
    assert "| ahp_td3_s0 | 87.0 % | 73.5 % | 66.0 % |" in readme
    assert "| ahp_td3_s0 | E2 |" in readme and "1 episodes a world)" in readme

    log = (f.runs / "td3_s2" / "episodes.csv").read_text()
    assert (f.in_training / "episodes_td3_s2.csv").read_text() == log
    with open(f.runs / "td3_s2" / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    state = result["training"]["td3_s2"]
    assert (state["steps"], state["episodes"]) == (int(rows[-1]["step"]), 300)
    last = rows[-100:]
    assert state["last_100"]["success"] == pytest.approx(
        sum(float(r["success"]) for r in last) / 100
    )
    notes = (f.in_training / "README.md").read_text()
    assert f"| `td3_s2` | {state['steps']:,} | 300 |" in notes
    assert notes.startswith(PROSE_HEAD) and notes.endswith(PROSE_TAIL)

    again = collect.collect(f, episodes=1, force=False)
    assert again["written"][name] == []


def test_a_record_that_differs_from_the_shipped_one_is_kept_unless_forced(
    tmp_path: Path,
) -> None:
    f = _grid(tmp_path)
    collect.collect(f, episodes=1, force=False)
    record = f.records / "ahp_td3_s0.json"
    changed = json.loads(record.read_text())
    changed["finished"] = "2027-01-01T00:00:00+00:00"
    record.write_text(json.dumps(changed))
    with pytest.raises(ValueError, match=r"ahp_td3_s0\.json differs .*--force"):
        collect.collect(f, episodes=1, force=False)
    written = collect.collect(f, episodes=1, force=True)["written"]["ahp_td3_s0"]
    assert written == ["ahp_td3_s0.json"]
    assert (f.cells / "ahp_td3_s0.json").read_bytes() == record.read_bytes()


def test_a_readme_without_the_markers_is_named(tmp_path: Path) -> None:
    f = _grid(tmp_path)
    (f.cells / "README.md").write_text("# Cells\n\nno markers\n")
    with pytest.raises(ValueError, match=r"README\.md lacks the lines"):
        collect.collect(f, episodes=1, force=False)


def test_collect_writes_into_results_only_when_told(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["collect", "--runs", str(tmp_path), "--records", str(tmp_path)]
    assert cli.main([*argv, "--cells", str(SHIPPED)]) == 2
    assert "--write-results" in capsys.readouterr().err
    none = ["--runs", str(tmp_path / "no_runs"), "--records", str(tmp_path / "no_records")]
    assert cli.main(["collect", *none, "--cells", str(tmp_path)]) == 2
    assert "neither cell records" in capsys.readouterr().err
