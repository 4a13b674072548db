"""Cells in local worker processes, for a machine without Ray.

At most ``cpus // threads`` cells run at once, each in a fresh spawned process of
its own (so a cell's peak memory is its own, and one dying takes no other with it).
A worker that dies without sending its record is started again, up to ``retries``
times, and resumes from the cell's last checkpoint. A worker whose driver has gone
asks itself to stop (SIGTERM: training saves a checkpoint), so a restarted driver
never shares a run folder with an orphan.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any

from .cell import CellSpec, run_cell


def _watch_parent(parent: int) -> None:
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, daemon=True).start()


def _worker(spec: CellSpec, conn: Connection, parent: int) -> None:
    """A worker process: run the cell, send back its record or its error as one line."""
    _watch_parent(parent)
    try:
        conn.send(("ok", run_cell(spec)))
    except BaseException as exc:  # exceptions do not all pickle: send the message
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


@dataclass
class _Running:
    spec: CellSpec
    proc: BaseProcess
    conn: Connection


class LocalBackend:
    """Runs cells in local processes, ``cpus // threads`` at a time."""

    def __init__(self, cpus: int | None, threads: int, retries: int) -> None:
        self.cpus = cpus or os.cpu_count() or 1
        self.slots = max(1, self.cpus // threads)
        self.retries = retries
        self.ctx = multiprocessing.get_context("spawn")
        self.tries: dict[str, int] = {}
        self.queue: deque[CellSpec] = deque()
        self.running: list[_Running] = []

    def describe(self) -> str:
        """One line saying where cells run."""
        return (
            f"local worker processes (Ray is not used): {self.slots} cells at a time "
            f"on {self.cpus} CPUs"
        )

    def submit(self, spec: CellSpec) -> None:
        """Queue one cell."""
        self.queue.append(spec)
        self._fill()

    def _fill(self) -> None:
        while self.queue and len(self.running) < self.slots:
            spec = self.queue.popleft()
            self.tries[spec.name] = self.tries.get(spec.name, 0) + 1
            ours, theirs = self.ctx.Pipe(duplex=False)
            proc = self.ctx.Process(
                target=_worker, args=(spec, theirs, os.getpid()), name=f"cell {spec.name}"
            )
            proc.start()
            theirs.close()
            self.running.append(_Running(spec, proc, ours))

    def poll(self, timeout: float) -> list[tuple[CellSpec, dict[str, Any] | BaseException]]:
        """Cells that ended within ``timeout`` seconds: their record or their error."""
        if not self.running:
            return []
        wait([r.conn for r in self.running] + [r.proc.sentinel for r in self.running], timeout)
        ended: list[tuple[CellSpec, dict[str, Any] | BaseException]] = []
        for r in list(self.running):
            message = None
            if r.conn.poll():
                try:
                    message = r.conn.recv()
                except (EOFError, OSError):
                    message = None
            elif r.proc.is_alive():
                continue
            self.running.remove(r)
            r.conn.close()
            r.proc.join(timeout=30)
            if message is None:
                if self.tries[r.spec.name] <= self.retries:
                    self.queue.appendleft(r.spec)  # resumes from its last checkpoint
                    continue
                message = ("error", f"its worker died {self.tries[r.spec.name]} times")
            status, value = message
            ended.append((r.spec, value if status == "ok" else RuntimeError(value)))
        self._fill()
        return ended

    def close(self) -> None:
        """Stop what still runs: SIGTERM (training saves a checkpoint), then SIGKILL."""
        self.queue.clear()
        for r in self.running:
            if r.proc.is_alive():
                r.proc.terminate()
        for r in self.running:
            r.proc.join(timeout=60)
            if r.proc.is_alive():
                r.proc.kill()
                r.proc.join()
            r.conn.close()
        self.running.clear()
