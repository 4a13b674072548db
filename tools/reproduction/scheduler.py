"""The ``run`` command's grid: choose a backend, hand it the cells, collect the records.

The driver submits every cell not written yet, polls the backend, redraws the
progress lines from the run folders, and writes each record into the cells folder
as it comes back, so a driver that dies loses nothing finished: started again, it
skips the written cells and the others resume from their checkpoints.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from .cell import CellSpec
from .progress import Board, read_cell
from .store import git_info


class Backend(Protocol):
    """Where cells run: a pool of local processes or Ray."""

    slots: int

    def describe(self) -> str: ...
    def submit(self, spec: CellSpec) -> None: ...
    def poll(self, timeout: float) -> list[tuple[CellSpec, dict[str, Any] | BaseException]]: ...
    def close(self) -> None: ...


def make_backend(args: argparse.Namespace) -> Backend:
    """Ray when it is installed (or asked for), else local processes; says which on stdout."""
    from .ray_backend import RayBackend, check_address, ray_available

    if args.address is not None:
        check_address(args.address)
    choice = args.backend
    if choice == "auto":
        choice = "ray" if ray_available() else "local"
        if choice == "local" and args.address is not None:
            choice = "ray"
    if choice == "ray":
        if not ray_available():
            raise ValueError('ray is not installed: pip install -e ".[cluster]"')
        backend: Backend = RayBackend(args.address, args.cpus, args.threads, args.retries)
    else:
        if args.address is not None:
            raise ValueError(f"--address {args.address}: only with Ray (--backend ray or auto)")
        from .local_backend import LocalBackend

        backend = LocalBackend(args.cpus, args.threads, args.retries)
        if args.backend == "auto":
            print("ray is not installed: running cells in local worker processes", flush=True)
    print(f"cells run on {backend.describe()}", flush=True)
    return backend


def run_grid(
    specs: list[CellSpec],
    backend: Backend,
    board: Board,
    on_done: Callable[[CellSpec, dict[str, Any]], None],
    poll_s: float = 1.0,
) -> list[tuple[CellSpec, BaseException]]:
    """Run every cell on ``backend``; ``on_done`` gets each record; returns the failed cells."""
    since = time.time()
    for spec in specs:
        backend.submit(spec)
    pending = {spec.name: spec for spec in specs}
    failed: list[tuple[CellSpec, BaseException]] = []
    total = len(specs)
    while pending:
        for spec, outcome in backend.poll(poll_s):
            pending.pop(spec.name, None)
            board.clear()
            if isinstance(outcome, BaseException):
                failed.append((spec, outcome))
                print(f"{spec.name}: failed: {outcome}", flush=True)
            else:
                on_done(spec, outcome)
        cells = [
            read_cell(s.folder, s.name, s.steps, since, s.max_episodes) for s in pending.values()
        ]
        board.show(cells, total - len(pending), total, backend.slots)
    board.clear()
    return failed


def other_commit(record: dict[str, Any]) -> str | None:
    """The worker's commit when it is not the driver's (a node with another checkout)."""
    mine = git_info().get("commit")
    theirs = (record.get("git") or {}).get("commit")
    return theirs if mine and theirs and theirs != mine else None


def summary(records: list[dict[str, Any]], wall_s: float, out: Path) -> list[str]:
    """The lines printed when the grid ends: one per cell written now, and the totals."""
    lines = []
    for r in records:
        rates = " ".join(
            f"{m.upper()} {100 * res['success_rate']:.1f}%" for m, res in r["results"].items()
        )
        lines.append(
            f"  {r['algo']}_s{r['seed']:<4} {r.get('node', '-'):<14} train "
            f"{r['train_session_wall_s']:>8.1f} s  eval {r['eval_wall_s']:>7.1f} s  success {rates}"
        )
    busy = sum(r["train_session_wall_s"] + r["eval_wall_s"] for r in records)
    lines.append(
        f"grid: {len(records)} cell(s) in {wall_s:.1f} s of wall time ({busy:.1f} s of cell "
        f"time); cells in {out}"
    )
    return lines
