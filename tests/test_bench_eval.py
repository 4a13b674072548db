"""tools/bench_eval.py refuses what it cannot compare, by name, before timing anything."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_tool

ROOT = Path(__file__).resolve().parents[1]


def test_compare_refuses_a_folder_that_is_not_a_source_tree(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bench = load_tool("bench_eval")
    with pytest.raises(SystemExit) as stop:
        bench.main(["--compare", str(ROOT), str(tmp_path)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "not a source tree" in err and str(tmp_path) in err


def test_compare_refuses_a_tree_named_twice(capsys: pytest.CaptureFixture[str]) -> None:
    bench = load_tool("bench_eval")
    with pytest.raises(SystemExit) as stop:
        bench.main(["--compare", str(ROOT), str(ROOT / "agents" / "..")])
    assert stop.value.code == 2
    assert "named twice" in capsys.readouterr().err
