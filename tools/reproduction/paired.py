"""Table III's statistics from the cells' evaluation episodes: intervals over seeds and
episodes, tests paired by episode seed, and the ablation's 2 x 2.

Training seeds are the unit of replication and episodes the noise within one: an
interval resamples both (``stats.hierarchical_bootstrap``). Every cell flies the same
fixed world seeds, and E1 and E2 draw the same cylinders, start and survivor from a
seed, so two cells (or one cell's E1 and E2) can be compared episode by episode: pairs
are the episodes of the same world seed under the same training-seed index, and only
pairs present on both sides count. Cells written before the records kept their episodes
(no ``eval_episodes``) fall back to the Student t interval over seeds and take no part
in the paired tests; every table names them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from agents.learn.failure_analysis import mcnemar_exact

from .stats import (
    BOOTSTRAP_DRAWS,
    BOOTSTRAP_SEED,
    fmt_interval,
    hierarchical_bootstrap,
    mean_ci,
    percentile_interval,
    two_stage_mean,
)
from .store import MISSIONS, NAMES, cell_name, counted, md_table, num

Cells = dict[tuple[str, int], dict[str, Any]]
COLUMNS = (("success_rate", "success"), ("collision_rate", "collision"), ("mean_reward", "reward"))
"""Table III's metrics and the episode column each is the mean of."""
SUCCESS = 0  # the success column's place in COLUMNS
ABLATION_GRID = (("without AHP", ("td3", "td3_ser")), ("with AHP", ("td3_ahp", "ahp_td3")))
"""The ablation's 2 x 2: rows without and with the AHP reward, columns without and with
similarity-based experience replay (SER)."""
EFFECTS = (
    ("AHP", "without SER", "td3_ahp", "td3"),
    ("AHP", "with SER", "ahp_td3", "td3_ser"),
    ("SER", "without AHP", "td3_ser", "td3"),
    ("SER", "with AHP", "ahp_td3", "td3_ahp"),
)
"""Each factor's effect with the other held: factor, what is held, with it, without it."""
BOTH_EPISODES = "seeds and episodes"
EPISODES_ONLY = "1 seed: episodes only"
SEEDS_ONLY = "seeds only (Student t)"


def cell_episodes(cell: dict[str, Any], mission: str, name: str) -> tuple[np.ndarray, ...] | None:
    """A cell's evaluation episodes on one world: their world seeds and one row of the
    COLUMNS' values each, or None when the record has none (written before it kept them).

    ValueError, naming the cell and the field, for columns that are missing, of unequal
    length, not numbers, or seeds that repeat.
    """
    table = (cell.get("eval_episodes") or {}).get(mission)
    if not table or not table.get("seed"):
        return None
    where = f"{name}: eval_episodes.{mission}"
    seeds = table["seed"]
    values = []
    for _, key in COLUMNS:
        column = table.get(key)
        if column is None:
            raise ValueError(f"{where} has no column {key!r}")
        if len(column) != len(seeds):
            raise ValueError(f"{where}.{key} has {len(column)} entries for {len(seeds)} seeds")
        try:
            values.append([float(v) for v in column])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}.{key} holds a value that is not a number") from exc
    seed_array = np.asarray(seeds, dtype=np.int64)
    if len(np.unique(seed_array)) != len(seed_array):
        raise ValueError(f"{where}.seed repeats a world seed")
    return seed_array, np.array(values).T


def _episodes_of(cells: Cells, algo: str, mission: str) -> dict[int, tuple[np.ndarray, ...] | None]:
    return {
        s: cell_episodes(c, mission, cell_name(a, s))
        for (a, s), c in sorted(cells.items())
        if a == algo
    }


def intervals(cells: Cells, algo: str, mission: str) -> dict[str, dict[str, Any]]:
    """Per Table III metric of ``algo`` on one world: the mean over seeds and its 95 %
    interval, by the two-stage bootstrap when every cell has its episodes, else Student t
    over the seeds' summary values. Empty when the algorithm has no cells."""
    episodes = _episodes_of(cells, algo, mission)
    if not episodes:
        return {}
    lacking = [s for s, e in episodes.items() if e is None]
    common = {"seeds": len(episodes), "lacking": [cell_name(algo, s) for s in lacking]}
    if not lacking:
        groups = [e[1] for e in episodes.values()]
        point = two_stage_mean(groups)
        low, high = percentile_interval(hierarchical_bootstrap(groups))
        method = BOTH_EPISODES if len(groups) > 1 else EPISODES_ONLY
        n_episodes = sum(len(g) for g in groups)
        return {
            metric: {
                "mean": float(point[k]),
                "low": float(low[k]),
                "high": float(high[k]),
                "method": method,
                "episodes": n_episodes,
                **common,
            }
            for k, (metric, _) in enumerate(COLUMNS)
        }
    out = {}
    for metric, _ in COLUMNS:
        values = [
            num(c["results"].get(mission, {}).get(metric))
            for (a, _), c in sorted(cells.items())
            if a == algo
        ]
        mean, half, _ = mean_ci(values)
        low, high = (mean - half, mean + half) if math.isfinite(half) else (math.nan, math.nan)
        out[metric] = {"mean": mean, "low": low, "high": high, "method": SEEDS_ONLY, **common}
        out[metric]["episodes"] = None
    return out


def paired_difference(
    cells: Cells, first: tuple[str, str], second: tuple[str, str]
) -> dict[str, Any]:
    """Success of ``first`` minus ``second`` (each an algorithm and a world), episode by
    episode: the episodes of one world seed under one training seed form a pair.

    The difference is the mean over training seeds of each seed's mean paired difference,
    with a paired two-stage bootstrap interval (seeds drawn, then pairs within each, the
    same pairs for both sides); the exact McNemar p-value is over the discordant pairs
    pooled over seeds. Cells without episodes and seeds on one side only give no pairs.
    """
    (algo_a, mission_a), (algo_b, mission_b) = first, second
    eps_a = _episodes_of(cells, algo_a, mission_a)
    eps_b = _episodes_of(cells, algo_b, mission_b)
    out: dict[str, Any] = {
        "first": {"algo": algo_a, "mission": mission_a},
        "second": {"algo": algo_b, "mission": mission_b},
        "one_side_only": sorted(
            [cell_name(algo_a, s) for s in eps_a.keys() - eps_b.keys()]
            + [cell_name(algo_b, s) for s in eps_b.keys() - eps_a.keys()]
        ),
        "lacking": sorted(
            {cell_name(algo_a, s) for s, e in eps_a.items() if e is None}
            | {cell_name(algo_b, s) for s, e in eps_b.items() if e is None}
        ),
    }
    diffs, rates_a, rates_b, seeds = [], [], [], []
    only_a = only_b = 0
    for s in sorted(eps_a.keys() & eps_b.keys()):
        a, b = eps_a[s], eps_b[s]
        if a is None or b is None:
            continue
        _, ia, ib = np.intersect1d(a[0], b[0], assume_unique=True, return_indices=True)
        if not len(ia):
            continue
        ok_a, ok_b = a[1][ia, SUCCESS] > 0.5, b[1][ib, SUCCESS] > 0.5
        only_a += int(np.sum(ok_a & ~ok_b))
        only_b += int(np.sum(ok_b & ~ok_a))
        diffs.append(ok_a.astype(float) - ok_b)
        rates_a.append(ok_a.mean())
        rates_b.append(ok_b.mean())
        seeds.append(s)
    out |= {"seeds": seeds, "pairs": sum(len(d) for d in diffs)}
    out |= {"only_first_succeeded": only_a, "only_second_succeeded": only_b}
    if not diffs:
        return out | {"difference": None, "mcnemar_exact_p": None}
    low, high = percentile_interval(hierarchical_bootstrap(diffs))
    out["first"]["success"] = float(np.mean(rates_a))
    out["second"]["success"] = float(np.mean(rates_b))
    out["difference"] = {
        "mean": float(two_stage_mean(diffs)[0]),
        "low": float(low[0]),
        "high": float(high[0]),
    }
    out["mcnemar_exact_p"] = mcnemar_exact(only_a, only_b)
    return out


def paired_tests(
    cells: Cells, algo: str = "ahp_td3", rivals: Sequence[str] = ("td3", "ddpg")
) -> list[dict[str, Any]]:
    """Per world and rival: ``algo``'s success against the rival's, paired by episode."""
    return [
        {"mission": m, "rival": r, **paired_difference(cells, (algo, m), (r, m))}
        for m in MISSIONS
        for r in rivals
    ]


def e2_against_e1(cells: Cells, algos: Sequence[str]) -> list[dict[str, Any]]:
    """Per algorithm: its success on E2 against E1, paired by world seed within each cell
    (the same layouts; the survivor reacts in E2 only)."""
    return [{"algo": a, **paired_difference(cells, (a, "e2"), (a, "e1"))} for a in algos]


def ablation(
    cells: Cells, success: dict[tuple[str, str], dict[str, Any] | None] | None = None
) -> dict[str, Any]:
    """Per world: the 2 x 2 of TD3 with and without the AHP reward and SER (success with
    its interval, None for an algorithm without cells), and each factor's effect with the
    other held, paired by episode. ``success``: the success intervals by (algorithm,
    world) where already made (``intervals``), else they are made here."""
    made = success or {}
    out = {}
    for mission in MISSIONS:
        grid = {
            a: made[(a, mission)]
            if (a, mission) in made
            else intervals(cells, a, mission).get("success_rate")
            for _, row in ABLATION_GRID
            for a in row
        }
        effects = [
            {"factor": factor, "held": held, "with": on, "without": off}
            | paired_difference(cells, (on, mission), (off, mission))
            for factor, held, on, off in EFFECTS
        ]
        out[mission] = {"success": grid, "effects": effects}
    return out


def bootstrap_meta() -> dict[str, Any]:
    """How the intervals were made, for table3.json."""
    return {
        "method": "two-stage percentile bootstrap: training seeds with replacement, then "
        "episodes with replacement within each drawn seed",
        "draws": BOOTSTRAP_DRAWS,
        "rng_seed": BOOTSTRAP_SEED,
        "confidence": 0.95,
        "fallback": "Student t over seeds for cells without evaluation episodes",
    }


def _name(algo: str) -> str:
    return NAMES.get(algo, algo)


def _p_text(p: float | None) -> str:
    return "–" if p is None else f"{p:.2g}"


def _difference_text(test: dict[str, Any]) -> str:
    d = test.get("difference")
    return "–" if d is None else fmt_interval(d["mean"], d["low"], d["high"], 100.0, signed=True)


def _rate_text(side: dict[str, Any]) -> str:
    return f"{100 * side['success']:.1f}" if "success" in side else "–"


def _excluded_text(test: dict[str, Any]) -> str:
    names = sorted(set(test["lacking"]) | set(test["one_side_only"]))
    return ", ".join(names) if names else "none"


def _test_cells(test: dict[str, Any], rates: bool = True) -> list[str]:
    """Both sides' success (when ``rates``), the difference, discordant pairs, p, pairs
    and the cells left out, as table cells."""
    return [_rate_text(test["first"]), _rate_text(test["second"])] * rates + [
        _difference_text(test),
        f"{test['only_first_succeeded']} / {test['only_second_succeeded']}",
        _p_text(test["mcnemar_exact_p"]),
        f"{test['pairs']} ({counted(len(test['seeds']), 'seed')})",
        _excluded_text(test),
    ]


def _table(head: Sequence[str], rows: list[list[str]]) -> list[str]:
    """A table whose first and last columns are text and the others numbers, then a blank line."""
    return [*md_table(head, ["---", *["---:"] * (len(head) - 2), "---"], rows), ""]


def _test_head(difference: str, first: str, second: str) -> list[str]:
    return [
        f"{difference}, points [95 % CI]",
        f"discordant (only {first} / only {second})",
        "McNemar p",
        "pairs",
        "not paired",
    ]


def paired_markdown(tests: list[dict[str, Any]]) -> list[str]:
    """The paired tests of one algorithm against its rivals, per world."""
    if not tests:
        return []
    algo = _name(tests[0]["first"]["algo"])
    head = ["World", "rival", f"{algo} success %", "rival success %"]
    head += _test_head(f"{algo} − rival", algo, "rival")
    rows = [[t["mission"].upper(), _name(t["rival"]), *_test_cells(t)] for t in tests]
    return [
        "## Paired tests",
        "",
        f"{algo} against each rival on the same episodes: episode k of training seed s of",
        "one against episode k of training seed s of the other (the same world). The",
        "difference is in success points, with a paired two-stage bootstrap interval (seeds,",
        "then pairs within each, drawn for both sides at once); McNemar's exact test is over",
        "the discordant pairs pooled over seeds. Only pairs present on both sides count;",
        "'not paired' names the cells without episodes or without a counterpart. Success",
        "here is over the paired episodes.",
        "",
        *_table(head, rows),
    ]


def e2_e1_markdown(tests: list[dict[str, Any]]) -> list[str]:
    """Each algorithm's success on E2 against E1, paired by world seed."""
    if not tests:
        return []
    head = ["Algorithm", "E2 success %", "E1 success %", *_test_head("E2 − E1", "E2", "E1")]
    rows = [[f"{_name(t['algo'])} (`{t['algo']}`)", *_test_cells(t)] for t in tests]
    return [
        "## E2 against E1",
        "",
        "E1 and E2 draw the same cylinders, start and survivor from a world seed; the",
        "survivor reacts (and can end the mission) in E2 only. Each cell's E2 episode is",
        "paired with its E1 episode of the same seed, and the seeds pooled as above.",
        "",
        *_table(head, rows),
    ]


def ablation_markdown(table: dict[str, Any]) -> list[str]:
    """The 2 x 2 (AHP reward x SER) success per world, and each factor's paired effect."""
    lines = [
        "## Ablation",
        "",
        "TD3 with the AHP reward (AHP) and similarity-based experience replay (SER), each on",
        "or off: success % [95 % CI] per world, then each factor's effect with the other",
        "held, paired by episode as above (– where a cell is missing).",
        "",
    ]
    rows = [
        [mission.upper() if k == 0 else "", label]
        + [f"{_interval_or_dash(per['success'][a])} (`{a}`)" for a in algos]
        for mission, per in table.items()
        for k, (label, algos) in enumerate(ABLATION_GRID)
    ]
    lines += _table(["World", "", "without SER", "with SER"], rows)
    head = ["World", "effect", "held", *_test_head("with − without", "with", "without")]
    rows = [
        [mission.upper(), f"{e['factor']}: `{e['with']}` − `{e['without']}`", e["held"]]
        + _test_cells(e, rates=False)
        for mission, per in table.items()
        for e in per["effects"]
    ]
    return lines + _table(head, rows)


def _interval_or_dash(v: dict[str, Any] | None) -> str:
    if v is None:
        return "–"
    return fmt_interval(v["mean"], v["low"], v["high"], 100.0)
