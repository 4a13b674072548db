"""Whether two training runs ended bit for bit alike: every tensor of policy.pt and
checkpoint.pt, and the episode rows, as JSON.

A change meant to keep training unchanged (a faster update, a refactor) is checked by
training the same short run with the old code and the new one and comparing the folders:

    git worktree add /tmp/old OLD_COMMIT
    (cd /tmp/old && PYTHONPATH=/tmp/old uav-sar-agent train --algo ahp_td3 --mission near \\
        --seed 3 --steps 3000 --threads 1 --out /tmp/run_old)
    uav-sar-agent train --algo ahp_td3 --mission near --seed 3 --steps 3000 --threads 1 \\
        --out /tmp/run_new
    python tools/same_run.py /tmp/run_old /tmp/run_new

Exit status 0 when everything compared is equal, 1 when something differs, 2 on bad input.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch

from agents.learn.torch_files import load_dict
from sar_common.cli_help import HelpFormatter

FILES = ("policy.pt", "checkpoint.pt")
WALL_COLUMNS = {"wall_s"}


def tensors(value: Any, path: str = "") -> Iterator[tuple[str, torch.Tensor]]:
    """Every tensor inside nested dicts, lists and tuples, with its path."""
    if isinstance(value, torch.Tensor):
        yield path, value
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from tensors(v, f"{path}/{k}")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            yield from tensors(v, f"{path}/{i}")


def compare_file(a: Path, b: Path) -> dict[str, Any]:
    """Tensor count and the paths of those that differ (or exist on one side only)."""
    ta = dict(tensors(load_dict(a, "policy or checkpoint")))
    tb = dict(tensors(load_dict(b, "policy or checkpoint")))
    differ = sorted(k for k in ta.keys() & tb.keys() if not torch.equal(ta[k], tb[k]))
    one_side = sorted(ta.keys() ^ tb.keys())
    return {
        "tensors": len(ta),
        "equal": not differ and not one_side,
        "differ": differ[:10],
        "one_side": one_side[:10],
    }


def episode_rows(path: Path) -> list[dict[str, str]]:
    """episodes.csv without its wall-clock column."""
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in csv.DictReader(f)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("run_a", help="a training run folder")
    ap.add_argument("run_b", help="the other one")
    args = ap.parse_args(argv)
    a, b = Path(args.run_a), Path(args.run_b)
    for folder in (a, b):
        missing = [n for n in (*FILES, "episodes.csv") if not (folder / n).is_file()]
        if missing:
            print(f"{folder}: no {', '.join(missing)} (not a finished run)", file=sys.stderr)
            return 2
    out: dict[str, Any] = {name: compare_file(a / name, b / name) for name in FILES}
    rows_a, rows_b = episode_rows(a / "episodes.csv"), episode_rows(b / "episodes.csv")
    out["episodes.csv"] = {"rows": len(rows_a), "equal": rows_a == rows_b}
    out["equal"] = all(v["equal"] for v in out.values())
    print(json.dumps(out, indent=2))
    return 0 if out["equal"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
