"""The paper's claim against ours, one sentence per world, written from the report's tests.

The paper's claim is an ordering (AHP-TD3 above TD3 above DDPG on every world) and a
human factor (E2 below E1, least for AHP-TD3). Each sentence says what the paper printed,
what the cells give with their 95 % intervals, whether the intervals are apart, the paired
test, and, from E2 on, how far each algorithm falls from E1 on the same worlds. Where the
ordering fails, or AHP-TD3 falls from E1, the failure modes of the same evaluation
episodes say how the episodes were lost (`failures.py`).
"""

from __future__ import annotations

import math
from typing import Any

from .stats import fmt_interval
from .store import NAMES, counted


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _points(x: float, signed: bool = False) -> str:
    """A rate difference in points to one decimal, never "-0.0"."""
    return fmt_interval(x, math.nan, math.nan, 100, signed)


def _interval(v: dict[str, Any]) -> str:
    """``mean % [low, high] (n seeds)``; without an interval (a cell written without its
    episodes, one seed) the mean alone."""
    seeds = counted(v["n"], "seed")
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


LOSSES = {
    "collision": "collisions",
    "human failure": "human failures",
    "step limit": "the step limit",
    "out of area": "leaving the area",
}
MIN_GAP = 0.01  # an outcome share gap under one point is not named


def _world(failures: dict[str, Any] | None, algo: str, mission: str) -> dict[str, Any] | None:
    return ((failures or {}).get(algo) or {}).get("worlds", {}).get(mission)


def _why_behind(algo: str, rival: str, mission: str, failures: dict[str, Any] | None) -> str | None:
    """How ``algo`` lost the episodes ``rival`` did not: each loss whose share differs by a
    point or more, the larger gap first, and the mean speeds; None without both traces."""
    mine, theirs = _world(failures, algo, mission), _world(failures, rival, mission)
    if mine is None or theirs is None:
        return None
    a, b = mine["outcome_share"], theirs["outcome_share"]
    gaps = sorted(
        ((a.get(o, 0.0) - b.get(o, 0.0), o) for o in LOSSES),
        key=lambda g: -abs(g[0]),
    )

    def said(o: str) -> str:
        return f"{LOSSES[o]} ({_pct(a.get(o, 0.0))} against {_pct(b.get(o, 0.0))})"

    more = [said(o) for g, o in gaps if g >= MIN_GAP]
    fewer = [said(o) for g, o in gaps if g <= -MIN_GAP]
    name, other = NAMES.get(algo, algo), NAMES.get(rival, rival)
    lacking = [c for a in (algo, rival) for c in (failures or {}).get(a, {}).get("lacking", [])]
    text = (
        "in the failure modes of the same episodes"
        + (f" (without the traces of {', '.join(lacking)})" if lacking else "")
        + f", {name} flies at {mine['mean_speed_mps']:.1f} m/s against {other}'s "
        f"{theirs['mean_speed_mps']:.1f}"
    )
    if not more and not fewer:
        return text + " and loses its episodes to the same causes, none a point apart"
    parts = []
    if more:
        parts.append("more episodes to " + " and ".join(more))
    if fewer:
        parts.append("fewer to " + " and ".join(fewer))
    return text + " and loses " + " but ".join(parts)


def _why_apart(
    algo: str, rival: str, mine: dict[str, Any], theirs: dict[str, Any], paired: dict | None
) -> str:
    """Why ``algo``'s lead on the mean is not a separation, from the seeds' own rates. When
    the paired test on the same worlds has it ahead (its interval wholly above zero), the
    lead holds for these policies, and what keeps the intervals over seeds together is how
    far the seeds spread; otherwise the lead is the mean's alone."""
    name, other = NAMES.get(algo, algo), NAMES.get(rival, rival)
    per, theirs_per = mine.get("per_seed") or {}, theirs.get("per_seed") or {}

    def seeds(v: dict[int, float]) -> str:
        named = ("seed " if len(v) == 1 else "seeds ") + ", ".join(map(str, sorted(v)))
        return " / ".join(_pct(x) for _, x in sorted(v.items())) + f" on {named}"

    if not (paired and paired["low"] > 0):
        mean_only = f"{name} leads on the mean only, its seeds at {seeds(per)}"
        return f"{mean_only} and {other}'s at {seeds(theirs_per)}"
    both = [s for s in paired.get("seeds") or [] if s in per and s in theirs_per]
    ahead = sum(per[s] > theirs_per[s] for s in both)
    each = ", ".join(f"seed {s} {_pct(per[s])} against {_pct(theirs_per[s])}" for s in both)

    def spread(v: dict[int, float]) -> str:
        return f"{_pct(min(v.values()))} to {_pct(max(v.values()))}"

    return (
        f"{name} is ahead on the same worlds (the paired interval is above zero) and on "
        f"{ahead} of {len(both)} seeds ({each}), but the seeds spread ({name} from "
        f"{spread(per)}, {other} from {spread(theirs_per)}), so the intervals over seeds "
        "overlap"
    )


def _why_fall(algo: str, failures: dict[str, Any] | None) -> str | None:
    """What the survivor did to ``algo``'s E2 episodes against E1: the human failures and
    how often and how far the survivor moved; None without both traces."""
    e1, e2 = _world(failures, algo, "e1"), _world(failures, algo, "e2")
    if e1 is None or e2 is None:
        return None
    drift = e2["median_drift_if_moved_m"]
    moved = f"the survivor moved in {_pct(e2['survivor_moved_share'])} of them" + (
        f", a median {drift:.1f} m when they did" if drift is not None else ""
    )
    one, two = e1["outcome_share"], e2["outcome_share"]
    return (
        f"on E2 {NAMES.get(algo, algo)} ends {_pct(two.get('human failure', 0.0))} of its "
        "episodes in "
        f"a human failure (E1 {_pct(one.get('human failure', 0.0))}) and arrives in "
        f"{_pct(two.get('arrival', 0.0))} against {_pct(one.get('arrival', 0.0))}; {moved}"
    )


def claims(
    targets: list[dict[str, Any]],
    e2_vs_e1: list[dict[str, Any]],
    paper: dict[str, dict[str, dict[str, float]]],
    failures: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Per world, the sentence and what it decided: for each rival, whether AHP-TD3 beats it
    with separated intervals (None without cells), and on E2 each algorithm's fall from E1
    (its paired interval wholly below zero); with the failure-modes summaries, why the
    ordering failed (``why``)."""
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
        why = []
        for r, b in beats.items():
            if b is not False:
                continue
            if row["rivals"][r]["ahead"]:
                rival = row["rivals"][r]
                why.append(_why_apart(algo, r, mine, rival["success"], rival.get("paired")))
            if w := _why_behind(algo, r, mission, failures):
                why.append(w)
        if mission == "e2" and e2_vs_e1:
            falls = {
                t["algo"]: None if t["difference"] is None else t["difference"]["high"] < 0
                for t in e2_vs_e1
            }
            text += ". E2 against E1 on the same worlds: " + "; ".join(
                _drop(t, paper) for t in e2_vs_e1
            )
            entry["falls_from_e1"] = falls
            if falls.get(algo) and (w := _why_fall(algo, failures)):
                why.append(w)
        if why:
            text += ". Why: " + "; ".join(why)
            entry["why"] = why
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
        "excludes zero (the paper's fall beside it, from its Table III). McNemar's p pools",
        "the discordant pairs over the seeds: it tests these trained policies on these",
        "worlds, where the interval's seed stage also asks whether another seed would agree.",
        "'Why' reads the seeds' own rates and the failure modes below (each algorithm's",
        "evaluation episodes pooled over its seeds).",
        "",
    ]
    for row in rows:
        lines += [f"- {row['text']}", ""]
    return lines
