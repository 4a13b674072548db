"""What parallel cells buy: a small grid through Ray against the same cells one after another.

    python tools/bench_cluster.py            # 4 cells (td3, ahp_td3 x seeds 0, 1), 20k steps
    python tools/bench_cluster.py --address ray://head:10001 --nodes 1,4,8
    python tools/bench_cluster.py --json out/bench_cluster.json

Runs ``tools/reproduce.py run`` twice on fresh run folders: as Ray tasks (a local
instance sized to the machine, or ``--address``), then with local processes one cell
at a time (``--backend local --cpus THREADS``). Prints JSON: both wall times, the
speed-up, each cell's cost (training and evaluation time, peak memory, disk), and from
those the cost of a full cell (300k steps, 200 episodes per world, scaled by steps and
episodes) and of the 15-cell and 120-cell grids on N machines of ``--cores`` cores.
The JSON goes to ``--json`` as well; into ``results/`` only with ``--write-results``,
and an existing file there is replaced only with ``--force``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from reproduction.store import inside_results, now, write_json
from sar_common.provenance import machine_info

ROOT = Path(__file__).resolve().parents[1]
REPRODUCE = ROOT / "tools" / "reproduce.py"
FULL = {"steps": 300_000, "episodes": 200, "algos": 5, "seeds": (3, 24)}


def transition_bytes(algo: str) -> int:
    """Replay-buffer bytes one more training step adds (memory, and disk in the checkpoint)."""
    from agents.env.sar_env import SarEnv
    from agents.learn.algorithm_config import load_algorithm_config
    from agents.learn.replay import ReplayBuffer

    env = SarEnv("train", ahp=load_algorithm_config(algo).ahp)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    buf = ReplayBuffer(obs_dim, act_dim, capacity=1)
    rows = (buf.obs, buf.next_obs, buf.action, buf.reward, buf.terminated, buf.label)
    return sum(t.element_size() * t[0].numel() for t in rows) + 2 * 8  # label slot and rank


def run_grid(tag: str, work: Path, args: argparse.Namespace, extra: list[str]) -> dict[str, Any]:
    """One ``reproduce.py run`` of the grid into ``work/tag``; its wall time and cells."""
    root = work / tag
    cmd = [
        sys.executable, str(REPRODUCE), "run", "--algos", args.algos, "--seeds", args.seeds,
        "--steps", str(args.steps), "--episodes", str(args.episodes),
        "--threads", str(args.threads), "--no-progress",
        "--runs", str(root / "runs"), "--out", str(root / "out"), *extra,
    ]  # fmt: skip
    paths = [str(ROOT), str(ROOT / "tools"), os.environ.get("PYTHONPATH", "")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}
    print(f"{now()} {tag}: {' '.join(cmd[1:])}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"bench_cluster.py: {tag} run failed:\n{proc.stdout}\n{proc.stderr}")
    cells = [json.loads(p.read_text()) for p in sorted((root / "out" / "cells").glob("*.json"))]
    print(f"{now()} {tag}: {wall:.1f} s", file=sys.stderr, flush=True)
    return {"wall_s": round(wall, 1), "command": cmd[1:], "cells": [_cost(c) for c in cells]}


def _cost(cell: dict[str, Any]) -> dict[str, Any]:
    return {
        "cell": f"{cell['algo']}_s{cell['seed']}",
        "node": cell.get("node"),
        "steps": cell["card"]["steps"],
        "train_s": cell["train_session_wall_s"],
        "eval_s": cell["eval_wall_s"],
        **cell.get("cost", {}),
    }


def full_cell(cells: list[dict[str, Any]], args: argparse.Namespace) -> dict[str, Any]:
    """The mean measured cell scaled to a full one: time by steps and episodes, memory and
    disk by the replay buffer's bytes per step."""
    n = len(cells)
    train_per_step = sum(c["train_s"] / c["steps"] for c in cells) / n
    eval_per_episode = sum(c["eval_s"] for c in cells) / n / args.episodes
    per_step = max(transition_bytes(a) for a in args.algos.split(","))
    grow_mb = (FULL["steps"] - args.steps) * per_step / 2**20
    hours = (train_per_step * FULL["steps"] + eval_per_episode * FULL["episodes"]) / 3600
    return {
        "steps": FULL["steps"],
        "episodes_per_world": FULL["episodes"],
        "hours": round(hours, 2),
        "cpus": args.threads,
        "peak_rss_mb": round(max(c.get("peak_rss_mb", 0) for c in cells) + grow_mb),
        "run_dir_mb": round(max(c.get("run_dir_mb", 0) for c in cells) + grow_mb),
        "replay_bytes_per_step": per_step,
    }


def grid_hours(cells: int, nodes: int, cores: int, threads: int, hours: float) -> float:
    """Wall hours of ``cells`` cells of ``hours`` each on ``nodes`` machines, in waves."""
    slots = max(1, nodes * cores // threads)
    return round(math.ceil(cells / slots) * hours, 2)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algos", default="td3,ahp_td3", help="comma-separated algorithms")
    ap.add_argument("--seeds", default="0,1", help="comma-separated seeds")
    ap.add_argument("--steps", type=int, default=20_000, help="training steps per cell")
    ap.add_argument("--episodes", type=int, default=20, help="evaluation episodes per world")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (CPUs) per cell")
    ap.add_argument("--address", default=None, help="a Ray cluster (default: a local instance)")
    ap.add_argument("--cores", type=int, default=2, help="cores of one machine of the estimate")
    ap.add_argument("--nodes", default="1,2,4,8,15,30,60", help="machine counts to estimate for")
    ap.add_argument("--work", default=None, help="where the runs go (default: a temporary folder)")
    ap.add_argument("--json", default=None, help="also write the JSON here")
    ap.add_argument("--write-results", action="store_true", help="allow --json inside results/")
    ap.add_argument("--force", action="store_true", help="replace a --json file in results/")
    args = ap.parse_args(argv)
    if args.json:
        target = Path(args.json)
        if inside_results(target) and not args.write_results:
            raise SystemExit(
                f"bench_cluster.py: {target} is in results/; --write-results writes there"
            )
        if inside_results(target) and target.exists() and not args.force:
            raise SystemExit(f"bench_cluster.py: {target} exists; --force replaces it")
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="bench_cluster_"))
    ray_extra = ["--backend", "ray"] + (["--address", args.address] if args.address else [])
    parallel = run_grid("ray", work, args, ray_extra)
    serial = run_grid("serial", work, args, ["--backend", "local", "--cpus", str(args.threads)])
    cell = full_cell(parallel["cells"], args)
    nodes = [int(x) for x in args.nodes.split(",")]
    report = {
        "written": now(),
        "machine": {"cpus": os.cpu_count()},
        "grid": {
            "algos": args.algos.split(","),
            "seeds": args.seeds.split(","),
            "steps": args.steps,
            "episodes_per_world": args.episodes,
            "threads": args.threads,
        },  # fmt: skip
        "ray": parallel,
        "one_after_another": serial,
        "speedup": round(serial["wall_s"] / parallel["wall_s"], 2),
        "full_cell": cell,
        "estimate_hours": {
            f"{FULL['algos'] * seeds}_cells": {
                str(n): grid_hours(
                    FULL["algos"] * seeds, n, args.cores, args.threads, cell["hours"]
                )
                for n in nodes
            }  # fmt: skip
            for seeds in FULL["seeds"]
        },
        "estimate_basis": f"full cells of {cell['hours']} h (the Ray run's cells, which "
        f"shared a machine as a cluster node's would), in waves of machines x "
        f"{args.cores} cores / {args.threads} thread(s) cells",
    }
    report["machine"] = machine_info()
    print(json.dumps(report, indent=2))
    if args.json:
        write_json(Path(args.json), report)
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
