"""Cells as Ray tasks, on a local Ray instance or on a cluster.

Each cell is one task asking for ``threads`` CPUs, in a fresh worker process
(``max_calls=1``, so its peak memory is its own). A worker or node that dies is a
system failure that Ray retries (``max_retries``); the retry resumes the cell from
the checkpoint in the shared runs directory. An error in the cell itself (a bad
setting, a corrupt checkpoint) is not retried: it comes back to the driver.
Workers import this package from the driver's paths, so every node holds the
repository at the same path (docs/CLUSTER.md).
"""

from __future__ import annotations

import logging
import os
import re
from typing import Any

from .cell import CellSpec, run_cell
from .store import ROOT

ADDRESS = re.compile(r"^(auto|(ray://)?[A-Za-z0-9._\-]+:\d{1,5})$")
LOCAL_OBJECT_STORE = 256 * 2**20


def ray_available() -> bool:
    """Whether the ``ray`` package is installed (the ``cluster`` extra)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def check_address(address: str) -> None:
    """ValueError naming ``address`` unless it is ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``."""
    if not ADDRESS.match(address):
        raise ValueError(
            f"--address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT (e.g. "
            "ray://head:10001)"
        )


def _one_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


class RayBackend:
    """Runs cells as Ray tasks; joins ``address`` or starts a local instance of ``cpus``."""

    def __init__(self, address: str | None, cpus: int | None, threads: int, retries: int) -> None:
        import ray

        if address is not None:
            check_address(address)
        paths = os.pathsep.join([str(ROOT), str(ROOT / "tools")])
        env = {"PYTHONPATH": paths, "OMP_NUM_THREADS": str(threads)}
        local = {} if address else {"num_cpus": cpus or os.cpu_count() or 1}
        if not address:
            local["object_store_memory"] = LOCAL_OBJECT_STORE
        try:
            ray.init(
                address=address,
                include_dashboard=False,
                logging_level=logging.WARNING,
                log_to_driver=False,
                runtime_env={"env_vars": env},
                **local,
            )
        except Exception as exc:
            where = f"--address {address}" if address else "a local Ray instance"
            raise ValueError(f"{where}: Ray did not start ({_one_line(exc)})") from exc
        self.ray = ray
        self.address = address
        self.cpus = int(ray.cluster_resources().get("CPU", 0))
        widest = max((n["Resources"].get("CPU", 0) for n in ray.nodes() if n["Alive"]), default=0)
        if threads > widest:
            ray.shutdown()
            raise ValueError(
                f"--threads {threads}: no node of the Ray cluster has that many CPUs "
                f"(the most is {widest:g})"
            )
        self.slots = max(1, self.cpus // threads)
        self.task = ray.remote(num_cpus=threads, max_retries=retries, max_calls=1)(run_cell)
        self.refs: dict[Any, CellSpec] = {}

    def describe(self) -> str:
        """One line saying where cells run."""
        nodes = sum(1 for n in self.ray.nodes() if n.get("Alive"))
        where = f"Ray cluster at {self.address}" if self.address else "a local Ray instance"
        return f"{where}: {nodes} node(s), {self.cpus} CPUs, {self.slots} cells at a time"

    def submit(self, spec: CellSpec) -> None:
        """Queue one cell as a task."""
        self.refs[self.task.remote(spec)] = spec

    def poll(self, timeout: float) -> list[tuple[CellSpec, dict[str, Any] | BaseException]]:
        """Cells that ended within ``timeout`` seconds: their record or their error."""
        if not self.refs:
            return []
        ready, _ = self.ray.wait(list(self.refs), num_returns=1, timeout=timeout)
        if ready:
            ready, _ = self.ray.wait(list(self.refs), num_returns=len(self.refs), timeout=0)
        ended: list[tuple[CellSpec, dict[str, Any] | BaseException]] = []
        for ref in ready:
            spec = self.refs.pop(ref)
            try:
                ended.append((spec, self.ray.get(ref)))
            except Exception as exc:
                cause = getattr(exc, "cause", None)
                ended.append((spec, cause if isinstance(cause, BaseException) else exc))
        return ended

    def close(self) -> None:
        """Cancel what has not ended and leave the cluster (a local instance stops)."""
        for ref in self.refs:
            self.ray.cancel(ref, force=True)
        self.ray.shutdown()
