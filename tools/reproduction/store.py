"""Files, provenance, and where result files may be written.

Result tools write to a folder the user names (``out/...`` by default, not committed).
Writing into the repository's ``results/`` (the shipped results) takes an explicit
``--write-results``, and even then a write that would drop something the folder
holds (a cell, a section of a report, a profile) is refused unless ``--force``, with
the list of what would be lost. Paths written into results are relative to the
repository.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import math
import os
import subprocess
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.cli import ALGORITHMS
from agents.learn.torch_files import fsync_dir

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
MISSIONS = ("e1", "e2", "e3")
PROFILES = ("survey", "A", "B", "C", "D1", "D2", "paper")
DEFAULT_RUNS = Path("runs") / "reproduce"
DEFAULT_OUT = Path("out") / "reproduce"
SHIPPED = RESULTS / "reproduce"
NAMES = {
    "ddpg": "DDPG",
    "td3": "TD3",
    "ahp_td3": "AHP-TD3",
    "td3_ahp": "TD3 + AHP reward",
    "td3_ser": "TD3 + SER",
}


def cell_name(algo: str, seed: int) -> str:
    """A cell's name: ``ALGO_sSEED``."""
    return f"{algo}_s{seed}"


def algo_order(algos: Iterable[str]) -> list[str]:
    """The algorithms in the command line's order, unknown ones after, sorted."""
    algos = set(algos)
    known = [a for a in ALGORITHMS if a in algos]
    return known + sorted(algos - set(ALGORITHMS))


def git_info() -> dict[str, Any]:
    """HEAD commit, whether tracked files differ from it, which do, and a hash of the diff."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True, timeout=30
        ).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        diff = git("diff", "HEAD")
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    info: dict[str, Any] = {"commit": commit, "dirty": bool(diff)}
    if diff:
        info["diff_sha256"] = hashlib.sha256(diff.encode()).hexdigest()
        info["changed"] = git("diff", "HEAD", "--name-only").split()
    return info


def plain(x: Any) -> Any:
    """JSON-safe copy: non-finite floats become null, numpy scalars Python numbers."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [plain(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(path: Path, data: Any) -> None:
    """Write atomically (a temporary file, fsync, then a rename)."""
    write_text(path, json.dumps(plain(data), indent=2) + "\n")


def write_text(path: Path, text: str) -> None:
    """Write atomically (a temporary file, fsync, then a rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def counted(n: int, noun: str) -> str:
    """``1 seed``, ``3 seeds``: a count and its noun, plural unless one."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def md_row(cells: Iterable[str]) -> str:
    """One row of a Markdown table."""
    return "| " + " | ".join(cells) + " |"


def md_table(head: Sequence[str], align: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A Markdown table's lines: its head, the alignment row (``---``, ``---:``) and its rows."""
    return [md_row(head), "|" + "|".join(align) + "|", *(md_row(r) for r in rows)]


def read_json(path: Path) -> dict[str, Any] | None:
    """The file's JSON object, or None when it is missing or unreadable."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def now() -> str:
    """The current UTC time, to the second (ISO 8601)."""
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def num(v: Any) -> float:
    """A float, NaN for None."""
    return math.nan if v is None else float(v)


def display_path(path: Path | str) -> str:
    """A path relative to the repository when it lies inside it (results stay portable)."""
    full = Path(path).resolve()
    try:
        return str(full.relative_to(ROOT))
    except ValueError:
        return str(full)


def portable_path(path: Path | str) -> str:
    """A path relative to the repository when inside it, else its folder's name and its
    own (a run folder's place on the machine that made it says nothing elsewhere)."""
    shown = display_path(path)
    if not Path(shown).is_absolute():
        return shown
    return f"{Path(path).parent.name}/{Path(path).name}"


def resolve(path: Path | str) -> Path:
    """A path as given, or relative to the repository when recorded relative."""
    p = Path(path)
    return p if p.is_absolute() else ROOT / p


def run_dir(cell: dict[str, Any], runs: Path) -> Path:
    """A cell's training run: the folder it recorded if it exists, else RUNS/ALGO_sSEED."""
    recorded = cell.get("run_dir")
    if recorded and resolve(recorded).is_dir():
        return resolve(recorded)
    return runs / cell_name(cell["algo"], int(cell["seed"]))


@dataclass(frozen=True)
class RunFiles:
    """Where a report finds a cell's training files: its run folder, else the copy
    committed beside its record (``episodes.csv`` as ``episodes_ALGO_sSEED.csv``,
    ``policy.pt`` as ``policy_ALGO_sSEED.pt``), so a fresh clone draws the figures."""

    runs: Path
    cells_dir: Path

    def path(self, cell: dict[str, Any], filename: str) -> Path:
        """The run folder's ``filename`` if it exists, else the committed copy's path."""
        live = run_dir(cell, self.runs) / filename
        if live.exists():
            return live
        stem, _, ext = filename.rpartition(".")
        return self.cells_dir / f"{stem}_{cell_name(cell['algo'], int(cell['seed']))}.{ext}"


def inside_results(path: Path) -> bool:
    """Whether ``path`` is the repository's ``results/`` or lies in it."""
    return path.resolve().is_relative_to(RESULTS.resolve())


def check_out(out: Path, write_results: bool) -> None:
    """ValueError unless ``out`` is outside ``results/`` or ``write_results`` allows it."""
    if inside_results(out) and not write_results:
        raise ValueError(
            f"{display_path(out)} is in results/ (the shipped results); choose another "
            "--out, or pass --write-results to replace them"
        )


def _empty(v: Any) -> bool:
    return v is None or v == {} or v == []


def dropped(old: Any, new: Any, depth: int, where: str = "") -> list[str]:
    """Keys of ``old`` (down to ``depth`` levels of dicts) that ``new`` lacks or leaves empty."""
    if not isinstance(old, dict) or depth < 0:
        return []
    lost = []
    for key, value in old.items():
        name = f"{where}.{key}" if where else str(key)
        theirs = new.get(key) if isinstance(new, dict) else None
        if _empty(value):
            continue
        if _empty(theirs):
            lost.append(name)
        elif depth > 0:
            lost += dropped(value, theirs, depth - 1, name)
    return lost


def refuse_losses(path: Path, lost: list[str], force: bool) -> None:
    """ValueError naming what writing ``path`` would drop from the shipped results."""
    if lost and not force and inside_results(path):
        shown = ", ".join(lost[:8]) + (f" and {len(lost) - 8} more" if len(lost) > 8 else "")
        raise ValueError(
            f"writing {display_path(path)} would drop {shown}, which it holds now; "
            "--force writes it anyway"
        )


def markdown_sections(text: str) -> list[str]:
    """The ``## `` headings of a Markdown text."""
    return [line[3:].strip() for line in text.splitlines() if line.startswith("## ")]


def dropped_sections(path: Path, new_text: str) -> list[str]:
    """Headings of the Markdown file at ``path`` that ``new_text`` no longer has."""
    if not path.exists():
        return []
    new = set(markdown_sections(new_text))
    return [f"section '{h}'" for h in markdown_sections(path.read_text()) if h not in new]
