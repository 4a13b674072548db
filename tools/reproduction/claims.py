"""The paper's claim against ours, one sentence per world, written from the report's tests.

The paper's claim is an ordering (AHP-TD3 above TD3 above DDPG on every world) and a
human factor (E2 below E1, least for AHP-TD3). Each sentence says what the paper printed,
what the cells give with their 95 % intervals, whether the intervals are apart, the paired
test, and, from E2 on, how far each algorithm falls from E1 on the same worlds.
"""

from __future__ import annotations

import math
from typing import Any

from .store import NAMES


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _points(x: float, signed: bool = False) -> str:
    """A rate difference in points to one decimal, never "-0.0"."""
    return format(round(100 * x, 1) + 0.0, "+.1f" if signed else ".1f")


def _interval(v: dict[str, Any]) -> str:
    """``mean % [low, high] (n seeds)``; without an interval (a cell written without its
    episodes, one seed) the mean alone."""
    seeds = f"{v['n']} seed" + ("s" if v["n"] != 1 else "")
    bounds = (
        f" [{100 * v['low']:.1f}, {100 * v['high']:.1f}]"
        if math.isfinite(v["low"]) and math.isfinite(v["high"])
        else ""
    )
    return f"{_pct(v['mean'])}{bounds} ({seeds})"


def _against(rival: str, verdict: dict[str, Any]) -> str:
    name, theirs = NAMES.get(rival, rival), verdict["success"]
    if verdict["ahead"] is None:
        return f"no {name} cells to compare with"
    if verdict["ahead"] and verdict["separated"]:
        text = f"beats {name}'s {_interval(theirs)} with the intervals apart"
    elif verdict["success"]["mean"] == verdict["own_mean"]:
        text = f"is level with {name}'s {_interval(theirs)}"
    elif verdict["ahead"]:
        text = f"is ahead of {name}'s {_interval(theirs)} on the mean, the intervals overlapping"
    else:
        apart = " with the intervals apart" if theirs["low"] > verdict["own_high"] else ""
        text = f"is behind {name}'s {_interval(theirs)}{apart}"
    paired = verdict.get("paired")
    if paired:
        low, high = _points(paired["low"], True), _points(paired["high"], True)
        seeds = paired.get("seeds") or []
        over = f"seed {seeds[0]}" if len(seeds) == 1 else "seeds " + ", ".join(map(str, seeds))
        text += (
            f" (paired on the {paired['pairs']} worlds of {over}: "
            f"{_points(paired['mean'], True)} points [{low}, {high}], "
            f"McNemar p = {paired['mcnemar_exact_p']:.2g})"
        )
    return text


def _drop(test: dict[str, Any], paper: dict[str, dict[str, dict[str, float]]]) -> str:
    algo, d = test["algo"], test["difference"]
    name = NAMES.get(algo, algo)
    if d is None:
        return f"{name} unpaired"
    size = f"{_points(-d['mean'])} points [{_points(-d['high'])}, {_points(-d['low'])}]"
    if d["high"] < 0:
        text = f"{name} falls {size}"
    else:
        text = f"{name} does not fall measurably ({size})"
    text += f", p = {test['mcnemar_exact_p']:.2g}"
    printed = paper.get(algo, {}).get("success_rate", {})
    if "e1" in printed and "e2" in printed:
        text += f" (paper {100 * (printed['e1'] - printed['e2']):.1f})"
    return text


def claims(
    targets: list[dict[str, Any]],
    e2_vs_e1: list[dict[str, Any]],
    paper: dict[str, dict[str, dict[str, float]]],
) -> list[dict[str, Any]]:
    """Per world, the sentence and what it decided: for each rival, whether AHP-TD3 beats it
    with separated intervals (None without cells), and on E2 each algorithm's fall from E1
    (its paired interval wholly below zero)."""
    out = []
    for row in targets:
        mission, algo, mine = row["mission"], row["algo"], row["success"]
        world = mission.upper()
        printed = {
            a: paper[a]["success_rate"][mission]
            for a in (algo, *row["rivals"])
            if mission in paper.get(a, {}).get("success_rate", {})
        }
        said = ", ".join(f"{NAMES.get(a, a)} {_pct(v)}" for a, v in printed.items())
        if mine is None:
            text = f"{world}: the paper has {said}; no {NAMES.get(algo, algo)} cells here."
            out.append({"mission": mission, "beats": dict.fromkeys(row["rivals"]), "text": text})
            continue
        beats = {
            r: None if v["ahead"] is None else bool(v["ahead"] and v["separated"])
            for r, v in row["rivals"].items()
        }
        own = {"own_mean": mine["mean"], "own_high": mine["high"]}
        parts = [_against(r, {**v, **own}) for r, v in row["rivals"].items()]
        held = [NAMES.get(r, r) for r, b in beats.items() if b]
        failed = [NAMES.get(r, r) for r, b in beats.items() if b is False]
        verdict = (
            "the paper's ordering holds against every rival"
            if not failed and held
            else "the paper's ordering holds against "
            + (" and ".join(held) if held else "no rival")
            + (f", not against {' and '.join(failed)}" if failed else "")
        )
        text = (
            f"{world}: the paper has {said}; here {NAMES.get(algo, algo)} has "
            f"{_interval(mine)}, {'; it '.join(parts)}: {verdict}"
        )
        entry: dict[str, Any] = {"mission": mission, "beats": beats}
        if mission == "e2" and e2_vs_e1:
            falls = {
                t["algo"]: None if t["difference"] is None else t["difference"]["high"] < 0
                for t in e2_vs_e1
            }
            text += ". E2 against E1 on the same worlds: " + "; ".join(
                _drop(t, paper) for t in e2_vs_e1
            )
            entry["falls_from_e1"] = falls
        entry["text"] = text + "."
        out.append(entry)
    return out


def claims_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The sentences as a section of table3.md."""
    if not rows:
        return []
    lines = [
        "## The paper's claim against ours",
        "",
        "One sentence per world, written from the tables below: 'beats' needs AHP-TD3's",
        "95 % interval wholly above the rival's; the paired difference is AHP-TD3 minus the",
        "rival on the same worlds; a fall from E1 is measurable when its paired interval",
        "excludes zero (the paper's fall beside it, from its Table III).",
        "",
    ]
    for row in rows:
        lines += [f"- {row['text']}", ""]
    return lines
