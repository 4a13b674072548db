"""Time one cell's evaluation (200 episodes on each of E1, E2, E3), where the time goes, as JSON.

Runs `agents.learn.evaluate.evaluate` on a policy, as `tools/reproduction/cell.py` does, with the
missions one after another (`workers` 1) and in parallel processes (`--workers 3`: three
processes taking pieces of 20 seeds; `3x200`: pieces of 200, one world a process, as the
evaluation ran before it was cut into pieces), the variants alternating round by round
so that load from other processes falls on all alike. Medians over rounds are reported, as
seconds for the episodes flown and scaled to 600 episodes. Every variant's episodes (seed,
steps, return, outcome, ...) must equal the first run's; `identical_episodes` says whether
they did.

The sequential run also splits its time into stages, by timing (thread CPU time) the calls
that make up an episode:

- ``policy``: `TD3Agent.act`, the actor on one torch thread;
- ``simulator_step``: `Simulator.step` (physics, controller, lidar, survivor) in a step;
- ``mavlink_vehicle``: the rest of `MavlinkClient.step` (its `FrameStepper.step`,
  wrapped before the clients are built, which bind it): encoding the setpoint, the
  vehicle's MAVLink handling and autopilot, the telemetry frame and its decoding;
- ``env``: the rest of `SarEnv.step` (reward, observation, events, bookkeeping);
- ``reset``: `SarEnv.reset` (the world built for the next seed, the vehicle airborne);
- ``other``: the rest (environment construction, the episode loop, the rows).

Short runs (``--episodes 3``) are scaled to a whole cell (200 episodes per world) by
steps: each world's CPU seconds per step times its steps in 200 episodes, taken from a
per-episode evaluation of the same policy by the same code (``--reference``, e.g.
``uav-sar-agent evaluate POLICY --per-episode --json REF``; its first episodes must equal
the ones flown here, `same_episodes_as_reference`), else estimated as the measured steps
per episode times 200.

    python tools/bench_eval.py --episodes 200 --rounds 3

``--compare TREE [TREE ...]`` times exported source trees of other commits against each
other instead (``git archive COMMIT | tar -x -C TREE``): each round runs this benchmark
(``--workers 1 --rounds 1``) on every tree's code in a fresh process (``PYTHONPATH`` the
tree, run from it), the trees one after another, so that load from other processes falls
on all alike; it reports each tree's median CPU us per step and stages, its ratio to the
first tree (of the medians, and the median of the rounds' paired ratios), and whether
every tree flew the first tree's episodes.

    python tools/bench_eval.py --episodes 3 --rounds 3 --compare /tmp/old /tmp/new
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from agents.env.sar_env import SarEnv
from agents.learn.eval_seeds import EVAL_CHUNK, EVAL_SEED_BASE
from agents.learn.evaluate import evaluate
from agents.learn.policy_io import load_policy
from agents.learn.td3 import TD3Agent
from agents.link.lockstep import FrameStepper
from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ("e1", "e2", "e3")
CELL_EPISODES = 200
"""Evaluation episodes a world of one grid cell (`reproduce.py run --episodes`'s default)."""


class StageClock:
    """Inclusive thread-CPU seconds of patched methods, by name."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def wrap(self, owner: type, name: str, key: str) -> Callable[[], None]:
        """Time every call of ``owner.name`` under ``key``; returns the undo."""
        original = getattr(owner, name)
        own = name in vars(owner)

        @functools.wraps(original)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.thread_time()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[key] = self.seconds.get(key, 0.0) + time.thread_time() - t0

        setattr(owner, name, timed)
        return lambda: setattr(owner, name, original) if own else delattr(owner, name)


@contextmanager
def stage_clock() -> Iterator[StageClock]:
    """Time the stages of an in-process evaluation (see the module docstring)."""
    from uav_sar_sim.sim import Simulator  # the benchmark looks inside; the agent does not

    clock = StageClock()
    undo = [
        clock.wrap(TD3Agent, "act", "act"),
        clock.wrap(SarEnv, "step", "env_step"),
        clock.wrap(SarEnv, "reset", "env_reset"),
        clock.wrap(FrameStepper, "step", "client_step"),
        clock.wrap(Simulator, "step", "sim_step"),
    ]
    original_reset = SarEnv.reset

    def reset(env: SarEnv, *args: Any, **kwargs: Any) -> Any:
        # simulator steps during a reset belong to the reset, not to a step
        before = clock.seconds.get("sim_step", 0.0)
        try:
            return original_reset(env, *args, **kwargs)
        finally:
            clock.seconds["sim_step_in_reset"] = (
                clock.seconds.get("sim_step_in_reset", 0.0)
                + clock.seconds.get("sim_step", 0.0)
                - before
            )

    SarEnv.reset = reset  # type: ignore[method-assign]
    try:
        yield clock
    finally:
        SarEnv.reset = original_reset  # type: ignore[method-assign]
        for u in reversed(undo):
            u()


def stages(clock: StageClock, total_cpu: float) -> dict[str, float]:
    """Exclusive seconds per stage from the inclusive timings."""
    s = clock.seconds.get
    sim = s("sim_step", 0.0) - s("sim_step_in_reset", 0.0)
    out = {
        "policy": s("act", 0.0),
        "simulator_step": sim,
        "mavlink_vehicle": s("client_step", 0.0) - sim,
        "env": s("env_step", 0.0) - s("client_step", 0.0),
        "reset": s("env_reset", 0.0),
    }
    out["other"] = total_cpu - sum(out.values())
    return out


Variant = tuple[int, int]
"""Worker processes and the episodes of a piece."""


def variant(text: str) -> Variant:
    """``N`` (N processes, pieces of `EVAL_CHUNK` seeds) or ``NxC`` (pieces of C)."""
    workers, x, chunk = text.partition("x")
    try:
        w, c = int(workers), int(chunk) if x else EVAL_CHUNK
    except ValueError:
        raise argparse.ArgumentTypeError(f"not N or NxC: {text!r}") from None
    if w < 1 or c < 1:
        raise argparse.ArgumentTypeError(f"workers and chunk must be at least 1: {text!r}")
    return w, c


def label(v: Variant) -> str:
    """``workers_3`` for pieces of `EVAL_CHUNK`, ``workers_3_chunk_200`` otherwise."""
    return f"workers_{v[0]}" + ("" if v[1] == EVAL_CHUNK or v[0] == 1 else f"_chunk_{v[1]}")


def run(agent: TD3Agent, missions: list[str], episodes: int, v: Variant) -> dict[str, Any]:
    """One evaluation: wall seconds, steps, the episode rows; sequentially (one `evaluate`
    call per mission, the same episodes as one call for all), also the CPU seconds of
    each mission and the stages."""
    workers, chunk = v
    t0 = time.perf_counter()
    out: dict[str, Any] = {}
    if workers == 1:
        res, out["mission_cpu_s"] = {}, {}
        with stage_clock() as clock:
            for m in missions:
                c0 = time.process_time()
                res.update(evaluate(agent, [m], episodes, EVAL_SEED_BASE, per_episode=True))
                out["mission_cpu_s"][m] = time.process_time() - c0
        out["stages_cpu_s"] = stages(clock, sum(out["mission_cpu_s"].values()))
    else:
        res = evaluate(
            agent,
            missions,
            episodes,
            EVAL_SEED_BASE,
            per_episode=True,
            workers=workers,
            chunk=chunk,
        )
    out["wall_s"] = time.perf_counter() - t0
    out["rows"] = {m: res[m]["episodes"] for m in missions}
    out["steps"] = sum(r["steps"] for m in missions for r in out["rows"][m])
    return out


def compare(trees: list[Path], args: argparse.Namespace) -> dict[str, Any]:
    """Each tree's own sequential benchmark, the trees alternating round by round."""
    runs: dict[str, list[dict[str, Any]]] = {str(t): [] for t in trees}
    rows: dict[str, list[Any]] = {str(t): [] for t in trees}
    for _ in range(args.rounds):
        for tree in trees:
            command = [
                sys.executable,
                str(Path(__file__).resolve()),
                "--workers",
                "1",
                "--rounds",
                "1",
            ]
            command += ["--episodes", str(args.episodes), "--missions", *args.missions]
            command += ["--policy", str(Path(args.policy).resolve()), "--rows"]
            env = {**os.environ, "PYTHONPATH": str(tree)}
            done = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True)
            if done.returncode not in (0, 1) or not done.stdout.strip():
                raise SystemExit(f"{tree}: bench_eval failed ({done.returncode}): {done.stderr}")
            out = json.loads(done.stdout)
            rows[str(tree)].append(out.pop("rows"))
            runs[str(tree)].append(out)
    first = rows[str(trees[0])][0]
    per_tree: dict[str, Any] = {}
    for tree, outs in runs.items():
        per_tree[tree] = {
            "cpu_us_per_step": statistics.median(o["sequential_cpu_us_per_step"] for o in outs),
            "raw_cpu_us_per_step": [o["sequential_cpu_us_per_step"] for o in outs],
            "stages_us_per_step": {
                k: round(statistics.median(o["stages_us_per_step"][k] for o in outs), 1)
                for k in outs[0]["stages_us_per_step"]
            },
            "cell_cpu_s_total": statistics.median(o["cell_cpu_s_total"] for o in outs),
            "projected_cell_wall_s_2_free_cores": statistics.median(
                o["projected_cell_wall_s"]["2_free_cores"] for o in outs
            ),
            "same_episodes_as_first_tree": all(r == first for r in rows[tree]),
        }
    base = per_tree[str(trees[0])]["cpu_us_per_step"]
    base_runs = per_tree[str(trees[0])]["raw_cpu_us_per_step"]
    for v in per_tree.values():
        v["ratio_to_first_tree"] = round(v["cpu_us_per_step"] / base, 3)
        # each round's ratio to the first tree's in the same round: load shared by both
        paired = [x / b for x, b in zip(v["raw_cpu_us_per_step"], base_runs, strict=True)]
        v["paired_ratios_to_first_tree"] = [round(r, 3) for r in paired]
        v["median_paired_ratio_to_first_tree"] = round(statistics.median(paired), 3)
    return {
        "policy": os.path.relpath(args.policy, ROOT),
        "missions": args.missions,
        "episodes": args.episodes * len(args.missions),
        "steps": runs[str(trees[0])][0]["steps"],
        "rounds": args.rounds,
        "machine": machine_info(),
        "cpus": os.cpu_count(),
        "trees": per_tree,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument(
        "--policy", default=str(ROOT / "agents" / "policies" / "ahp_td3.pt"), help="policy file"
    )
    ap.add_argument("--episodes", type=int, default=CELL_EPISODES, help="episodes per world")
    ap.add_argument("--missions", nargs="+", default=list(MISSIONS), help="worlds")
    ap.add_argument("--rounds", type=int, default=3, help="timed rounds (medians reported)")
    ap.add_argument(
        "--workers",
        type=variant,
        nargs="+",
        default=[(1, EVAL_CHUNK), (3, EVAL_CHUNK)],
        metavar="N[xC]",
        help=f"process counts to compare, each with pieces of C seeds (default {EVAL_CHUNK})",
    )
    ap.add_argument(
        "--reference",
        default=None,
        help="per-episode evaluation JSON of this policy and code, to scale to a cell by steps",
    )
    ap.add_argument(
        "--compare",
        nargs="+",
        type=Path,
        default=None,
        metavar="TREE",
        help="exported source trees to time against each other (see above)",
    )
    ap.add_argument(
        "--rows", action="store_true", help="add the episode rows to the JSON (for --compare)"
    )
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.rounds < 1:
        ap.error("--episodes and --rounds must be at least 1")
    if args.compare:
        missing = [str(t) for t in args.compare if not (t / "agents" / "__init__.py").is_file()]
        if missing:
            ap.error(
                f"--compare: not a source tree of this project (no agents/): {', '.join(missing)}"
            )
        if len({t.resolve() for t in args.compare}) < len(args.compare):
            ap.error("--compare: a tree is named twice")
        load_start = os.getloadavg()[0]
        out = compare([t.resolve() for t in args.compare], args)
        out["load_avg_start"] = load_start
        out["load_avg_end"] = os.getloadavg()[0]
        print(json.dumps(out, indent=2))
        return 0 if all(t["same_episodes_as_first_tree"] for t in out["trees"].values()) else 1
    agent, _ = load_policy(args.policy)
    n = args.episodes * len(args.missions)
    walls: dict[Variant, list[float]] = {v: [] for v in args.workers}
    mission_cpu: list[dict[str, float]] = []
    stage_runs: list[dict[str, float]] = []
    first: dict[str, Any] | None = None
    identical = True
    steps = 0
    for _ in range(args.rounds):
        for v in args.workers:
            r = run(agent, args.missions, args.episodes, v)
            walls[v].append(r["wall_s"])
            if first is None:
                first, steps = r["rows"], r["steps"]
            identical = identical and r["rows"] == first
            if v[0] == 1:
                mission_cpu.append(r["mission_cpu_s"])
                stage_runs.append(r["stages_cpu_s"])
    out: dict[str, Any] = {
        "policy": os.path.relpath(args.policy, ROOT),
        "missions": args.missions,
        "episodes": n,
        "steps": steps,
        "rounds": args.rounds,
        "machine": machine_info(),
        "cpus": os.cpu_count(),
        "load_avg_start": os.getloadavg()[0],
        "identical_episodes": identical,
        "median_wall_s": {label(v): round(statistics.median(s), 2) for v, s in walls.items()},
        "raw_wall_s": {label(v): [round(x, 2) for x in s] for v, s in walls.items()},
    }
    if mission_cpu:
        per_mission = {m: statistics.median(c[m] for c in mission_cpu) for m in args.missions}
        measured = {m: sum(r["steps"] for r in first[m]) for m in args.missions}
        full = {m: measured[m] * CELL_EPISODES / args.episodes for m in args.missions}
        if args.reference:
            ref = json.loads(Path(args.reference).read_text())["results"]
            full = {m: sum(r["steps"] for r in ref[m]["episodes"]) for m in args.missions}
            out["reference"] = os.path.relpath(args.reference, ROOT)
            # True when this machine and code fly the reference's episodes bit for bit
            out["same_episodes_as_reference"] = all(
                first[m] == ref[m]["episodes"][: args.episodes] for m in args.missions
            )
        cell = {m: per_mission[m] / measured[m] * full[m] for m in args.missions}
        total = sum(cell.values())
        out["cell_steps"] = {m: round(v) for m, v in full.items()}
        out["median_wall_s_scaled_to_cell"] = {
            label(v): round(statistics.median(s) * sum(full.values()) / steps, 1)
            for v, s in walls.items()
        }
        out["sequential_cpu_us_per_step"] = round(sum(per_mission.values()) / steps * 1e6, 1)
        out["cell_cpu_s"] = {m: round(v, 1) for m, v in cell.items()}
        out["cell_cpu_s_total"] = round(total, 1)
        # wall time of a cell's evaluation with that many free cores, ideally scheduled:
        # the pieces are the units of work, so the longest piece bounds it from below
        piece = max(cell.values()) * min(1.0, EVAL_CHUNK / CELL_EPISODES)
        out["projected_cell_wall_s"] = {
            f"{k}_free_cores": round(max(piece, total / k), 1) for k in (1, 2, 3)
        }
        out["stages_us_per_step"] = {
            k: round(statistics.median(s[k] for s in stage_runs) / steps * 1e6, 1)
            for k in stage_runs[0]
        }
    out["load_avg_end"] = os.getloadavg()[0]
    if args.rows:
        out["rows"] = first
    print(json.dumps(out, indent=2))
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
