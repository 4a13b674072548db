"""The project's data files, read one way by the simulator and the agent side alike.

Where the ``missions/`` folder is, how a mission name becomes a file, and a
TOML read whose errors name the file. Both ``uav_sar_sim`` and ``agents`` use
it and it imports neither, so the agent side stays free of the simulator.
"""

from __future__ import annotations

import os
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

MISSIONS_ENV_VAR = "UAV_SAR_MISSIONS"


class ConfigError(ValueError):
    """A configuration file is missing, unreadable, malformed, or has a bad field."""


def missions_dir() -> Path:
    """The folder holding mission, airframe, profile, AHP, reward and algorithm files.

    ``UAV_SAR_MISSIONS`` wins; then the ``missions/`` folder of a source checkout
    or editable install; then the copy a wheel installs under
    ``<prefix>/share/uav-sar-sim/missions``.
    """
    env = os.environ.get(MISSIONS_ENV_VAR)
    if env:
        return Path(env).expanduser()
    here = Path(__file__).resolve().parents[1] / "missions"
    if here.is_dir():
        return here
    return Path(sys.prefix) / "share" / "uav-sar-sim" / "missions"


def resolve(name_or_path: str | os.PathLike[str], subdir: str = "") -> Path:
    """A file given by path, or by bare name (``"e2"``) inside the missions folder."""
    text = os.fspath(name_or_path)
    path = Path(text)
    if path.suffix == ".toml" or os.sep in text or path.exists():
        return path
    base = missions_dir() / subdir if subdir else missions_dir()
    return base / f"{text}.toml"


def _config_error(path: Path, reason: str) -> Exception:
    return ConfigError(f"{path}: {reason}")


def read_toml(
    path: str | os.PathLike[str],
    error: Callable[[Path, str], Exception] = _config_error,
    missing: str = "file not found",
) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed one raises ``error(path, reason)``
    (a ``ConfigError`` "PATH: reason" by default)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(path, missing) from None
    except tomllib.TOMLDecodeError as exc:
        raise error(path, f"not valid TOML: {exc}") from None
    except OSError as exc:
        raise error(path, f"cannot read: {exc}") from None
