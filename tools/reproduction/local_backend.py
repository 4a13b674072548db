"""Cells in local worker processes, for a machine without Ray.

A pool of ``cpus // threads`` fresh processes (spawned, one cell each, so a cell's
peak memory is its own). A worker that dies breaks the whole pool in
``concurrent.futures``; the pool is then built again and every unfinished cell is
submitted again, up to ``retries`` times, each resuming from its last checkpoint. A
worker whose driver has gone asks itself to stop (SIGTERM: training saves a
checkpoint), so a restarted driver never shares a run folder with an orphan.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from .cell import CellSpec, run_cell


def _watch_parent(parent: int) -> None:
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, daemon=True).start()


class LocalBackend:
    """Runs cells in a pool of local processes, ``cpus // threads`` at a time."""

    def __init__(self, cpus: int | None, threads: int, retries: int) -> None:
        self.cpus = cpus or os.cpu_count() or 1
        self.slots = max(1, self.cpus // threads)
        self.retries = retries
        self.tries: dict[str, int] = {}
        self.futures: dict[Future, CellSpec] = {}
        self.pool = self._pool()

    def describe(self) -> str:
        """One line saying where cells run."""
        return (
            f"local worker processes (Ray is not used): {self.slots} cells at a time "
            f"on {self.cpus} CPUs"
        )

    def _pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            self.slots,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_watch_parent,
            initargs=(os.getpid(),),
            max_tasks_per_child=1,
        )

    def submit(self, spec: CellSpec) -> None:
        """Queue one cell."""
        self.tries[spec.name] = self.tries.get(spec.name, 0) + 1
        self.futures[self.pool.submit(run_cell, spec)] = spec

    def poll(self, timeout: float) -> list[tuple[CellSpec, dict[str, Any] | BaseException]]:
        """Cells that ended within ``timeout`` seconds: their record or their error."""
        if not self.futures:
            return []
        done, _ = wait(self.futures, timeout=timeout, return_when=FIRST_COMPLETED)
        ended: list[tuple[CellSpec, dict[str, Any] | BaseException]] = []
        again: list[CellSpec] = []
        for fut in done:
            spec = self.futures.pop(fut)
            exc = fut.exception()
            if isinstance(exc, BrokenProcessPool):
                if self.tries[spec.name] <= self.retries:
                    again.append(spec)
                    continue
                exc = RuntimeError(f"{spec.name}: its worker died {self.tries[spec.name]} times")
            ended.append((spec, exc if exc is not None else fut.result()))
        if again:
            self._rebuild(again)
        return ended

    def _rebuild(self, again: list[CellSpec]) -> None:
        """A dead worker broke the pool: a new pool for every cell not ended."""
        self.pool.shutdown(wait=True, cancel_futures=True)
        again += list(self.futures.values())
        self.futures.clear()
        self.pool = self._pool()
        for spec in again:
            self.submit(spec)

    def close(self) -> None:
        """Stop the pool; running cells get SIGTERM (they save a checkpoint and stop)."""
        for proc in list(getattr(self.pool, "_processes", {}).values()):
            if proc.is_alive():
                proc.terminate()
        self.pool.shutdown(wait=True, cancel_futures=True)
