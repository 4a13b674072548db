"""How much a trained critic's value depends on the action along greedy episodes, as JSON.

For a training checkpoint (the critics are in it; a policy file holds the actor alone):
per episode on the fixed evaluation seeds, the medians over its steps of Q1's spread
over an action grid (``gap``), Q1 at the policy's action (``value``), their ratio and
the policy's shortfall from the grid's best; per outcome the medians over episodes
(`agents.learn.action_gap`).

    python tools/action_gap.py RUNS/td3_s0/checkpoint.pt --mission e1 --episodes 30
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from agents.learn.action_gap import critic_gaps, summarise_gaps
from agents.learn.policy_io import load_checkpoint_agent
from agents.learn.torch_files import FileError
from sar_common.config import ConfigError
from sar_common.provenance import machine_info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("checkpoint", help="a training checkpoint (checkpoint.pt of a run folder)")
    ap.add_argument("--mission", default="e1", help="world to fly")
    ap.add_argument("--episodes", type=int, default=30, help="episodes on the fixed seeds")
    ap.add_argument("--points", type=int, default=9, help="grid points per action dimension")
    ap.add_argument(
        "--periods-per-step",
        type=int,
        default=None,
        help="control periods an action is held, as trained (default: the mission's)",
    )
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here too")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    if args.points < 2:
        ap.error("--points must be at least 2")
    t0 = time.perf_counter()
    try:
        agent = load_checkpoint_agent(args.checkpoint)
        rows = critic_gaps(
            agent, args.mission, args.episodes, args.points, periods_per_step=args.periods_per_step
        )
    except (FileError, ConfigError, ValueError) as exc:
        print(f"action_gap.py: {exc}", file=sys.stderr)
        return 2
    result = {
        "command": "python tools/action_gap.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "checkpoint": args.checkpoint,
        "algorithm": agent.config.name,
        "updates": agent.n_updates,
        "mission": args.mission,
        "points": args.points,
        "summary": summarise_gaps(rows),
        "episodes": rows,
        "wall_s": round(time.perf_counter() - t0, 1),
        "machine": machine_info(),
    }
    text = json.dumps(result, indent=1) + "\n"
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(json.dumps({k: result[k] for k in ("algorithm", "updates", "mission", "summary")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
