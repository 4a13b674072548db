"""The AHP weight table beside Table I.

``uav-sar-agent ahp`` or ``python -m agents.env.ahp_report``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.env.ahp import (
    AHP_FILE,
    CATEGORY_MEANING,
    CRITERIA,
    L4_VARIANTS,
    PAPER_TABLE1,
    AHPError,
    AHPFile,
    read_ahp_file,
)
from sar_common.cli_help import HelpFormatter
from sar_common.config import missions_dir


def report(ahp: AHPFile, l4_variant: str) -> dict[str, Any]:
    chosen = {"l1", "l2", "l3", L4_VARIANTS[l4_variant]}
    rows = {}
    for name, m in ahp.matrices.items():
        paper = PAPER_TABLE1[name[:2]]
        rows[name] = {
            "meaning": CATEGORY_MEANING[name[:2]],
            "chosen": name in chosen,
            "upper": m.upper_text(),
            "weights": [round(float(w), 6) for w in m.weights],
            "table1": list(paper),
            "diff": [round(float(w) - p, 6) for w, p in zip(m.weights, paper, strict=True)],
            "lambda_max": round(m.lambda_max, 6),
            "ci": round(m.ci, 6),
            "cr": round(m.cr, 6),
            "cr_limit": m.cr_limit,
            "override_used": m.override_used,
            "cr_override_reason": m.cr_override_reason,
        }
    return {
        "file": str(ahp.path),
        "l4_variant": l4_variant,
        "criteria": list(CRITERIA),
        "thresholds": {
            "obstacle_near_m": ahp.thresholds.obstacle_near_m,
            "survivor_near_m": ahp.thresholds.survivor_near_m,
        },
        "categories": rows,
    }


def _print_text(report: dict[str, Any]) -> None:
    t = report["thresholds"]
    print(f"AHP weights from {report['file']} (l4_variant = {report['l4_variant']!r})")
    print(
        f"near obstacle: nearest lidar distance < {t['obstacle_near_m']:g} m; "
        f"near survivor: range < {t['survivor_near_m']:g} m"
    )
    for name, row in report["categories"].items():
        mark = "  [in use]" if row["chosen"] else "  [not in use]"
        print(f"\n{name:<14} {row['meaning']}{mark}")
        print(f"  upper triangle a12 a13 a14 a23 a24 a34: {' '.join(row['upper'])}")
        print(f"  {'criterion':<20} {'weight':>7} {'Table I':>8} {'diff':>8}")
        for criterion, w, p, d in zip(
            report["criteria"], row["weights"], row["table1"], row["diff"], strict=True
        ):
            print(f"  {criterion:<20} {w:7.4f} {p:8.3f} {d:+8.4f}")
        override = "yes" if row["override_used"] else "no"
        print(
            f"  lambda_max {row['lambda_max']:.4f}  CI {row['ci']:.4f}  CR {row['cr']:.4f}"
            f"  limit {row['cr_limit']:g}  CR override: {override}"
        )
        if row["override_used"]:
            print(f"  override reason: {row['cr_override_reason']}")
    in_use = [name for name, row in report["categories"].items() if row["chosen"]]
    print("\nweight table in use (category x criterion):")
    print("  " + " " * 14 + "".join(f"{c:>20}" for c in report["criteria"]) + f"{'CR':>8}")
    for name in in_use:
        row = report["categories"][name]
        cells = "".join(f"{w:20.4f}" for w in row["weights"])
        print(f"  {name:<14}{cells}{row['cr']:8.4f}")


def main(argv: Sequence[str] | None = None) -> int:
    """Print the AHP weight table beside Table I; 0 on success, 2 on a bad file."""
    parser = argparse.ArgumentParser(
        prog="python -m agents.env.ahp_report",
        description="AHP reward weights per state category, beside the paper's Table I.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--file",
        type=Path,
        default=None,
        help="AHP TOML file (default: ahp.toml in the missions folder)",
    )
    parser.add_argument(
        "--l4", choices=sorted(L4_VARIANTS), default="table1", help="l4 matrix to use"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    try:
        ahp = read_ahp_file(missions_dir() / AHP_FILE if args.file is None else args.file)
    except AHPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table = report(ahp, args.l4)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        _print_text(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
