"""Learning speed (Fig. 7's "faster and steadier") from the runs' episode logs."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from .stats import fmt, mean_ci, moving_average
from .store import NAMES, RunFiles, algo_order, md_table

# Training success ratios whose first crossing the learning-speed table reports.
SPEED_THRESHOLDS = (0.5, 0.8)


def read_episodes(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns, success flags and the training step at each episode's end (``episodes.csv``)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return (
        np.array([float(r["return"]) for r in rows]),
        np.array([float(r["success"]) for r in rows]),
        np.array([int(r["step"]) for r in rows]),
    )


def run_speed(ok: np.ndarray, steps: np.ndarray, window: int) -> dict[str, Any]:
    """One run's learning speed from its episode success flags.

    The success ratio is the trailing ``window``-episode mean, counted only once a full
    window exists. ``steps_to`` is the training step at which it first reaches each of
    ``SPEED_THRESHOLDS`` (None if never); ``largest_fall`` is its deepest drop below an
    earlier peak after first reaching the lowest threshold (how steady learning is).
    """
    ratio = moving_average(ok, window)[window - 1 :]
    at = steps[window - 1 :]
    out: dict[str, Any] = {"episodes": len(ok), "steps_to": {}, "largest_fall": None}
    out["final_success"] = float(ok[-window:].mean()) if len(ok) else None
    for th in SPEED_THRESHOLDS:
        hit = np.flatnonzero(ratio >= th)
        out["steps_to"][f"{th:g}"] = int(at[hit[0]]) if len(hit) else None
    first = np.flatnonzero(ratio >= SPEED_THRESHOLDS[0])
    if len(first):
        tail = ratio[first[0] :]
        out["largest_fall"] = float(np.max(np.maximum.accumulate(tail) - tail))
    return out


def learning_speed(
    cells: dict[tuple[str, int], dict[str, Any]], files: RunFiles, window: int
) -> dict[str, Any]:
    """Fig. 7's "faster and steadier" as numbers: ``run_speed`` per run, mean and CI per algo."""
    per: dict[str, dict[int, dict[str, Any]]] = {}
    for (algo, seed), cell in sorted(cells.items()):
        path = files.path(cell, "episodes.csv")
        if path.exists():
            _, ok, steps = read_episodes(path)
            if len(ok) >= window:
                per.setdefault(algo, {})[seed] = run_speed(ok, steps, window)
    out: dict[str, Any] = {"window": window, "algos": {}}
    for algo in algo_order(per):
        runs_ = per[algo]
        agg: dict[str, Any] = {"runs": {str(s): r for s, r in runs_.items()}}
        for th in (f"{t:g}" for t in SPEED_THRESHOLDS):
            values = [r["steps_to"][th] for r in runs_.values()]
            mean, half, n = mean_ci(values)
            agg[f"steps_to_{th}"] = {"mean": mean, "half_width": half, "reached": n}
        for key in ("final_success", "largest_fall"):
            mean, half, n = mean_ci(r[key] for r in runs_.values())
            agg[key] = {"mean": mean, "half_width": half, "n": n}
        out["algos"][algo] = agg
    return out


def learning_speed_markdown(speed: dict[str, Any]) -> list[str]:
    """The learning-speed table; steps in thousands, rates in %."""
    if not speed["algos"]:
        return []
    w = speed["window"]
    ths = [f"{t:g}" for t in SPEED_THRESHOLDS]
    head = ["Algorithm", "runs"]
    head += [f"k steps to {100 * float(t):.0f} % success" for t in ths]
    head += [f"final success % (last {w})", "largest fall after 50 % (points)"]
    lines = [
        "## Learning speed (Fig. 7)",
        "",
        f"Success ratio over the last {w} training episodes (full windows only). Steps to a",
        "ratio: mean ± 95 % half-width over the runs that reached it, with how many did.",
        "",
    ]
    rows = []
    for algo, a in speed["algos"].items():
        n = len(a["runs"])
        row = [f"{NAMES.get(algo, algo)} (`{algo}`)", str(n)]
        for t in ths:
            v = a[f"steps_to_{t}"]
            row.append(f"{fmt(v['mean'], v['half_width'], 1e-3)} ({v['reached']} of {n})")
        for key, scale in (("final_success", 100.0), ("largest_fall", 100.0)):
            v = a[key]
            row.append(fmt(v["mean"], v["half_width"], scale))
        rows.append(row)
    return [*lines, *md_table(head, ["---", *["---:"] * (len(head) - 1)], rows), ""]
