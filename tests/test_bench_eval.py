"""tools/bench_eval.py refuses what it cannot compare, by name, before timing anything; a
short run says which machine timed it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import load_tool

from sar_common.provenance import machine_info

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


@pytest.mark.parametrize(
    ("given", "why"),
    [("2x0", "must be at least 1"), ("0", "must be at least 1"), ("2x", "not N or NxC")],
)
def test_a_bad_variant_is_refused_by_name(
    given: str, why: str, capsys: pytest.CaptureFixture[str]
) -> None:
    bench = load_tool("bench_eval")
    with pytest.raises(SystemExit) as stop:
        bench.main(["--workers", "1", given])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert why in err and repr(given) in err


def test_variants_name_their_pieces_only_when_they_differ_from_the_default() -> None:
    bench = load_tool("bench_eval")
    assert bench.variant("3") == (3, bench.EVAL_CHUNK)
    assert bench.label(bench.variant("3")) == "workers_3"
    assert bench.label(bench.variant("3x200")) == "workers_3_chunk_200"
    assert bench.label(bench.variant("1x5")) == "workers_1"


def test_a_short_run_names_its_machine_and_splits_its_time_into_stages(
    capsys: pytest.CaptureFixture[str],
) -> None:
    bench = load_tool("bench_eval")
    rc = bench.main(["--episodes", "1", "--missions", "e1", "--rounds", "1", "--workers", "1"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["identical_episodes"] is True and out["episodes"] == 1
    assert out["machine"] == machine_info()
    stages = out["stages_us_per_step"]
    assert {"policy", "simulator_step", "reset"} <= set(stages) and stages["simulator_step"] > 0
