"""The project's data files, read one way by the simulator and the agent side alike.

Where the ``missions/`` folder is, how a mission name becomes a file, a TOML read
whose errors name the file, and the checks of what is in it: :class:`Table` (typed
getters, unknown keys refused), :func:`read_table` and :func:`require_numbers` (a
flat table of numbers), and the messages for missing and misspelt keys. Both
``uav_sar_sim`` and ``agents`` use it and it imports neither, so the agent side stays
free of the simulator.
"""

from __future__ import annotations

import difflib
import math
import os
import sys
import tomllib
from collections.abc import Callable, Iterable, Mapping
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


def known_missions(folder: Path | None = None) -> list[str]:
    """The names of the missions in ``folder`` (the missions folder): its TOML files that
    have a ``[mission]`` table."""
    folder = missions_dir() if folder is None else folder
    names = []
    for path in sorted(folder.glob("*.toml")):
        try:
            with open(path, "rb") as fh:
                if isinstance(tomllib.load(fh).get("mission"), dict):
                    names.append(path.stem)
        except (OSError, tomllib.TOMLDecodeError):
            continue
    return names


def read_mission_toml(name_or_path: str | os.PathLike[str]) -> tuple[Path, dict[str, Any]]:
    """A mission file, by name (``"e2"``) or path, parsed; an unknown name lists the known ones."""
    path = resolve(name_or_path)
    missing = "file not found"
    if path.parent == missions_dir() and path.stem == os.fspath(name_or_path):
        known = ", ".join(known_missions(path.parent)) or "none"
        missing = f"no mission {path.stem!r} (the missions in {path.parent}: {known})"
    return path, read_toml(path, missing=missing)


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


def did_you_mean(key: str, unknown: Iterable[str]) -> str:
    """ " (did you mean 'X'?)" when one of ``unknown`` (keys in a file that nothing reads)
    looks like a misspelling of ``key``, else ""."""
    guess = difflib.get_close_matches(key, list(unknown), n=1, cutoff=0.8)
    return f" (did you mean '{guess[0]}'?)" if guess else ""


def missing_key(key: str, unknown: Iterable[str] = ()) -> str:
    """ "missing key 'K'", with ``did_you_mean`` of the ``unknown`` keys."""
    return f"missing key '{key}'{did_you_mean(key, unknown)}"


def misspelt_key(required: Iterable[str], present: Iterable[str], known: Iterable[str]) -> str:
    """The ``missing_key`` message of the first ``required`` key absent from ``present`` that
    an unknown key (``present`` minus ``known``) looks like; "" when there is none.

    A reader asks before it reports unknown keys, so a typo is named as the key it
    was meant to be, not only as an unknown one."""
    present = set(present)
    unknown = sorted(present - set(known))
    for key in required:
        if key not in present and did_you_mean(key, unknown):
            return missing_key(key, unknown)
    return ""


def is_number(value: Any) -> bool:
    """Whether a TOML value is an integer or a float (a boolean is neither here, though
    Python counts it an int)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def read_table(path: Path, name: str, required: bool = True) -> dict[str, Any]:
    """One top-level table of a file (empty when optional and absent)."""
    data = read_toml(path)
    if name not in data:
        if required:
            raise ConfigError(f"{path}: missing table [{name}]")
        return {}
    table = data[name]
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{name}] must be a table")
    return table


def require_numbers(
    path: Path, table: Mapping[str, Any], names: Iterable[str], minimum: float = -math.inf
) -> dict[str, float]:
    """Exactly the named keys, each a finite number >= minimum."""
    names = list(names)
    typo = misspelt_key(names, table, names)
    if typo:
        raise ConfigError(f"{path}: {typo}")
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise ConfigError(f"{path}: unknown key(s): {', '.join(unknown)}")
    out = {}
    for key in names:
        if key not in table:
            raise ConfigError(f"{path}: {missing_key(key)}")
        value = table[key]
        if not is_number(value):
            raise ConfigError(f"{path}: {key}: expected a number, got {value!r}")
        if not math.isfinite(value) or value < minimum:
            raise ConfigError(f"{path}: {key}: {value!r} must be finite and >= {minimum}")
        out[key] = float(value)
    return out


_REQUIRED = object()


class Table:
    """One TOML table with typed getters; unknown keys are reported by ``done()``.

    Every error is a ``ConfigError`` "PATH: [TABLE] KEY: what is wrong".
    """

    def __init__(self, path: Path, data: dict[str, Any], name: str) -> None:
        self.path = path
        self.name = name
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: [{name}] must be a table")
        self._data = data
        self._used: set[str] = set()

    @classmethod
    def root(cls, path: Path, data: dict[str, Any], name: str, required: bool = True) -> Table:
        """A top-level table of the file; an empty one if optional and absent."""
        if name not in data:
            if required:
                raise ConfigError(f"{path}: missing table [{name}]")
            return cls(path, {}, name)
        return cls(path, data[name], name)

    def _where(self, key: str) -> str:
        return f"{self.path}: [{self.name}] {key}"

    def _get(self, key: str, default: Any) -> Any:
        self._used.add(key)
        if key in self._data:
            return self._data[key]
        if default is _REQUIRED:
            hint = did_you_mean(key, (k for k in self._data if k not in self._used))
            raise ConfigError(f"{self._where(key)}: missing{hint}")
        return default

    def raw(self, key: str) -> Any:
        """A required value of any type, for fields checked by the caller."""
        return self._get(key, _REQUIRED)

    def number(
        self,
        key: str,
        default: Any = None,
        *,
        lo: float = -math.inf,
        hi: float = math.inf,
        lo_open: bool = False,
    ) -> float:
        """A finite float (ints accepted) within [lo, hi] (or (lo, hi] with lo_open)."""
        value = self._get(key, _REQUIRED if default is None else default)
        if not is_number(value):
            raise ConfigError(f"{self._where(key)}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{self._where(key)}: must be finite, got {value!r}")
        if value < lo or value > hi or (lo_open and value == lo):
            low = "(" if lo_open else "["
            raise ConfigError(f"{self._where(key)}: {value!r} outside {low}{lo}, {hi}]")
        return value

    def integer(self, key: str, default: Any = None, *, lo: int = 0, hi: int = 2**31) -> int:
        """An integer within [lo, hi]."""
        value = self._get(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self._where(key)}: expected an integer, got {value!r}")
        if value < lo or value > hi:
            raise ConfigError(f"{self._where(key)}: {value} outside [{lo}, {hi}]")
        return value

    def boolean(self, key: str, default: Any = None) -> bool:
        """A true or false."""
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, bool):
            raise ConfigError(f"{self._where(key)}: expected true or false, got {value!r}")
        return value

    def string(self, key: str, default: Any = None, *, choices: tuple[str, ...] = ()) -> str:
        """A string, one of ``choices`` when they are given."""
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, str):
            raise ConfigError(f"{self._where(key)}: expected a string, got {value!r}")
        if choices and value not in choices:
            raise ConfigError(f"{self._where(key)}: {value!r} is not one of {list(choices)}")
        return value

    def numbers(
        self, key: str, length: int, default: Any = None, *, lo: float = -math.inf
    ) -> tuple[float, ...]:
        """A fixed-length list of finite numbers, each at least ``lo``."""
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, list) or len(value) != length:
            raise ConfigError(f"{self._where(key)}: expected a list of {length} numbers")
        out = []
        for item in value:
            if not is_number(item):
                raise ConfigError(f"{self._where(key)}: {item!r} is not a number")
            if not math.isfinite(item) or item < lo:
                raise ConfigError(f"{self._where(key)}: {item!r} must be finite and >= {lo}")
            out.append(float(item))
        return tuple(out)

    def interval(self, key: str, default: Any = None, *, lo: float = 0.0) -> tuple[float, float]:
        """A [low, high] pair with lo <= low <= high."""
        a, b = self.numbers(key, 2, default, lo=lo)
        if a > b:
            raise ConfigError(f"{self._where(key)}: low {a} is above high {b}")
        return a, b

    def done(self) -> None:
        """Refuse keys nobody asked for: a typo must not be silently ignored."""
        unknown = sorted(set(self._data) - self._used)
        if unknown:
            raise ConfigError(f"{self.path}: [{self.name}] unknown key(s): {', '.join(unknown)}")
