"""Why the cells fail: the failure-modes traces beside each cell, pooled per algorithm.

``trace_worlds`` flies a policy's evaluation episodes and traces each one;
``tools/failure_modes.py`` and ``reproduce.py collect`` write its record as
``failure_modes_ALGO_sSEED.json`` next to a cell's record. The report pools each
algorithm's traces over its seeds and summarises them per world with the same function,
so the tables say how the episodes that Table III counts as lost were lost.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from agents.learn.failure_analysis import paired_success, summarise_world, trace_episodes
from agents.learn.policy_io import card_periods, load_policy

from .store import MISSIONS, NAMES, algo_order, cell_name, md_table, portable_path, read_json

OUTCOMES = ("arrival", "collision", "human failure", "step limit", "out of area")


def trace_worlds(policy: str, missions: list[str], episodes: int) -> dict[str, Any]:
    """Traces and summaries of ``policy`` on ``missions``; E2 against E1 when both are flown."""
    agent, card = load_policy(policy)
    out: dict = {"policy": portable_path(policy), "card": card, "episodes": episodes, "worlds": {}}
    rows = {}
    for mission in missions:
        t0 = time.perf_counter()
        rows[mission] = trace_episodes(
            agent, mission, episodes, periods_per_step=card_periods(card)
        )
        out["worlds"][mission] = {
            "summary": summarise_world(rows[mission]),
            "wall_s": round(time.perf_counter() - t0, 1),
            "episodes": rows[mission],
        }
    if "e1" in rows and "e2" in rows:
        out["e2_vs_e1"] = paired_success(rows["e1"], rows["e2"])
    return out


def failure_modes(
    cells: dict[tuple[str, int], dict[str, Any]], cells_dir: Path
) -> dict[str, dict[str, Any]]:
    """Per algorithm: the seeds whose traces were found, those without, and per world the
    summary of all their episodes together (``summarise_world``)."""
    out: dict[str, dict[str, Any]] = {}
    for algo in algo_order({a for a, _ in cells}):
        seeds = sorted(s for a, s in cells if a == algo)
        found: dict[int, dict[str, Any]] = {}
        for seed in seeds:
            path = cells_dir / f"failure_modes_{cell_name(algo, seed)}.json"
            if not path.exists():
                continue
            trace = read_json(path)
            if trace is None or "worlds" not in trace:
                print(f"report: {path.name} is not a failure-modes file; left out", file=sys.stderr)
                continue
            found[seed] = trace
        entry: dict[str, Any] = {
            "seeds": sorted(found),
            "lacking": [cell_name(algo, s) for s in seeds if s not in found],
            "worlds": {},
        }
        for mission in MISSIONS:
            rows = [
                row
                for seed in sorted(found)
                for row in found[seed]["worlds"].get(mission, {}).get("episodes", [])
            ]
            if rows:
                entry["worlds"][mission] = summarise_world(rows)
        out[algo] = entry
    return out


def _share(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f}"


def _metres(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f}"


def failure_markdown(table: dict[str, dict[str, Any]]) -> list[str]:
    """Per world, each algorithm's outcome shares and the measures that say how it failed."""
    if not any(entry["worlds"] for entry in table.values()):
        return []
    head = ["Algorithm", "seeds", *(f"{o} %" for o in OUTCOMES)]
    head += [
        "mean speed m/s",
        "median closest m",
        "never within 20 m %",
        "median distance at step limit m",
        "l4 steps %",
        "survivor moved %",
        "median drift if moved m",
    ]
    lines = [
        "## Failure modes",
        "",
        "How the episodes ended and how they were flown, each algorithm's evaluation",
        "episodes pooled over its seeds (`tools/failure_modes.py` beside each cell;",
        "`failure_modes_*.json` in the cells folder). l4 is the AHP category near an",
        "obstacle and far from the survivor; the survivor moves in E2 and E3 only.",
        "",
    ]
    for mission in MISSIONS:
        if not any(mission in entry["worlds"] for entry in table.values()):
            continue
        rows = []
        for algo, entry in table.items():
            s = entry["worlds"].get(mission)
            if s is None:
                continue
            shares = s["outcome_share"]
            row = [f"{NAMES.get(algo, algo)} (`{algo}`)", ", ".join(map(str, entry["seeds"]))]
            row += [_share(shares.get(o, 0.0)) for o in OUTCOMES]
            row += [
                f"{s['mean_speed_mps']:.1f}",
                _metres(s["median_closest_m"]),
                _share(s["never_within_20_m_share"]),
                _metres(s["median_distance_at_step_limit_m"]),
                _share(s["step_share_per_category"]["l4"]),
                _share(s["survivor_moved_share"]),
                _metres(s["median_drift_if_moved_m"]),
            ]
            rows.append(row)
        align = ["---", *["---:"] * (len(head) - 1)]
        lines += [f"### {mission.upper()}", "", *md_table(head, align, rows), ""]
    lacking = [c for entry in table.values() for c in entry["lacking"]]
    if lacking:
        lines += ["Cells without failure-modes traces: " + ", ".join(lacking) + ".", ""]
    return lines
