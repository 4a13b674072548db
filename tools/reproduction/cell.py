"""One cell as a unit of work: train (or resume) one run, evaluate it, return its record.

The same function runs in a local worker process or in a Ray worker on any node.
Everything it writes lies in the cell's run folder under the runs directory:
checkpoint, logs, ``policy.pt``, ``progress.json`` (what the driver shows) and
``cell.log`` (the worker's output). The record goes back to the driver, which
writes the cells folder. A worker that dies is started again on the same folder and
resumes from the last checkpoint, which training makes exact.
"""

from __future__ import annotations

import contextlib
import os
import resource
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sar_common.provenance import cpu_kind, machine_info

from .progress import start_progress, write_progress
from .store import MISSIONS, cell_name, display_path, git_info, now


@dataclass(frozen=True)
class CellSpec:
    """What one cell trains and evaluates, and where its run folder lies."""

    algo: str
    seed: int
    steps: int
    episodes: int
    runs: str
    checkpoint_every: int = 10_000
    eval_every: int = 25_000
    eval_episodes: int = 20
    threads: int = 1
    max_episodes: int = 0
    plateau_window_steps: int = 0
    plateau_min_gain: float = 0.02
    plateau_min_steps: int = 0
    eval_workers: int = 1

    @property
    def stop_rule(self) -> dict[str, Any]:
        """The stopping rule beside ``steps`` (agents.learn.stopping), as the cell records it."""
        return {
            "max_episodes": self.max_episodes,
            "plateau_window_steps": self.plateau_window_steps,
            "plateau_min_gain": self.plateau_min_gain,
            "plateau_min_steps": self.plateau_min_steps,
        }

    @property
    def name(self) -> str:
        """``ALGO_sSEED``."""
        return cell_name(self.algo, self.seed)

    @property
    def folder(self) -> Path:
        """The cell's training run folder."""
        return Path(self.runs) / self.name


def folder_bytes(folder: Path) -> int:
    """Bytes of the files under ``folder``."""
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def peak_rss_mb() -> float:
    """This process's peak resident memory, in MB (a worker runs one cell)."""
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def _train(spec: CellSpec) -> dict[str, Any]:
    """Train, resume, or (when its checkpoint is at ``steps`` already) just reload the run."""
    from agents.learn.train import TrainConfig, train

    folder = spec.folder
    verb = "resuming" if (folder / "checkpoint.pt").exists() else "training"
    m = machine_info()
    print(
        f"{now()} {verb} {folder} to {spec.steps} steps on {m['cpu']} ({cpu_kind(m)}, "
        f"{m['cores']} cores)",
        flush=True,
    )
    cfg = TrainConfig(
        algo=spec.algo,
        mission="train",
        seed=spec.seed,
        steps=spec.steps,
        out=str(folder),
        checkpoint_every=spec.checkpoint_every,
        eval_every=spec.eval_every,
        eval_episodes=spec.eval_episodes,
        eval_mission="e2",
        threads=spec.threads,
        progress=False,
        **spec.stop_rule,
    )
    t0 = time.perf_counter()
    card = train(cfg)
    if card["steps"] < spec.steps and card.get("stopped_by") in (None, "steps"):
        raise ValueError(f"{folder}: training stopped at {card['steps']} of {spec.steps} steps")
    return {"card": card, "session_wall_s": time.perf_counter() - t0}


def run_cell(spec: CellSpec) -> dict[str, Any]:
    """Train and evaluate one cell in a worker process; returns its record (the cells JSON).

    SIGINT or SIGTERM (a node drained, a driver gone) makes training save its checkpoint;
    the worker then exits as a dead one would, so that the backend starts the cell again.
    The progress bars get a thread lock: they write to this worker's own log, and tqdm's
    default lock is a named semaphore that such an exit would leave to the resource
    tracker, which warns of it when the driver ends.
    """
    from tqdm import tqdm

    from agents.interrupt import Interrupted

    tqdm.set_lock(threading.RLock())

    folder = spec.folder
    folder.mkdir(parents=True, exist_ok=True)
    node = socket.gethostname()
    start_progress(folder, node=node, pid=os.getpid(), steps=spec.steps)
    with open(folder / "cell.log", "a") as log, contextlib.redirect_stdout(log):
        with contextlib.redirect_stderr(log):
            try:
                record = _run(spec, node)
            except Interrupted as exc:
                print(f"{now()} stopped by {exc.name}; the checkpoint is saved", flush=True)
                log.flush()
                os._exit(exc.exit_code)
    write_progress(folder, phase="done", finished=record["finished"])
    return record


def _run(spec: CellSpec, node: str) -> dict[str, Any]:
    from agents.learn.eval_seeds import EVAL_SEED_BASE
    from agents.learn.evaluate import evaluate
    from agents.learn.policy_io import card_periods, load_policy

    folder = spec.folder
    trained = _train(spec)
    write_progress(folder, phase="evaluating")
    print(f"{now()} evaluating on {','.join(MISSIONS)}, {spec.episodes} episodes each", flush=True)
    agent, card = load_policy(folder / "policy.pt")
    t0 = time.perf_counter()
    results = evaluate(
        agent,
        list(MISSIONS),
        spec.episodes,
        EVAL_SEED_BASE,
        progress=False,
        threads=spec.threads,
        workers=spec.eval_workers,
        periods_per_step=card_periods(card),
        per_episode=True,
    )
    eval_wall = time.perf_counter() - t0
    rows = {m: results[m].pop("episodes") for m in results}
    print(f"{now()} done", flush=True)
    return {
        "algo": spec.algo,
        "seed": spec.seed,
        "steps": spec.steps,
        "stop_rule": spec.stop_rule,
        "episodes": spec.episodes,
        "seed_base": EVAL_SEED_BASE,
        "missions": list(MISSIONS),
        "run_dir": display_path(folder),
        "card": card,
        "git": git_info(),
        "machine": machine_info(),
        "threads": spec.threads,
        "eval_workers": spec.eval_workers,
        "node": node,
        "train_wall_s": trained["card"].get("wall_s"),
        "train_session_wall_s": round(trained["session_wall_s"], 2),
        "eval_wall_s": round(eval_wall, 2),
        "cost": {"peak_rss_mb": peak_rss_mb(), "run_dir_mb": round(folder_bytes(folder) / 2**20)},
        "finished": now(),
        "results": results,
        "eval_episodes": {m: episode_columns(r) for m, r in rows.items()},
    }


def episode_columns(rows: list[dict[str, Any]]) -> dict[str, list[Any]]:
    """Evaluation episode rows as one list per field (compact in JSON), in seed order: what
    the report's bootstrap and paired tests resample and pair."""
    rows = sorted(rows, key=lambda r: r["seed"])
    return {key: [r[key] for r in rows] for key in (rows[0] if rows else {})}
