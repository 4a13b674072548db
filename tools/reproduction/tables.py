"""Table III: cells aggregated over seeds and episodes, the targets, and the Markdown tables."""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from agents.learn.eval_seeds import EVAL_SEED_BASE
from agents.learn.evaluate import METRICS

from .claims import claims, claims_markdown
from .failures import failure_markdown
from .paired import (
    EPISODES_ONLY,
    SEEDS_ONLY,
    ablation,
    ablation_markdown,
    e2_against_e1,
    e2_e1_markdown,
    intervals,
    paired_markdown,
    paired_tests,
)
from .speed import learning_speed_markdown
from .stats import BOOTSTRAP_DRAWS, fmt, fmt_interval, mean_ci
from .store import MISSIONS, NAMES, algo_order, cell_name, md_table, now, num, read_json

TABLE_METRICS = (
    ("success_rate", "success %", 100.0),
    ("collision_rate", "collision %", 100.0),
    ("mean_reward", "reward", 1.0),
)
# The paper's Table III (../paper/tables.json "table3_results"): success and collision
# rates and the average reward, whose scale is the paper's reward and not comparable.
PAPER_TABLE3: dict[str, dict[str, dict[str, float]]] = {
    "ddpg": {
        "success_rate": {"e1": 0.793, "e2": 0.682, "e3": 0.546},
        "collision_rate": {"e1": 0.147, "e2": 0.226, "e3": 0.335},
        "mean_reward": {"e1": 2.96, "e2": 2.64, "e3": 2.01},
    },
    "td3": {
        "success_rate": {"e1": 0.884, "e2": 0.825, "e3": 0.769},
        "collision_rate": {"e1": 0.073, "e2": 0.115, "e3": 0.158},
        "mean_reward": {"e1": 3.56, "e2": 3.36, "e3": 2.82},
    },
    "ahp_td3": {
        "success_rate": {"e1": 0.927, "e2": 0.891, "e3": 0.853},
        "collision_rate": {"e1": 0.039, "e2": 0.063, "e3": 0.081},
        "mean_reward": {"e1": 3.98, "e2": 3.69, "e3": 3.42},
    },
}

WRITTEN_BY = "Written by `python tools/reproduce.py report` at"  # table3.md's time line


def load_cells(cells_dir: Path) -> dict[tuple[str, int], dict[str, Any]]:
    """Every readable cell JSON in ``cells_dir``, by (algorithm, seed).

    A cell's failure-modes traces (``failure_modes_*.json``, read by the report's failure
    section) are passed over; other JSON beside the cells is left out and named in one
    line; a file that is not JSON at all is named as unreadable."""
    cells = {}
    others: list[str] = []
    for path in sorted(cells_dir.glob("*.json")):
        if path.name.startswith("failure_modes_"):
            continue
        cell = read_json(path)
        if cell is None:
            print(f"report: ignoring unreadable {path} (not a JSON object)", file=sys.stderr)
        elif "algo" not in cell or "results" not in cell or "seed" not in cell:
            others.append(path.name)
        else:
            cells[(cell["algo"], int(cell["seed"]))] = cell
    if others:
        print(
            f"report: {len(others)} JSON file(s) in {cells_dir} are not cell records, left out: "
            + ", ".join(others),
            file=sys.stderr,
        )
    return cells


def aggregate(cells: dict[tuple[str, int], dict[str, Any]]) -> dict[str, Any]:
    """Per algorithm, mission and metric: mean, Student t half-width, n and the per-seed
    values; Table III's metrics also their ``interval`` (``paired.intervals``)."""
    out: dict[str, Any] = {}
    for algo in algo_order({a for a, _ in cells}):
        mine = sorted((s, c) for (a, s), c in cells.items() if a == algo)
        out[algo] = {"seeds": [s for s, _ in mine], "missions": {}}
        for mission in MISSIONS:
            per = {}
            for metric in METRICS:
                values = [num(c["results"].get(mission, {}).get(metric)) for _, c in mine]
                mean, half, n = mean_ci(values)
                per[metric] = {"mean": mean, "half_width": half, "n": n, "values": values}
            for metric, interval in intervals(cells, algo, mission).items():
                per[metric]["interval"] = interval
            out[algo]["missions"][mission] = per
        out[algo]["steps"] = sorted({c["steps"] for _, c in mine})
        out[algo]["episodes"] = sorted({c["episodes"] for _, c in mine})
    return out


def targets(
    agg: dict[str, Any],
    tests: list[dict[str, Any]] | None = None,
    algo: str = "ahp_td3",
    rivals: Sequence[str] = ("td3", "ddpg"),
) -> list[dict[str, Any]]:
    """Per world, ``algo``'s success rate against each rival's and the paper's.

    ``ahead`` compares means; ``separated`` holds when ``algo``'s 95 % interval (the
    two-stage bootstrap, or Student t over seeds for cells without episodes) lies wholly
    above the rival's, and is None (undecided) while either has no interval; ``paired``
    is the paired test of ``tests`` (``paired.paired_tests``) for the world and rival.
    ``at_or_above_paper`` compares the mean with the paper's Table III value.
    """

    def interval(name: str, mission: str) -> dict[str, Any] | None:
        v = agg.get(name, {}).get("missions", {}).get(mission, {}).get("success_rate")
        if v is None or not math.isfinite(v["mean"]):
            return None
        i = v.get("interval", {})
        return {
            "mean": v["mean"],
            "low": i.get("low", math.nan),
            "high": i.get("high", math.nan),
            "n": v["n"],
            "method": i.get("method"),
            "per_seed": dict(zip(agg[name]["seeds"], v["values"], strict=True)),
        }

    paired = {(t["mission"], t["rival"]): t for t in tests or []}
    out = []
    for mission in MISSIONS:
        mine = interval(algo, mission)
        paper = PAPER_TABLE3.get(algo, {}).get("success_rate", {}).get(mission)
        row: dict[str, Any] = {"mission": mission, "algo": algo, "success": mine, "paper": paper}
        row["at_or_above_paper"] = None if mine is None or paper is None else mine["mean"] >= paper
        row["rivals"] = {}
        for rival in rivals:
            theirs = interval(rival, mission)
            verdict: dict[str, Any] = {"success": theirs, "ahead": None, "separated": None}
            if mine is not None and theirs is not None:
                verdict["ahead"] = mine["mean"] > theirs["mean"]
                if all(math.isfinite(x) for x in (mine["low"], theirs["high"])):
                    verdict["separated"] = mine["low"] > theirs["high"]
            test = paired.get((mission, rival))
            verdict["paired"] = (
                None
                if test is None or test["difference"] is None
                else {
                    **test["difference"],
                    "mcnemar_exact_p": test["mcnemar_exact_p"],
                    "pairs": test["pairs"],
                    "seeds": test["seeds"],
                }
            )
            row["rivals"][rival] = verdict
        out.append(row)
    return out


def _interval_text(v: dict[str, Any] | None) -> str:
    if v is None:
        return "–"
    text = fmt_interval(v["mean"], v["low"], v["high"], 100.0)
    note = "; 1 seed: episodes only" if v.get("method") == EPISODES_ONLY else ""
    return f"{text} (n = {v['n']}{note})"


def _verdict_text(verdict: dict[str, Any]) -> str:
    if verdict["ahead"] is None:
        return "–"
    word = "ahead" if verdict["ahead"] else "behind"
    if verdict["separated"] is None:
        text = f"{word}; intervals undecided (no interval)"
    else:
        text = f"{word}; intervals {'apart' if verdict['separated'] else 'overlap'}"
    paired = verdict.get("paired")
    if paired:
        diff = fmt_interval(paired["mean"], paired["low"], paired["high"], 100.0, signed=True)
        text += f"; paired {diff} points, p = {paired['mcnemar_exact_p']:.2g}"
    return text


def targets_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The targets as a table: who leads, whether the 95 % intervals separate, the paired p."""
    if not rows:
        return []
    algo = rows[0]["algo"]
    rivals = list(rows[0]["rivals"])
    head = ["World", f"{NAMES.get(algo, algo)} success % [95 % CI]"]
    head += [f"{NAMES.get(r, r)} success %" for r in rivals]
    head += [f"vs {NAMES.get(r, r)}" for r in rivals] + ["paper", "at or above paper"]
    lines = [
        "## Against the targets",
        "",
        f"{NAMES.get(algo, algo)}'s success rate should lead every rival's with 95 % intervals",
        "that do not overlap ('apart'), and reach the paper's. The intervals are the two-stage",
        "bootstrap of Table III (Student t over seeds where cells lack episodes); the paired",
        "difference and McNemar p are those of the paired tests below.",
        "",
    ]
    body = []
    for row in rows:
        cells = [row["mission"].upper(), _interval_text(row["success"])]
        cells += [_interval_text(row["rivals"][r]["success"]) for r in rivals]
        cells += [_verdict_text(row["rivals"][r]) for r in rivals]
        paper, above = row["paper"], row["at_or_above_paper"]
        cells.append("–" if paper is None else f"{100 * paper:.1f}")
        cells.append("–" if above is None else ("yes" if above else "no"))
        body.append(cells)
    return [*lines, *md_table(head, ["---"] * len(head), body), ""]


def _method_text(interval: dict[str, Any]) -> str:
    if interval["method"] != SEEDS_ONLY:
        return interval["method"]
    seeds = ", ".join(name.rsplit("_s", 1)[1] for name in interval["lacking"])
    return f"{SEEDS_ONLY}; no episode rows: seed {seeds}"


def table3_worlds_markdown(agg: dict[str, Any]) -> list[str]:
    """Table III per world: each algorithm's success, collision and reward as mean [95 %
    interval], the paper's number beside each, and how the interval was made; the paper's
    algorithms without cells too, with their numbers only."""
    head = ["Algorithm", "seeds"]
    for _, label, _ in TABLE_METRICS:
        head += [label, "paper"]
    head.append("interval")
    lines = []
    for mission in MISSIONS:
        rows = []
        for algo in algo_order(set(agg) | set(PAPER_TABLE3)):
            a = agg.get(algo, {"seeds": [], "missions": {mission: {}}})
            per = a["missions"][mission]
            row = [f"{NAMES.get(algo, algo)} (`{algo}`)", str(len(a["seeds"]))]
            for metric, _, scale in TABLE_METRICS:
                i = per.get(metric, {}).get("interval")
                text = "–" if i is None else fmt_interval(i["mean"], i["low"], i["high"], scale)
                row.append(text)
                paper = PAPER_TABLE3.get(algo, {}).get(metric, {}).get(mission)
                row.append("–" if paper is None else f"{scale * paper:.1f}")
            i = per.get("success_rate", {}).get("interval")
            row.append("no cells" if i is None else _method_text(i))
            rows.append(row)
        align = ["---", *["---:"] * (len(head) - 2), "---"]
        lines += [f"### {mission.upper()}", "", *md_table(head, align, rows), ""]
    return lines


def table3_tests(
    cells: dict[tuple[str, int], dict[str, Any]],
    agg: dict[str, Any],
    failures: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The paired tests, E2 against E1, the ablation, the targets that use them, and the
    paper's claim against ours in a sentence per world (with ``failures``, the pooled
    failure modes, saying why where it fails)."""
    paired = paired_tests(cells)
    goals = targets(agg, paired)
    e2_e1 = e2_against_e1(cells, list(agg))
    return {
        "targets": goals,
        "claims": claims(goals, e2_e1, PAPER_TABLE3, failures),
        "paired": paired,
        "e2_vs_e1": e2_e1,
        "ablation": ablation(
            cells,
            {
                (a, m): v["missions"][m]["success_rate"].get("interval")
                for a, v in agg.items()
                for m in MISSIONS
            },
        ),
    }


def table3_markdown(
    agg: dict[str, Any],
    cells: dict[tuple[str, int], dict[str, Any]],
    missing: list[str],
    figures: dict[str, str | None],
    speed: dict[str, Any] | None = None,
    tests: dict[str, Any] | None = None,
    failures: dict[str, Any] | None = None,
) -> str:
    """The Markdown report: Table III per world beside the paper's numbers, the targets,
    the paper's claim against ours, the paired tests, E2 against E1, the ablation, the
    failure modes, learning speed, the cells."""
    tests = tests if tests is not None else table3_tests(cells, agg)
    lines = [
        "# Table III reproduction",
        "",
        f"{WRITTEN_BY} {now()}.",
        "Each entry: mean over training seeds [95 % interval], the paper's value beside it.",
        "The interval is a two-stage percentile bootstrap: training seeds drawn with",
        "replacement, then each drawn seed's evaluation episodes with replacement (seeds are",
        f"the unit of replication, episodes the noise within one; {BOOTSTRAP_DRAWS:,} draws, a",
        "fixed random seed). With one seed it is over that seed's episodes only; for an",
        "algorithm with cells written without their episodes it is Student t over seeds",
        "(column 'interval'; not clipped to 0-100 %). Rates in %; reward is the mean",
        "evaluation return (equal objective weights for every algorithm), whose scale is not",
        f"the paper's. Evaluation worlds use fixed seeds from {EVAL_SEED_BASE:,}, the same",
        "for every cell.",
        "",
        *table3_worlds_markdown(agg),
    ]
    mixed = [a for a, v in agg.items() if len(v["steps"]) > 1 or len(v["episodes"]) > 1]
    lines += [
        "Training steps per cell (the budget): " + _set_text(c["steps"] for c in cells.values())
    ]
    trained = [
        f"{cell_name(a, s)} {c['card']['steps']:,} steps, {c['card']['episodes']} episodes"
        + (f" ({c['card']['stopped_by']})" if c["card"].get("stopped_by") else "")
        for (a, s), c in sorted(cells.items())
        if isinstance(c.get("card"), dict) and "steps" in c["card"] and "episodes" in c["card"]
    ]
    if trained:
        lines += ["Trained, and what stopped it: " + "; ".join(trained)]
    lines += ["Evaluation episodes per world: " + _set_text(c["episodes"] for c in cells.values())]
    if mixed:
        lines += ["", f"**Warning**: cells of {', '.join(mixed)} differ in steps or episodes."]
    lines += ["", *targets_markdown(tests["targets"])]
    lines += claims_markdown(tests["claims"])
    lines += paired_markdown(tests["paired"])
    lines += e2_e1_markdown(tests["e2_vs_e1"])
    lines += ablation_markdown(tests["ablation"])
    lines += failure_markdown(failures) if failures else []
    lines += learning_speed_markdown(speed) if speed else []
    lines += ["## Cells", ""]
    head = ["cell", "trained steps", "training episodes", "eval episodes a world", "episode rows"]
    head += [f"{m.upper()} {label}" for m in MISSIONS for _, label, _ in TABLE_METRICS]
    head += ["train s", "eval s", "commit"]
    rows = []
    for (algo, seed), c in sorted(
        cells.items(), key=lambda kv: (algo_order(agg).index(kv[0][0]), kv[0][1])
    ):
        card = c.get("card") if isinstance(c.get("card"), dict) else {}
        row = [cell_name(algo, seed), str(card.get("steps", "?")), str(card.get("episodes", "?"))]
        row.append(str(c["episodes"]))
        row.append("yes" if c.get("eval_episodes") else "no")
        for mission in MISSIONS:
            for metric, _, scale in TABLE_METRICS:
                row.append(fmt(num(c["results"].get(mission, {}).get(metric)), math.nan, scale))
        g = c.get("git", {})
        commit = (g.get("commit") or "?")[:10] + (" (dirty)" if g.get("dirty") else "")
        row += [str(c.get("train_wall_s")), str(c.get("eval_wall_s")), commit]
        rows.append(row)
    lines += md_table(head, ["---", *["---:"] * (len(head) - 2), "---"], rows)
    lines += ["", "## Missing cells", ""]
    lines += [f"- {m}" for m in missing] or ["none"]
    lines += ["", "## Figures", ""]
    for name, note in figures.items():
        lines.append(f"- `{name}`" + (f": {note}" if note else ""))
    return "\n".join(lines) + "\n"


def _set_text(values: Iterable[Any]) -> str:
    s = sorted(set(values))
    return ", ".join(f"{v:,}" for v in s) if s else "–"


def best_cell(
    cells: dict[tuple[str, int], dict[str, Any]], algo: str = "ahp_td3"
) -> dict[str, Any] | None:
    """The ``algo`` cell with the highest success rate averaged over E1, E2 and E3 on the
    evaluation worlds (the lower seed on a tie), with every candidate's mean; None when
    ``algo`` has no cell with all three worlds."""
    means = {
        seed: sum(c["results"][m]["success_rate"] for m in MISSIONS) / len(MISSIONS)
        for (a, seed), c in sorted(cells.items())
        if a == algo and all(m in c.get("results", {}) for m in MISSIONS)
    }
    if not means:
        return None
    seed = max(means, key=lambda s: (means[s], -s))
    return {
        "algo": algo,
        "seed": seed,
        "cell": cell_name(algo, seed),
        "rule": "highest success averaged over E1, E2 and E3 on the evaluation worlds",
        "mean_success": {cell_name(algo, s): round(v, 4) for s, v in means.items()},
    }


def profiles_markdown(
    results: dict[str, Any],
    meta: dict[str, Any],
    paired: dict[str, dict[str, dict[str, Any]]] | None = None,
) -> str:
    """One row per profile: success, human-failure and collision rate, discomfort events,
    and success paired with the ``survey`` profile on the same worlds."""
    paired = paired or {}
    missions = meta["missions"]
    cols = (
        ("success_rate", "success %", 100.0),
        ("human_failure_rate", "human failure %", 100.0),
        ("flee_rate", "fled %", 100.0),
        ("collision_rate", "collision %", 100.0),
        ("discomfort_events", "discomfort / episode", 1.0),
    )
    head = ["profile"]
    for m in missions:
        head += [f"{m.upper()} {label}" for _, label, _ in cols]
        if paired:
            head.append(f"{m.upper()} vs survey: only this / only survey, p")
    card = meta["card"]
    chosen = meta.get("chosen")
    why = (
        f" It is `{chosen['cell']}`, chosen as the AHP-TD3 cell of the {chosen['rule']} ("
        + ", ".join(f"{c} {100 * v:.1f} %" for c, v in chosen["mean_success"].items())
        + "). It was chosen on these worlds under `survey`, so its level is the best of the "
        "seeds' rather than an independent estimate; the profiles' differences are paired on "
        "one policy."
        if chosen
        else ""
    )
    lines = [
        "# Drone-design profiles",
        "",
        f"Policy `{meta['policy']}` ({card.get('algorithm', '?')} seed {card.get('seed', '?')}, "
        f"{card.get('steps', '?')} steps), {meta['episodes']} episodes per world on fixed seeds "
        f"from {meta['seed_base']:,}; written {meta['written']}.{why} `survey` is the missions' "
        "default (the mean of the designs); A, B, C, D1, D2 are estimates from the survey's "
        "prose (`missions/humans.toml`); `paper` is the paper's printed 15 m/s threshold. "
        "Fled: episodes in which the survivor ran at least once. Every profile flies the same "
        "worlds with the same policy, so each is paired with `survey` episode by episode "
        "(the discordant arrivals and McNemar's exact p).",
        "",
    ]
    rows = []
    for profile, per in results.items():
        row = [profile]
        for m in missions:
            for key, _, scale in cols:
                row.append(f"{scale * per[m][key]:.{2 if scale == 1.0 else 1}f}")
            if paired:
                t = paired.get(profile, {}).get(m)
                row.append(
                    "–"
                    if t is None
                    else f"{t['only_first_succeeded']} / {t['only_second_succeeded']}, "
                    f"p = {t['mcnemar_exact_p']:.2g}"
                )
        rows.append(row)
    lines += md_table(head, ["---", *["---:"] * (len(head) - 1)], rows)
    return "\n".join(lines) + "\n"
