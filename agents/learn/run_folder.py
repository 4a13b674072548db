"""A training run's folder: its files, their columns, and whether a folder is this run's.

``agents.learn.train`` writes ``episodes.csv`` and ``eval.csv`` with these columns, keeps
the checkpoint and policy beside them, and asks ``existing_run`` what to resume.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

from agents.learn.torch_files import FileError, load_dict

EPISODE_FIELDS = (
    "episode",
    "step",
    "world_seed",
    "return",
    "length",
    "success",
    "collision",
    "human_failure",
    "flee_events",
    "out_of_area",
    "battery_empty",
    "path_length_m",
    "energy_j",
    "discomfort_events",
    "wall_s",
)
IDENTITY = ("algo", "mission", "seed", "l4_variant")
"""What makes a run that run: a folder resumed with any of these changed is refused."""
RUN_FILES = ("checkpoint.pt", "config.json", "episodes.csv", "eval.csv", "policy.pt")
EVAL_FIELDS = (
    "step",
    "episode",
    "episodes",
    "success_rate",
    "collision_rate",
    "human_failure_rate",
    "mean_return",
    "wall_s",
)


def write_csv_rows(path: Path, fields: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        if new:
            w.writeheader()
        w.writerows(rows)


def truncate_csv(path: Path, keep: int) -> None:
    """Keep the header and the first ``keep`` rows (a resume drops what came after)."""
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows[: keep + 1])


class Board:
    """TensorBoard scalars where the package is installed; silently nothing otherwise."""

    def __init__(self, out: Path) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            self.w = None
        else:
            self.w = SummaryWriter(str(out / "tb"))

    def scalars(self, step: int, **values: float) -> None:
        if self.w is not None:
            for k, v in values.items():
                self.w.add_scalar(k, v, step)

    def close(self) -> None:
        if self.w is not None:
            self.w.close()


def identity_problem(saved: dict[str, Any], wanted: dict[str, Any], where: Path) -> str | None:
    """Why a saved run is not the wanted configuration's run, or None."""
    changed = [k for k in IDENTITY if k in saved and saved[k] != wanted[k]]
    if not changed:
        return None
    was = ", ".join(f"{k} {saved[k]}" for k in changed)
    now = ", ".join(f"{k} {wanted[k]}" for k in changed)
    return (
        f"{where} is a run of {was}, not {now}; choose another --out, or --force to start it afresh"
    )


def existing_run(out: Path, wanted: dict[str, Any], force: bool) -> dict[str, Any] | None:
    """The checkpoint to resume from, or None to start afresh (``force`` clears the folder).

    ``wanted`` is the run's configuration as a dict (``dataclasses.asdict``).
    """
    ckpt_path = out / "checkpoint.pt"
    if force:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(out / "tb", ignore_errors=True)
        return None
    if ckpt_path.exists():
        try:
            ck = load_dict(ckpt_path, "checkpoint")
        except FileError as exc:
            raise FileError(f"{exc}; --force starts the run afresh") from exc
        missing = [k for k in ("train_config", "agent", "buffer", "counters") if k not in ck]
        if missing:
            raise FileError(
                f"{ckpt_path}: not a training checkpoint (no {missing[0]!r}); "
                "--force starts the run afresh"
            )
        problem = identity_problem(ck["train_config"], wanted, ckpt_path)
        if problem:
            raise ValueError(problem)
        return ck
    config = out / "config.json"
    if config.exists():
        try:
            saved = json.loads(config.read_text())["train"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{config}: unreadable run configuration ({exc})") from exc
        problem = identity_problem(saved, wanted, out)
        if problem:
            raise ValueError(problem)
    return None
