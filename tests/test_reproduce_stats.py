"""Table III's statistics: the two-stage bootstrap, the paired tests, the ablation, the
fallback for cells without episodes. The cells are built here with known per-episode
outcomes: they are the report's input data."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

import reproduction.failures
from reproduction import cli, figures, paired, stats, store, tables
from uav_sar_sim.layout import generate_layout
from uav_sar_sim.mission import load_mission
from uav_sar_sim.survivor import load_profiles

BASE = 1_000_000


def _cell(
    algo: str,
    seed: int,
    success: Sequence[bool] | dict[str, Sequence[bool]],
    first_seed: int = BASE,
    episodes: bool = True,
) -> dict:
    """A cell whose episode k on every world (or on each world of a dict) succeeded or
    collided as ``success`` says; reward 10 for a success, -5 for a collision."""
    per = success if isinstance(success, dict) else dict.fromkeys(store.MISSIONS, success)
    rows, results = {}, {}
    for m, ok in per.items():
        ok = [bool(x) for x in ok]
        rows[m] = {
            "seed": [first_seed + k for k in range(len(ok))],
            "outcome": ["arrival" if x else "collision" for x in ok],
            "success": ok,
            "collision": [not x for x in ok],
            "reward": [10.0 if x else -5.0 for x in ok],
            "steps": [100] * len(ok),
        }
        rate = float(np.mean(ok))
        results[m] = {
            "success_rate": rate,
            "collision_rate": 1.0 - rate,
            "mean_reward": 15.0 * rate - 5.0,
        }
    cell = {"algo": algo, "seed": seed, "steps": 10, "episodes": len(ok), "results": results}
    cell["card"] = {"steps": 10, "episodes": 40, "stopped_by": "steps"}
    if episodes:
        cell["eval_episodes"] = rows
    return cell


def _first(n: int, successes: int) -> list[bool]:
    return [k < successes for k in range(n)]


def _grid(rates: dict[str, Sequence[float]], n: int = 100) -> dict:
    """Cells whose first ``rate * n`` episodes succeed (so that a higher rate's successes
    include a lower one's, episode by episode)."""
    return {
        (a, s): _cell(a, s, _first(n, round(r * n)))
        for a, values in rates.items()
        for s, r in enumerate(values)
    }


def test_bootstrap_is_reproducible_and_contains_the_estimate() -> None:
    rng = np.random.default_rng(3)
    groups = [np.c_[rng.random(150) < p, rng.normal(40.0, 9.0, 150)] for p in (0.6, 0.7, 0.85)]
    a, b = stats.hierarchical_bootstrap(groups), stats.hierarchical_bootstrap(groups)
    assert a.shape == (stats.BOOTSTRAP_DRAWS, 2) and a.tobytes() == b.tobytes()
    point = stats.two_stage_mean(groups)
    low, high = stats.percentile_interval(a)
    assert np.all(low < point) and np.all(point < high)
    assert point[0] == pytest.approx((0.6 + 0.7 + 0.85) / 3, abs=0.05)

    cells = _grid({"td3": [0.6, 0.7, 0.8]})
    first = json.dumps(store.plain(tables.aggregate(cells)))
    assert json.dumps(store.plain(tables.aggregate(cells))) == first

    def report() -> list[str]:  # all but the line with the time it was written
        md = tables.table3_markdown(tables.aggregate(cells), cells, [], {})
        return [line for line in md.splitlines() if not line.startswith("Written by")]

    assert report() == report()
    v = paired.intervals(cells, "td3", "e2")["success_rate"]
    assert v["low"] < v["mean"] < v["high"] and v["mean"] == pytest.approx(0.7)
    assert v["method"] == paired.BOTH_EPISODES and v["episodes"] == 300


def test_the_interval_shrinks_as_episodes_grow() -> None:
    def width(n: int, seeds: int) -> float:
        cells = {("td3", s): _cell("td3", s, [k % 10 < 7 for k in range(n)]) for s in range(seeds)}
        v = paired.intervals(cells, "td3", "e1")["success_rate"]
        return v["high"] - v["low"]

    for seeds in (1, 3):
        narrow, wide = width(800, seeds), width(50, seeds)
        assert 3.0 < wide / narrow < 5.0  # 1 / sqrt(n): sqrt(16) = 4
    # one seed of 400 episodes at 70 %: the binomial interval's half-width 1.96 sqrt(pq / n)
    assert width(400, 1) / 2 == pytest.approx(1.96 * math.sqrt(0.21 / 400), abs=0.005)


def test_one_seed_is_the_episode_bootstrap_of_that_seed() -> None:
    x = np.c_[np.arange(120) % 3 == 0, np.linspace(-5.0, 30.0, 120)]
    assert np.array_equal(stats.hierarchical_bootstrap([x]), stats.episode_bootstrap(x))
    cells = {("ddpg", 4): _cell("ddpg", 4, [k % 3 == 0 for k in range(120)])}
    v = paired.intervals(cells, "ddpg", "e3")["success_rate"]
    low, high = stats.percentile_interval(stats.episode_bootstrap(x[:, 0]))
    assert (v["low"], v["high"]) == (low[0], high[0]) and v["method"] == paired.EPISODES_ONLY
    md = "\n".join(tables.targets_markdown(tables.targets(tables.aggregate(cells), None, "ddpg")))
    assert "1 seed: episodes only" in md


def test_ragged_groups_weigh_each_seed_equally() -> None:
    groups = [np.ones(10), np.zeros(200)]
    assert stats.two_stage_mean(groups)[0] == 0.5
    reps = stats.hierarchical_bootstrap(groups)
    # both seeds constant: a replicate is 0, 0.5 or 1 by the seeds drawn (1/4, 1/2, 1/4)
    assert set(np.unique(reps)) == {0.0, 0.5, 1.0}
    assert np.mean(reps == 0.5) == pytest.approx(0.5, abs=0.02)


def test_paired_test_finds_40_discordant_pairs_all_one_way() -> None:
    # AHP-TD3 succeeds on the first 70 of 100 episodes of each seed, TD3 on the first 50;
    # over two seeds that is 40 pairs where only AHP-TD3 succeeded, none the other way
    cells = _grid({"ahp_td3": [0.7, 0.7], "td3": [0.5, 0.5]})
    t = paired.paired_difference(cells, ("ahp_td3", "e1"), ("td3", "e1"))
    assert (t["only_first_succeeded"], t["only_second_succeeded"]) == (40, 0)
    assert t["mcnemar_exact_p"] < 1e-6 and t["mcnemar_exact_p"] == pytest.approx(2 * 0.5**40)
    assert t["pairs"] == 200 and t["seeds"] == [0, 1]
    d = t["difference"]
    assert d["mean"] == pytest.approx(0.2) and 0.0 < d["low"] <= d["mean"] <= d["high"]
    assert (t["first"]["success"], t["second"]["success"]) == (0.7, 0.5)


def test_paired_test_finds_nothing_in_balanced_discordance() -> None:
    # 20 episodes only the first succeeds in, 20 only the second: p = 1, 0 in the interval
    a = [k < 50 for k in range(100)]
    b = [k < 30 or 50 <= k < 70 for k in range(100)]
    cells = {("ahp_td3", 0): _cell("ahp_td3", 0, a), ("td3", 0): _cell("td3", 0, b)}
    t = paired.paired_difference(cells, ("ahp_td3", "e2"), ("td3", "e2"))
    assert (t["only_first_succeeded"], t["only_second_succeeded"]) == (20, 20)
    assert t["mcnemar_exact_p"] == 1.0
    assert t["difference"]["mean"] == 0.0 and t["difference"]["low"] < 0 < t["difference"]["high"]


def test_mcnemar_is_the_binomial_tail() -> None:
    # 3 against 12 discordant pairs: 2 * P(X <= 3), X ~ Binomial(15, 1/2)
    tail = (1 + 15 + 105 + 455) / 2**15
    a = [k < 3 for k in range(30)]
    b = [3 <= k < 15 for k in range(30)]
    cells = {("ahp_td3", 0): _cell("ahp_td3", 0, a), ("ddpg", 0): _cell("ddpg", 0, b)}
    t = paired.paired_difference(cells, ("ahp_td3", "e3"), ("ddpg", "e3"))
    assert (t["only_first_succeeded"], t["only_second_succeeded"]) == (3, 12)
    assert t["mcnemar_exact_p"] == 2 * tail == 0.03515625


def test_intervals_print_to_one_decimal_and_zero_without_a_sign() -> None:
    assert stats.fmt_interval(0.8875, 0.845, 0.925, 100) == "88.8 [84.5, 92.5]"
    assert stats.fmt_interval(-0.135, -0.17, -0.1025, 100, signed=True) == "-13.5 [-17.0, -10.2]"
    # a difference that rounds to zero is zero, not "-0.0"
    assert stats.fmt_interval(-0.0004, -0.02, 0.0001, 100, signed=True) == "+0.0 [-2.0, +0.0]"
    assert stats.fmt_interval(-0.0004, -0.0004, 0.01, 100) == "0.0 [0.0, 1.0]"
    assert stats.fmt_interval(0.5, math.nan, math.nan, 100) == "50.0"
    assert stats.fmt_interval(math.nan, 0.1, 0.2, 100) == "–"


def test_pairs_are_the_common_training_and_world_seeds() -> None:
    # success by the world seed's parity on both sides: paired by seed, nothing differs;
    # paired by position (B's episodes start 51 seeds later) every pair would
    parity = [(BASE + k) % 2 == 0 for k in range(100)]
    later = [(BASE + 51 + k) % 2 == 0 for k in range(100)]
    cells = {
        ("ahp_td3", 0): _cell("ahp_td3", 0, parity),
        ("ahp_td3", 2): _cell("ahp_td3", 2, parity),
        ("td3", 0): _cell("td3", 0, later, first_seed=BASE + 51),
        ("td3", 3): _cell("td3", 3, parity),
    }
    t = paired.paired_difference(cells, ("ahp_td3", "e1"), ("td3", "e1"))
    assert t["seeds"] == [0] and t["pairs"] == 49  # world seeds BASE + 51 .. BASE + 99
    assert t["one_side_only"] == ["ahp_td3_s2", "td3_s3"]
    assert (t["only_first_succeeded"], t["only_second_succeeded"]) == (0, 0)
    assert t["difference"]["mean"] == 0.0 and t["mcnemar_exact_p"] == 1.0
    md = "\n".join(paired.paired_markdown(paired.paired_tests(cells)))
    assert "| E1 | TD3 |" in md and "49 (1 seed) | ahp_td3_s2, td3_s3 |" in md


def test_e1_and_e2_share_every_evaluation_layout() -> None:
    """What pairing E2's episodes with E1's rests on: the same cylinders, start, survivor
    and battery from each of the 200 evaluation seeds (E3's survivor stands elsewhere)."""
    e1, e2, e3 = (load_mission(m) for m in store.MISSIONS)
    seeds = range(BASE, BASE + 200)
    assert all(generate_layout(e1, s) == generate_layout(e2, s) for s in seeds)
    assert not any(generate_layout(e1, s) == generate_layout(e3, s) for s in seeds)


def test_e2_against_e1_pairs_each_cell_with_itself() -> None:
    # the survivor ends 10 of E1's 60 successes per seed in E2
    per = {"e1": _first(100, 60), "e2": _first(100, 50), "e3": _first(100, 5)}
    cells = {("td3", s): _cell("td3", s, per) for s in range(3)}
    (t,) = paired.e2_against_e1(cells, ["td3"])
    assert t["algo"] == "td3" and t["pairs"] == 300
    assert (t["only_first_succeeded"], t["only_second_succeeded"]) == (0, 30)
    assert t["difference"]["mean"] == pytest.approx(-0.1) and t["difference"]["high"] < 0
    assert t["mcnemar_exact_p"] == pytest.approx(2 * 0.5**30)
    md = "\n".join(paired.e2_e1_markdown([t]))
    assert "| TD3 (`td3`) | 50.0 | 60.0 | -10.0 [" in md and "| 0 / 30 |" in md


def test_ablation_effects_on_constructed_cells() -> None:
    cells = _grid(
        {"td3": [0.5, 0.5], "td3_ahp": [0.7, 0.7], "td3_ser": [0.6, 0.6], "ahp_td3": [0.9, 0.9]}
    )
    table = paired.ablation(cells)
    assert set(table) == set(store.MISSIONS)
    e2 = table["e2"]
    assert {a: v["mean"] for a, v in e2["success"].items()} == pytest.approx(
        {"td3": 0.5, "td3_ser": 0.6, "td3_ahp": 0.7, "ahp_td3": 0.9}
    )
    effects = {(e["factor"], e["held"]): e for e in e2["effects"]}
    expect = {
        ("AHP", "without SER"): ("td3_ahp", "td3", 0.2),
        ("AHP", "with SER"): ("ahp_td3", "td3_ser", 0.3),
        ("SER", "without AHP"): ("td3_ser", "td3", 0.1),
        ("SER", "with AHP"): ("ahp_td3", "td3_ahp", 0.2),
    }
    for key, (on, off, size) in expect.items():
        e = effects[key]
        assert (e["with"], e["without"]) == (on, off)
        assert e["difference"]["mean"] == pytest.approx(size)
        assert e["difference"]["low"] > 0 and e["only_second_succeeded"] == 0
        assert e["only_first_succeeded"] == round(size * 200)

    del cells[("td3_ser", 0)], cells[("td3_ser", 1)]
    table = paired.ablation(cells)
    assert table["e1"]["success"]["td3_ser"] is None
    gone = [e for e in table["e1"]["effects"] if "td3_ser" in (e["with"], e["without"])]
    assert len(gone) == 2 and all(e["difference"] is None and e["pairs"] == 0 for e in gone)
    md = "\n".join(paired.ablation_markdown(table))
    assert "| – (`td3_ser`) |" in md and "| 90.0 [" in md
    assert "| E1 | SER: `td3_ser` − `td3` | without AHP | – | 0 / 0 | – | 0 (0 seeds) |" in md


def test_cells_without_episodes_fall_back_and_are_named() -> None:
    cells = _grid({"ahp_td3": [0.8, 0.9], "td3": [0.6, 0.7]})
    cells[("ahp_td3", 1)] = _cell("ahp_td3", 1, _first(100, 90), episodes=False)
    agg = tables.aggregate(cells)
    v = agg["ahp_td3"]["missions"]["e1"]["success_rate"]
    i = v["interval"]
    assert i["method"] == paired.SEEDS_ONLY and i["lacking"] == ["ahp_td3_s1"]
    assert i["low"] == pytest.approx(v["mean"] - v["half_width"])  # Student t over 2 seeds
    assert agg["td3"]["missions"]["e1"]["success_rate"]["interval"]["method"] == (
        paired.BOTH_EPISODES
    )
    tests = tables.table3_tests(cells, agg)
    t = tests["paired"][0]
    assert (t["mission"], t["rival"], t["seeds"], t["pairs"]) == ("e1", "td3", [0], 100)
    assert t["lacking"] == ["ahp_td3_s1"]
    md = tables.table3_markdown(agg, cells, [], {}, None, tests)
    assert "seeds only (Student t); no episode rows: seed 1 |" in md
    # trained steps and episodes from the card, then evaluation episodes a world
    assert "| ahp_td3_s1 | 10 | 40 | 100 | no |" in md and "| td3_s1 | 10 | 40 | 100 | yes |" in md
    json.dumps(store.plain(tests), allow_nan=False)
    # the first grid's cells (no episodes at all) still make the whole report
    old = {k: {**c, "eval_episodes": None} for k, c in cells.items()}
    agg = tables.aggregate(old)
    md = tables.table3_markdown(agg, old, [], {})
    assert "## Paired tests" in md and "## Ablation" in md and "0 (0 seeds)" in md


def test_malformed_episode_columns_name_the_cell_and_field() -> None:
    cell = _cell("td3", 0, _first(10, 5))
    cell["eval_episodes"]["e2"]["reward"] = cell["eval_episodes"]["e2"]["reward"][:9]
    with pytest.raises(ValueError, match=r"td3_s0: eval_episodes\.e2\.reward has 9 entries"):
        paired.cell_episodes(cell, "e2", "td3_s0")
    del cell["eval_episodes"]["e1"]["collision"]
    with pytest.raises(ValueError, match=r"td3_s0: eval_episodes\.e1 has no column 'collision'"):
        paired.cell_episodes(cell, "e1", "td3_s0")
    cell["eval_episodes"]["e3"]["seed"][1] = BASE
    with pytest.raises(ValueError, match=r"eval_episodes\.e3\.seed repeats"):
        paired.cell_episodes(cell, "e3", "td3_s0")
    with pytest.raises(ValueError, match="at least one group"):
        stats.hierarchical_bootstrap([])


def test_cells_folder_leaves_out_other_json_and_names_broken_files(tmp_path: Path, capsys) -> None:
    cell = _cell("td3", 0, _first(4, 3))
    (tmp_path / "td3_s0.json").write_text(json.dumps(cell))
    (tmp_path / "failure_modes_td3_s0.json").write_text(json.dumps({"worlds": {}}))  # known
    (tmp_path / "notes.json").write_text(json.dumps({"missions": {}}))
    (tmp_path / "ddpg_s0.json").write_text('{"algo": "ddpg", "seed": 0, "resu')
    cells = tables.load_cells(tmp_path)
    assert list(cells) == [("td3", 0)] and cells[("td3", 0)]["results"] == cell["results"]
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2, err
    assert "ddpg_s0.json" in err[0] and "unreadable" in err[0]
    assert "1 JSON file(s)" in err[1] and "notes.json" in err[1] and "failure" not in err[1]


def test_fig7_means_seeds_to_the_shortest_run_and_draws_longer_runs_on(tmp_path: Path) -> None:
    cells = {}
    for seed, n in ((0, 30), (1, 50)):
        cells[("td3", seed)] = {"algo": "td3", "seed": seed, "run_dir": str(tmp_path / "gone")}
        lines = ["episode,step,return,success"]
        lines += [f"{k + 1},{10 * (k + 1)},{float(k)},{int(k % 2 == 0)}" for k in range(n)]
        (tmp_path / f"episodes_td3_s{seed}.csv").write_text("\n".join(lines) + "\n")
    files = store.RunFiles(tmp_path / "runs", tmp_path)
    summary = figures.fig7_curves(cells, files, tmp_path / "fig7.png", window=5)
    assert summary["algos"]["td3"] == {
        "runs": 2,
        "episodes_plotted": 30,
        "episodes_per_run": [30, 50],
    }
    assert (summary["return_min"], summary["return_max"]) == (0.0, 47.0)  # over all 50 episodes
    assert (tmp_path / "fig7.png").stat().st_size > 10_000


def test_fig8_rings_come_from_the_survivor_profile() -> None:
    survey = load_profiles()["survey"]
    assert figures.survivor_rings(survey) == {
        2.0: "unsafe",
        3.5: "safe",
        20.0: "drift limit, fast-approach range",
    }
    wider = dataclasses.replace(survey, safe_proximity_m=5.0, failure_range_m=15.0)
    assert figures.survivor_rings(wider) == {
        2.0: "unsafe",
        5.0: "safe",
        15.0: "fast-approach range",
        20.0: "drift limit",
    }


def test_the_report_command_writes_the_statistics(tmp_path: Path, capsys) -> None:
    """``reproduce.py report`` over cells of both kinds: every table in table3.md, every
    number in table3.json, the episodes themselves left in the cells' files."""
    cells = _grid({"ahp_td3": [0.7, 0.7], "td3": [0.5, 0.5], "td3_ser": [0.6]})
    cells[("ddpg", 0)] = _cell("ddpg", 0, _first(100, 20), episodes=False)
    for (algo, seed), cell in cells.items():
        store.write_json(tmp_path / "cells" / f"{store.cell_name(algo, seed)}.json", cell)
    out = tmp_path / "out"
    args = ["report", "--cells", str(tmp_path / "cells"), "--out", str(out)]
    assert cli.main([*args, "--runs", str(tmp_path / "runs"), "--seeds", "0,1"]) == 0
    capsys.readouterr()
    md = (out / "table3.md").read_text()
    for section in (
        "Against the targets",
        "The paper's claim against ours",
        "Paired tests",
        "E2 against E1",
        "Ablation",
    ):
        assert f"\n## {section}\n" in md
    assert "| DDPG (`ddpg`) | 1 | 20.0 | 79.3 |" in md  # one seed, no episodes: no interval
    assert "| TD3 + SER (`td3_ser`) | 1 | 60.0 [" in md and "1 seed: episodes only" in md
    data = json.loads((out / "table3.json").read_text())
    assert data["meta"]["bootstrap"]["draws"] == stats.BOOTSTRAP_DRAWS
    vs_td3 = next(t for t in data["paired"] if (t["mission"], t["rival"]) == ("e1", "td3"))
    assert (vs_td3["only_first_succeeded"], vs_td3["only_second_succeeded"]) == (40, 0)
    vs_ddpg = next(t for t in data["paired"] if t["rival"] == "ddpg")
    assert vs_ddpg["pairs"] == 0 and vs_ddpg["lacking"] == ["ddpg_s0"]
    target = data["targets"][0]["rivals"]["td3"]
    assert target["separated"] is True and target["paired"]["mcnemar_exact_p"] < 1e-6
    assert data["ablation"]["e3"]["success"]["td3_ahp"] is None
    assert "eval_episodes" not in data["cells"]["td3_s0"]


def test_fig8_picks_a_world_where_the_survivor_fled_and_ahp_td3_arrived() -> None:
    def record(success: list[bool], fled: list[bool]) -> dict:
        seeds = list(range(1_000_000, 1_000_000 + len(success)))
        return {"eval_episodes": {"e2": {"seed": seeds, "success": success, "fled": fled}}}

    both = record([False, True, True, True], [True, False, True, True])
    assert figures.fig8_world({("ahp_td3", 0): both}, 0) == (1_000_002, figures.FIG8_RULE)
    calm = {("ahp_td3", 0): record([False, True], [True, False])}
    assert figures.fig8_world(calm, 0) == (
        1_000_001,
        "the first E2 evaluation world in which AHP-TD3 arrived",
    )
    assert figures.fig8_world(calm, 1) is None  # no seed-1 AHP-TD3 cell
    assert figures.fig8_world({("td3", 0): both}, 0) is None  # the rule reads AHP-TD3 only
    assert figures.fig8_world({("ahp_td3", 0): record([False], [True])}, 0) is None
    older = record([False, True], [True, True])  # a record written before it kept "fled"
    del older["eval_episodes"]["e2"]["fled"]
    assert figures.fig8_world({("ahp_td3", 0): older}, 0)[0] == 1_000_001


def test_fig8_seed_is_an_integer_or_auto(capsys) -> None:
    parser = cli.build_parser()
    assert parser.parse_args(["report"]).fig8_seed == "auto"
    assert parser.parse_args(["report", "--fig8-seed", "1000007"]).fig8_seed == 1_000_007
    for bad in ("first", "-3"):
        with pytest.raises(SystemExit):
            parser.parse_args(["report", "--fig8-seed", bad])
        assert "--fig8-seed" in capsys.readouterr().err


def test_the_claims_say_what_the_intervals_and_paired_tests_decided() -> None:
    rates = {
        "ahp_td3": {"e1": 90, "e2": 88, "e3": 30},
        "td3": {"e1": 50, "e2": 86, "e3": 30},
        "ddpg": {"e1": 100, "e2": 20, "e3": 30},
    }
    cells = {
        (a, 0): _cell(a, 0, {m: _first(100, k) for m, k in per.items()}) for a, per in rates.items()
    }
    e1, e2, e3 = tables.table3_tests(cells, tables.aggregate(cells))["claims"]
    assert e1["beats"] == {"td3": True, "ddpg": False}
    assert "beats TD3's 50.0 % [" in e1["text"] and "is behind DDPG's 100.0 % [" in e1["text"]
    assert "with the intervals apart" in e1["text"].split("is behind DDPG's")[1]
    assert "holds against TD3, not against DDPG" in e1["text"]
    assert "(paired on the 100 worlds of seed 0: +40.0 points [" in e1["text"]
    assert e1["text"].startswith("E1: the paper has AHP-TD3 92.7 %, TD3 88.4 %, DDPG 79.3 %")
    assert e2["beats"] == {"td3": False, "ddpg": True}  # 88 against 86: ahead, overlapping
    assert "on the mean, the intervals overlapping" in e2["text"]
    assert e2["why"] == [
        "AHP-TD3 leads on the mean only, its seeds at 88.0 % on seed 0 and TD3's at 86.0 % "
        "on seed 0"
    ]  # no failure-modes traces given: the seeds' rates alone
    assert e2["falls_from_e1"] == {"ddpg": True, "td3": False, "ahp_td3": False}
    assert "DDPG falls 80.0 points [" in e2["text"] and "(paper 11.1)" in e2["text"]
    assert "AHP-TD3 does not fall measurably (2.0 points [" in e2["text"]
    assert "falls_from_e1" not in e3 and e3["beats"] == {"td3": False, "ddpg": False}
    assert "is level with TD3's 30.0 %" in e3["text"] and "holds against no rival" in e3["text"]
    bare = {**cells, ("ahp_td3", 0): _cell("ahp_td3", 0, _first(100, 90), episodes=False)}
    no_interval = tables.table3_tests(bare, tables.aggregate(bare))["claims"][0]["text"]
    assert "AHP-TD3 has 90.0 % (1 seed)" in no_interval and "nan" not in no_interval
    lonely = {("td3", 0): cells[("td3", 0)]}
    (first, *_) = tables.table3_tests(lonely, tables.aggregate(lonely))["claims"]
    assert first["beats"] == {"td3": None, "ddpg": None} and "no AHP-TD3 cells" in first["text"]


def test_a_lead_on_every_seed_that_the_seeds_spread_keeps_from_a_separation_says_so() -> None:
    """Ahead on each seed and in the paired test, yet the intervals over seeds overlap
    because the rival's seeds lie far apart: the claim says that, not "on the mean only"."""
    cells = _grid({"ahp_td3": [0.6, 0.64], "td3": [0.2, 0.56]})
    (e1, *_) = tables.table3_tests(cells, tables.aggregate(cells))["claims"]
    assert e1["beats"]["td3"] is False and "the intervals overlapping" in e1["text"]
    assert "points [+" in e1["text"].split("is ahead of TD3's")[1]  # the paired interval > 0
    assert e1["why"] == [
        "AHP-TD3 is ahead on the same worlds (the paired interval is above zero) and on 2 of "
        "2 seeds (seed 0 60.0 % against 20.0 %, seed 1 64.0 % against 56.0 %), but the seeds "
        "spread (AHP-TD3 from 60.0 % to 64.0 %, TD3 from 20.0 % to 56.0 %), so the intervals "
        "over seeds overlap"
    ]
    level = _grid({"ahp_td3": [0.6, 0.64], "td3": [0.62, 0.56]})  # ahead on one seed of two
    (e1, *_) = tables.table3_tests(level, tables.aggregate(level))["claims"]
    assert e1["why"][0].startswith("AHP-TD3 leads on the mean only, its seeds at 60.0 % / 64.0 %")


def test_where_the_ordering_fails_the_claim_says_why_from_the_failure_modes() -> None:
    rates = {"ahp_td3": {"e1": 90, "e2": 60, "e3": 80}, "td3": {"e1": 95, "e2": 80, "e3": 40}}
    cells = {
        (a, 0): _cell(a, 0, {m: _first(100, k) for m, k in per.items()}) for a, per in rates.items()
    }

    def world(arrival: float, collision: float, human: float, speed: float) -> dict:
        shares = {"arrival": arrival, "collision": collision, "human failure": human}
        shares["step limit"] = round(1 - arrival - collision - human, 6)
        return {
            "outcome_share": shares,
            "mean_speed_mps": speed,
            "survivor_moved_share": 0.3 if human else 0.0,
            "median_drift_if_moved_m": 21.0 if human else None,
        }

    failures = {
        "ahp_td3": {"worlds": {"e1": world(0.9, 0.08, 0.0, 6.3), "e2": world(0.6, 0.1, 0.25, 6.0)}},
        "td3": {"worlds": {"e1": world(0.95, 0.045, 0.0, 5.6), "e2": world(0.8, 0.05, 0.1, 5.4)}},
    }
    failures["ahp_td3"]["worlds"]["e3"] = world(0.8, 0.1, 0.05, 5.0)
    failures["td3"]["worlds"]["e3"] = world(0.4, 0.3, 0.1, 5.0)
    e1, e2, e3 = tables.table3_tests(cells, tables.aggregate(cells), failures)["claims"]
    assert e1["beats"]["td3"] is False
    assert e1["why"] == [
        "in the failure modes of the same episodes, AHP-TD3 flies at 6.3 m/s against TD3's 5.6 "
        "and loses more episodes to collisions (8.0 % against 4.5 %) and the step limit "
        "(2.0 % against 0.5 %)"
    ]
    assert "Why: in the failure modes of the same episodes, AHP-TD3 flies" in e1["text"]
    assert e2["falls_from_e1"]["ahp_td3"] is True
    behind, fall = e2["why"]
    assert "more episodes to human failures (25.0 % against 10.0 %)" in behind
    assert behind.index("human failures") < behind.index("collisions")  # the larger gap first
    assert fall == (
        "on E2 AHP-TD3 ends 25.0 % of its episodes in a human failure (E1 0.0 %) and arrives "
        "in 60.0 % against 90.0 %; the survivor moved in 30.0 % of them, a median 21.0 m when "
        "they did"
    )
    assert e3["beats"]["td3"] is True and "why" not in e3  # the ordering holds: nothing to say
    # without the traces the sentences stand alone
    bare = tables.table3_tests(cells, tables.aggregate(cells))["claims"]
    assert all("why" not in c and "Why" not in c["text"] for c in bare)


def test_failure_modes_pool_each_algorithms_traces_over_its_seeds(tmp_path: Path, capsys) -> None:
    def trace(outcomes: list[str], speed: float) -> dict:
        rows = [
            {
                "outcome": o,
                "steps": 10,
                **{f"steps_l{k}": (10 if k == 4 else 0) for k in range(1, 5)},
                "closest_m": 1.0 if o == "arrival" else 30.0,
                "distance_at_step_limit_m": 25.0 if o == "step limit" else None,
                "mean_speed_mps": speed,
                "sign_flips_per_100_steps": 50.0,
                "survivor_drift_m": 0.0,
            }
            for o in outcomes
        ]
        return {"worlds": {"e1": {"episodes": rows}}}

    store.write_json(tmp_path / "failure_modes_td3_s0.json", trace(["arrival", "collision"], 4.0))
    store.write_json(tmp_path / "failure_modes_td3_s1.json", trace(["step limit", "arrival"], 6.0))
    store.write_json(tmp_path / "failure_modes_ddpg_s0.json", {"missions": {}})
    cells = {k: {} for k in (("td3", 0), ("td3", 1), ("td3", 2), ("ddpg", 0))}
    table = reproduction.failures.failure_modes(cells, tmp_path)
    assert "failure_modes_ddpg_s0.json" in capsys.readouterr().err
    assert table["ddpg"] == {"seeds": [], "lacking": ["ddpg_s0"], "worlds": {}}
    td3 = table["td3"]
    assert (td3["seeds"], td3["lacking"], list(td3["worlds"])) == ([0, 1], ["td3_s2"], ["e1"])
    e1 = td3["worlds"]["e1"]
    assert e1["episodes"] == 4 and e1["outcome_share"]["arrival"] == 0.5
    assert e1["mean_speed_mps"] == 5.0 and e1["median_distance_at_step_limit_m"] == 25.0
    assert e1["never_within_20_m_share"] == 0.5 and e1["step_share_per_category"]["l4"] == 1.0
    md = "\n".join(reproduction.failures.failure_markdown(table))
    assert "| TD3 (`td3`) | 0, 1 | 50.0 | 25.0 | 0.0 | 25.0 | 0.0 | 5.0 |" in md
    assert "### E1" in md and "### E2" not in md  # no traces of E2: no empty table
    assert "without failure-modes traces: ddpg_s0, td3_s2." in md


def test_best_cell_is_the_ahp_td3_seed_with_the_highest_mean_success() -> None:
    cells = _grid({"ahp_td3": [0.6, 0.8, 0.8], "td3": [0.9]})
    best = tables.best_cell(cells)
    assert (best["cell"], best["seed"]) == ("ahp_td3_s1", 1)  # the lower seed of a tie
    assert best["mean_success"] == {"ahp_td3_s0": 0.6, "ahp_td3_s1": 0.8, "ahp_td3_s2": 0.8}
    assert tables.best_cell(cells, "td3")["cell"] == "td3_s0"
    assert tables.best_cell(cells, "ddpg") is None


def test_profiles_fly_the_best_ahp_td3_and_pair_each_profile_with_survey(
    tmp_path: Path, capsys
) -> None:
    shipped = store.ROOT / "results" / "reproduce" / "cells"
    cells = tmp_path / "cells"
    cells.mkdir()
    record = json.loads((shipped / "ahp_td3_s0.json").read_text())
    record["run_dir"] = str(tmp_path / "gone")  # no run folder: the copy beside the record
    (cells / "ahp_td3_s0.json").write_text(json.dumps(record))
    (cells / "policy_ahp_td3_s0.pt").write_bytes((shipped / "policy_ahp_td3_s0.pt").read_bytes())
    worse = {**record, "seed": 1, "results": {m: {"success_rate": 0.1} for m in store.MISSIONS}}
    (cells / "ahp_td3_s1.json").write_text(json.dumps(worse))
    out = tmp_path / "out"
    args = ["profiles", "--cells", str(cells), "--runs", str(tmp_path / "runs"), "--out", str(out)]
    args += ["--episodes", "2", "--profiles", "survey,paper", "--no-progress"]
    assert cli.main(args) == 0
    data = json.loads((out / "drone_profiles.json").read_text())
    assert data["meta"]["chosen"]["cell"] == "ahp_td3_s0"
    assert data["meta"]["policy"] == "cells/policy_ahp_td3_s0.pt"  # no machine's path
    pair = data["paired_with_survey"]["paper"]["e2"]
    assert pair["pairs"] == 2 and "survey" not in data["paired_with_survey"]
    paper, survey = (data["episodes"][p]["e2"] for p in ("paper", "survey"))
    assert paper["seed"] == survey["seed"] == [1_000_000, 1_000_001]  # the same worlds
    only_paper = [a and not b for a, b in zip(paper["success"], survey["success"], strict=True)]
    assert pair["only_first_succeeded"] == sum(only_paper)
    assert data["results"]["paper"]["e2"]["human_failure_rate"] == 0.0  # nobody runs at 15 m/s
    md = (out / "drone_profiles.md").read_text()
    assert "chosen as the AHP-TD3 cell" in md and "E2 vs survey" in md
    # the better seed without a policy file: the error names it and the way out
    better = {**record, "seed": 1, "results": {m: {"success_rate": 0.99} for m in store.MISSIONS}}
    (cells / "ahp_td3_s1.json").write_text(json.dumps(better))
    capsys.readouterr()
    assert cli.main([*args, "--force"]) == 2
    err = capsys.readouterr().err
    assert "ahp_td3_s1 has no policy.pt" in err and "--policy PATH" in err
