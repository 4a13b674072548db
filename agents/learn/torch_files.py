"""Policy and checkpoint files: written atomically, read without running code.

Files hold only tensors and plain data (dicts, lists, tuples, numbers, strings,
booleans, None), so ``torch.load(weights_only=True)`` reads them; anything else
in a file is refused rather than executed. Every problem is a ``FileError`` whose
message is one line naming the file and what is wrong with it, in the file's terms
(empty, truncated, corrupt), not the unpickler's.
"""

from __future__ import annotations

import os
import pickle
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch


class FileError(ValueError):
    """A policy or checkpoint file that is missing, unreadable, or not what was expected."""


def plain(obj: Any) -> Any:
    """``obj`` with numpy scalars and arrays turned into Python numbers and lists."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(plain(v) for v in obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def save_atomic(obj: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """``torch.save`` to a temporary file beside ``path``, fsync it, rename it over ``path``.

    A process killed at any moment, or a node that loses power, leaves either the
    previous file or the new one whole, never a mixture.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            torch.save(plain(obj), fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_dict(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """The dict saved in ``path``; ``what`` ("policy", "checkpoint") names it in errors."""
    path = Path(path)
    if not path.exists():
        raise FileError(f"{path}: no such {what} file")
    if not path.is_file():
        raise FileError(f"{path}: not a file")
    if path.stat().st_size == 0:
        raise FileError(f"{path}: not a {what} file (empty)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch warns of odd pickle protocols in junk
            data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", str(exc))
        if found:
            raise FileError(
                f"{path}: holds Python objects ({found.group(1)}) besides tensors and plain "
                "data; refused, since loading it could run code"
            ) from exc
        raise FileError(f"{path}: not a {what} file (not a torch file)") from exc
    except Exception as exc:  # junk fails inside the unpickler in many ways (IndexError too)
        raise FileError(f"{path}: not a {what} file (truncated or corrupt)") from exc
    if not isinstance(data, dict):
        raise FileError(f"{path}: not a uav-sar-sim {what} file (holds {type(data).__name__})")
    return data
