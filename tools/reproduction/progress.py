"""Progress a driver can watch: one live line per running cell and the grid's ETA.

A worker writes ``progress.json`` in its run folder when it starts (node, pid, how
many times the cell has been started) and when its phase changes; training appends
one row per episode to ``episodes.csv`` there anyway. The driver reads both, so
progress needs no channel besides the runs directory every node shares, and a
driver that cannot see a folder still gets the cell's result back.
"""

from __future__ import annotations

import csv
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from .store import now, read_json, write_json

PROGRESS = "progress.json"


def start_progress(folder: Path, **fields: Any) -> int:
    """Record a worker starting on ``folder``; returns how many times the cell has started."""
    old = read_json(folder / PROGRESS) or {}
    starts = int(old.get("starts", 0)) + 1
    write_json(
        folder / PROGRESS,
        {**fields, "phase": "training", "starts": starts, "started": time.time(), "at": now()},
    )
    return starts


def write_progress(folder: Path, **fields: Any) -> None:
    """Update fields of ``folder``'s progress file."""
    write_json(folder / PROGRESS, {**(read_json(folder / PROGRESS) or {}), **fields})


@dataclass
class CellProgress:
    """What the driver knows of one cell. ``max_episodes`` is the stop rule's episode cap
    (0 for none); ``episode_steps`` the mean length of the last episodes."""

    name: str
    steps: int
    target: int
    phase: str = "queued"
    node: str = ""
    starts: int = 0
    success: float | None = None
    rate: float | None = None
    episodes: int = 0
    max_episodes: int = 0
    episode_steps: float | None = None

    def projected_steps(self, episode_steps: float | None = None) -> float:
        """The steps at which training will end if no plateau stops it first: the step
        budget, or the episode cap reached at ``episode_steps`` (default: this cell's
        recent mean) per episode, whichever comes first."""
        per = self.episode_steps if episode_steps is None else episode_steps
        if not self.max_episodes or not per:
            return float(self.target)
        capped = self.steps + max(0, self.max_episodes - self.episodes) * per
        return float(min(self.target, capped))

    @property
    def eta_s(self) -> float | None:
        """Seconds of training left at the cell's rate so far, to its projected end."""
        if self.phase != "training" or not self.rate:
            return None
        return max(0.0, self.projected_steps() - self.steps) / self.rate


def _last_rows(path: Path, n: int = 100) -> list[dict[str, str]]:
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError:
        return []
    return [r for r in rows[-n:] if r.get("wall_s")]


def read_cell(
    folder: Path, name: str, target: int, since: float, max_episodes: int = 0
) -> CellProgress:
    """The cell's progress from its folder; ``queued`` unless a worker started it after ``since``
    (a time on the worker's clock)."""
    info = read_json(folder / PROGRESS) or {}
    cell = CellProgress(name, 0, target, max_episodes=max_episodes)
    if "started" not in info or float(info["started"]) < since:
        return cell
    cell.phase, cell.node = info.get("phase", "?"), info.get("node", "")
    cell.starts = int(info.get("starts", 1))
    rows = _last_rows(folder / "episodes.csv")
    if rows:
        try:
            last = rows[-1]
            cell.steps = int(last["step"])
            wall = float(last["wall_s"])
            cell.rate = cell.steps / wall if wall > 0 else None
            cell.success = sum(int(r["success"]) for r in rows) / len(rows)
            cell.episodes = int(last["episode"])
            cell.episode_steps = sum(int(r["length"]) for r in rows) / len(rows)
        except (KeyError, ValueError):
            pass
    if cell.phase in ("evaluating", "done"):
        cell.steps = max(cell.steps, target)
    return cell


def duration(seconds: float | None) -> str:
    """``1h02m``, ``4m10s``, ``?`` for unknown."""
    if seconds is None:
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    return f"{s // 60}m{s % 60:02d}s"


def cell_line(c: CellProgress) -> str:
    """One cell's line: algorithm and seed, node, phase, steps, success, rate, ETA."""
    success = "-" if c.success is None else f"{100 * c.success:.0f} %"
    rate = "-" if c.rate is None else f"{c.rate:.0f} steps/s"
    again = f" (start {c.starts})" if c.starts > 1 else ""
    episodes = f" {c.episodes:>5}/{c.max_episodes} episodes" if c.max_episodes else ""
    return (
        f"  {c.name:<12} {c.node or '-':<14} {c.phase:<10} {c.steps:>7}/{c.target} steps"
        f"{episodes}  success {success:>5}  {rate:>12}  ETA {duration(c.eta_s)}{again}"
    )


def grid_eta(cells: list[CellProgress], slots: int) -> float | None:
    """Seconds until the grid's training ends at the latest: each cell's steps left to its
    projected end (a queued cell's episodes taken as long as the running cells' on average)
    over the running cells' total rate. A plateau can stop a cell sooner."""
    running = [c for c in cells if c.phase == "training" and c.rate]
    if not running:
        return None
    per_cell = sum(c.rate for c in running) / len(running)
    lengths = [c.episode_steps for c in running if c.episode_steps]
    typical = sum(lengths) / len(lengths) if lengths else None
    left = sum(
        max(0.0, c.projected_steps(typical if c.phase == "queued" else None) - c.steps)
        for c in cells
        if c.phase in ("queued", "training")
    )
    return left / (per_cell * max(1, min(slots, len(cells))))


class Board:
    """Prints the running cells' lines: redrawn in place on a terminal, every ``every`` s if not."""

    def __init__(self, stream: TextIO = sys.stderr, every: float = 30.0, on: bool = True) -> None:
        self.stream, self.every, self.on = stream, every, on
        self.tty = on and stream.isatty()
        self.drawn = 0
        self.last = 0.0

    def show(self, cells: list[CellProgress], done: int, total: int, slots: int) -> None:
        """Draw the lines of the cells that run and one line for the grid."""
        if not self.on or (not self.tty and time.monotonic() - self.last < self.every):
            return
        self.last = time.monotonic()
        running = [c for c in cells if c.phase != "queued"]
        queued = sum(c.phase == "queued" for c in cells)
        lines = [cell_line(c) for c in running]
        lines.append(
            f"grid: {done}/{total} done, {len(running)} running, {queued} queued; "
            f"training ends in about {duration(grid_eta(cells, slots))}"
        )
        self.clear()
        self.stream.write("\n".join(lines) + "\n")
        self.stream.flush()
        self.drawn = len(lines) if self.tty else 0

    def clear(self) -> None:
        """Erase the lines drawn last (on a terminal), so that a message can be printed."""
        if self.drawn:
            self.stream.write(f"\x1b[{self.drawn}F\x1b[J")
            self.stream.flush()
            self.drawn = 0
