"""A training run's success curve: its training episodes per step window and its E2 checks.

Reads each run folder's ``episodes.csv`` (one row per training episode) and
``eval.csv`` (the deterministic E2 evaluations made during training) and prints,
per run, the success and failure shares of the training episodes in windows of
``--window`` steps (a last window the run did not fill is left out), the periodic
E2 success, the wall time, and whether success still rose at the end (its last
three windows against the three before). With ``--plot`` it also draws both
curves for all runs in one PNG.

    python tools/training_curve.py runs/v4/td3_s0 runs/v4/ahp_td3_s0 --plot out/curve.png
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

from reproduction.plotting import save_figure
from sar_common.cli_help import HelpFormatter

FAILURES = ("collision", "human_failure", "out_of_area", "battery_empty")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def windows(episodes: list[dict[str, str]], window: int) -> list[dict[str, Any]]:
    """Outcome shares of the training episodes that ended in each window of steps."""
    out: list[dict[str, Any]] = []
    for row in episodes:
        k = (int(row["step"]) - 1) // window
        while len(out) <= k:
            out.append(
                {"until_step": (len(out) + 1) * window, "episodes": 0, "success": 0}
                | {f: 0 for f in FAILURES}
            )
        w = out[k]
        w["episodes"] += 1
        w["success"] += row["success"] == "1"
        for f in FAILURES:
            w[f] += row[f] == "1"
    for w in out:
        n = max(w["episodes"], 1)
        for key in ("success", *FAILURES):
            w[key] = round(w[key] / n, 3)
    return out


def curve(run: Path, window: int) -> dict[str, Any]:
    """Everything the curve of one run says, as plain data."""
    episodes = _rows(run / "episodes.csv")
    if not episodes:
        raise ValueError(f"{run / 'episodes.csv'}: no episodes")
    evals = _rows(run / "eval.csv") if (run / "eval.csv").exists() else []
    steps = int(episodes[-1]["step"])
    # a last window the run did not fill (it ends with its last episode) is left out
    wins = [w for w in windows(episodes, window) if w["until_step"] <= steps] or windows(
        episodes, window
    )
    k = max(min(3, len(wins) // 2), 1)
    before, last = wins[-2 * k : -k] or wins[:k], wins[-k:]
    mean = lambda ws: sum(w["success"] for w in ws) / len(ws)  # noqa: E731
    last100 = episodes[-100:]
    return {
        "run": str(run),
        "steps": steps,
        "episodes": len(episodes),
        "wall_s": round(float(episodes[-1]["wall_s"]), 1),
        "success_last_100": round(sum(r["success"] == "1" for r in last100) / len(last100), 3),
        "windows": wins,
        "e2_checks": [
            {
                "step": int(e["step"]),
                "success": float(e["success_rate"]),
                "episodes": int(e["episodes"]),
            }
            for e in evals
        ],
        "success_windows_before_last": round(mean(before), 3),
        "success_last_windows": round(mean(last), 3),
        "still_rising": mean(last) > mean(before),
    }


def plot(curves: list[dict[str, Any]], path: Path) -> None:
    """Training success per window and the E2 checks, one colour per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, c in enumerate(curves):
        colour = f"C{i}"
        xs = [w["until_step"] / 1000 for w in c["windows"]]
        ax.plot(
            xs,
            [100 * w["success"] for w in c["windows"]],
            color=colour,
            label=f"{Path(c['run']).name}: training episodes",
        )
        if c["e2_checks"]:
            ax.plot(
                [e["step"] / 1000 for e in c["e2_checks"]],
                [100 * e["success"] for e in c["e2_checks"]],
                "o--",
                color=colour,
                label=f"{Path(c['run']).name}: E2 check (deterministic)",
            )
    ax.set_xlabel("training steps (thousands)")
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Success while training")
    save_figure(fig, path, 120)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="training run folders")
    ap.add_argument("--window", type=int, default=20_000, help="steps per window")
    ap.add_argument("--plot", type=Path, default=None, help="also draw the curves to this PNG")
    args = ap.parse_args(argv)
    if args.window < 1:
        ap.error("--window must be at least 1")
    for run in args.runs:
        if not (run / "episodes.csv").exists():
            print(f"training_curve: {run / 'episodes.csv'} does not exist", file=sys.stderr)
            return 2
    try:
        curves = [curve(run, args.window) for run in args.runs]
    except (ValueError, KeyError) as exc:
        print(f"training_curve: {exc}", file=sys.stderr)
        return 2
    if args.plot is not None:
        plot(curves, args.plot)
    print(json.dumps(curves, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
