"""Which episodes a code change altered: two per-episode evaluations compared, as JSON.

    uav-sar-agent evaluate POLICY --per-episode --json before.json   # on the old code
    uav-sar-agent evaluate POLICY --per-episode --json after.json    # on the new code
    python tools/episode_changes.py before.json after.json

Per mission: how many episodes are identical (same steps, return and outcome), how
many kept their outcome, which changed outcome (seed, before, after), and whether the
new success rate lies inside the old one's 95 % interval (normal approximation,
1.96 standard errors of a rate over the old episodes).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from sar_common.cli_help import HelpFormatter


def _episodes(path: Path) -> dict[str, dict[int, dict[str, Any]]]:
    """Mission -> seed -> episode row of one ``evaluate --per-episode --json`` file."""
    try:
        results = json.loads(path.read_text())["results"]
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"{path}: not an evaluation JSON ({exc})") from exc
    out = {}
    for mission, res in results.items():
        if "episodes" not in res:
            raise SystemExit(f"{path}: {mission} has no episodes (evaluate with --per-episode)")
        out[mission] = {row["seed"]: row for row in res["episodes"]}
    return out


def compare(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """Per mission, the episodes both files hold, compared seed by seed."""
    report = {}
    for mission in before.keys() & after.keys():
        seeds = sorted(before[mission].keys() & after[mission].keys())
        old = [before[mission][s] for s in seeds]
        new = [after[mission][s] for s in seeds]
        same = sum(
            a["outcome"] == b["outcome"] and a["steps"] == b["steps"] and a["reward"] == b["reward"]
            for a, b in zip(old, new, strict=True)
        )
        changed = [
            {"seed": s, "before": a["outcome"], "after": b["outcome"]}
            for s, a, b in zip(seeds, old, new, strict=True)
            if a["outcome"] != b["outcome"]
        ]
        n = len(seeds)
        p_old = sum(a["success"] for a in old) / n if n else math.nan
        p_new = sum(b["success"] for b in new) / n if n else math.nan
        half = 1.96 * math.sqrt(p_old * (1.0 - p_old) / n) if n else math.nan
        report[mission] = {
            "episodes": n,
            "identical": same,
            "same_outcome": n - len(changed),
            "outcome_changed": changed,
            "success_before": p_old,
            "success_after": p_new,
            "interval_95_before": [p_old - half, p_old + half],
            "success_after_within_interval": abs(p_new - p_old) <= half,
        }
    return dict(sorted(report.items()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("before", type=Path, help="evaluation JSON of the old code")
    ap.add_argument("after", type=Path, help="evaluation JSON of the new code")
    args = ap.parse_args(argv)
    report = compare(_episodes(args.before), _episodes(args.after))
    if not report:
        raise SystemExit("the two files share no mission")
    json.dump(report, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
