"""How long the report's statistics take, as JSON: the two-stage bootstrap of one
algorithm's cells on one world, and every interval and paired test of a whole grid.

The cells are made up (success, collision and reward drawn per episode), the shapes those
of the paper's grid: 5 algorithms x ``--seeds`` seeds, ``--episodes`` evaluation episodes
on each of E1, E2, E3. ``cell_set_s`` times ``stats.hierarchical_bootstrap`` of one
algorithm's seeds on one world, the three Table III columns at once (10,000 draws);
``grid_s`` times ``tables.aggregate`` and ``tables.table3_tests`` of the whole grid (15
interval sets, 6 paired tests, 5 E2-against-E1 tests, 12 ablation effects). Medians over
``--rounds``, wall clock and this process's CPU time (which leaves out the time other
processes held the core).

    python tools/bench_report_stats.py --rounds 5
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from agents.cli import ALGORITHMS
from reproduction import stats, tables
from reproduction.store import MISSIONS
from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info


def made_up_cells(seeds: int, episodes: int) -> dict[tuple[str, int], dict[str, Any]]:
    """Cells of every algorithm with random episodes (fixed seed) in the records' layout."""
    rng = np.random.default_rng(0)
    cells = {}
    for algo in ALGORITHMS:
        for seed in range(seeds):
            rows, results = {}, {}
            for m in MISSIONS:
                ok = rng.random(episodes) < rng.uniform(0.2, 0.9)
                reward = rng.normal(50.0, 20.0, episodes)
                rows[m] = {
                    "seed": list(range(1_000_000, 1_000_000 + episodes)),
                    "success": ok.tolist(),
                    "collision": (~ok & (rng.random(episodes) < 0.5)).tolist(),
                    "reward": reward.tolist(),
                }
                results[m] = {
                    "success_rate": float(ok.mean()),
                    "collision_rate": float(np.mean(rows[m]["collision"])),
                    "mean_reward": float(reward.mean()),
                }
            cells[(algo, seed)] = {
                "algo": algo,
                "seed": seed,
                "steps": 1,
                "episodes": episodes,
                "results": results,
                "eval_episodes": rows,
            }
    return cells


def timed(fn: Callable[[], Any], rounds: int) -> dict[str, float]:
    """Median wall and CPU seconds of ``fn`` over ``rounds`` calls."""
    wall, cpu = [], []
    for _ in range(rounds):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return {"wall_s": statistics.median(wall), "cpu_s": statistics.median(cpu)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--seeds", type=int, default=3, help="training seeds per algorithm")
    ap.add_argument("--episodes", type=int, default=200, help="evaluation episodes per world")
    ap.add_argument("--rounds", type=int, default=5, help="timed repetitions")
    args = ap.parse_args()
    if min(args.seeds, args.episodes, args.rounds) < 1:
        ap.error("--seeds, --episodes and --rounds must be at least 1")
    cells = made_up_cells(args.seeds, args.episodes)
    columns = ("success", "collision", "reward")
    groups = [
        np.column_stack([cells[("td3", s)]["eval_episodes"]["e2"][k] for k in columns])
        for s in range(args.seeds)
    ]

    def grid() -> None:
        tables.table3_tests(cells, tables.aggregate(cells))

    out = {
        "seeds": args.seeds,
        "episodes": args.episodes,
        "draws": stats.BOOTSTRAP_DRAWS,
        "rounds": args.rounds,
        "cell_set_s": timed(lambda: stats.hierarchical_bootstrap(groups), args.rounds),
        "grid_s": timed(grid, args.rounds),
        "machine": machine_info(),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
