"""Algorithm hyperparameters as data: find `missions/`, load `algorithms.toml` into a frozen config.

Each table of `algorithms.toml` is one named algorithm (`ddpg`, `td3`, `ahp_td3`, `td3_ahp`,
`td3_ser`). A table may name another as `base` and list only the fields it changes. Every
error names the file, the table and the offending field, so a typo fails loudly at start-up
rather than silently training with a default.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sar_common.config import (
    MISSIONS_ENV_VAR,
    ConfigError,
    is_number,
    missing_key,
    missions_dir,
    misspelt_key,
    read_toml,
)

ALGORITHMS_FILE = "algorithms.toml"
ACTIVATIONS = ("relu", "tanh", "elu")
OUTPUT_ACTIVATIONS = ("tanh",)


@dataclass(frozen=True)
class AlgorithmConfig:
    """Hyperparameters of one off-policy actor-critic configuration (TD3 family).

    DDPG is `n_critics=1, target_policy_smoothing=False, policy_update_frequency=1`.
    `ahp` is read by the environment (AHP-weighted reward); `ser` by the agent.
    """

    name: str
    actor_lr: float
    critic_lr: float
    gamma: float
    tau: float
    batch_size: int
    buffer_size: int
    hidden_sizes: tuple[int, ...]
    activation: str
    output_activation: str
    policy_noise: float
    noise_clip: float
    exploration_noise: float
    policy_update_frequency: int
    n_critics: int
    target_policy_smoothing: bool
    learning_starts: int
    ahp: bool
    ser: bool

    def to_dict(self) -> dict[str, Any]:
        """Plain-data view (lists, not tuples), e.g. for checkpoints and logs."""
        d = dataclasses.asdict(self)
        d["hidden_sizes"] = list(self.hidden_sizes)
        return d


_FIELDS = {f.name: f for f in dataclasses.fields(AlgorithmConfig) if f.name != "name"}
_TYPES: dict[str, type] = {
    name: typing.get_origin(hint) or hint
    for name, hint in typing.get_type_hints(AlgorithmConfig).items()
    if name != "name"
}
"""Each field's type as its annotation says (``tuple`` for ``hidden_sizes``)."""


def _coerce(where: str, key: str, value: Any) -> Any:
    """Check one field's type (ints are accepted for floats, bools never for numbers)."""
    want = _TYPES[key]
    bad = ConfigError(
        f"{where}: field '{key}' must be {want.__name__}, got {type(value).__name__} {value!r}"
    )
    if want is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if want is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if want is float:
        if not is_number(value):
            raise bad
        return float(value)
    if want is str:
        if not isinstance(value, str):
            raise bad
        return value
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where}: field '{key}' must be a non-empty list of ints, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ConfigError(
                f"{where}: field '{key}' must be a list of positive ints, got {value!r}"
            )
    return tuple(value)


def _check_ranges(where: str, v: dict[str, Any]) -> None:
    """Reject values that are well-typed but meaningless."""

    def need(ok: bool, key: str, rule: str) -> None:
        if not ok:
            raise ConfigError(f"{where}: field '{key}' = {v[key]!r} must be {rule}")

    for key in ("actor_lr", "critic_lr", "batch_size", "buffer_size", "policy_update_frequency"):
        need(v[key] > 0, key, "> 0")
    need(0.0 <= v["gamma"] <= 1.0, "gamma", "in [0, 1]")
    need(0.0 < v["tau"] <= 1.0, "tau", "in (0, 1]")
    for key in ("policy_noise", "noise_clip", "exploration_noise", "learning_starts"):
        need(v[key] >= 0, key, ">= 0")
    need(v["n_critics"] in (1, 2), "n_critics", "1 or 2")
    need(v["activation"] in ACTIVATIONS, "activation", f"one of {ACTIVATIONS}")
    need(
        v["output_activation"] in OUTPUT_ACTIVATIONS,
        "output_activation",
        f"one of {OUTPUT_ACTIVATIONS}",
    )
    need(v["batch_size"] <= v["buffer_size"], "batch_size", "<= buffer_size")


def _resolve(path: Path, tables: dict[str, Any], name: str, seen: tuple[str, ...]) -> dict:
    """Merge a table over its `base` chain, child fields winning."""
    if name not in tables:
        where = f"{path}: [{seen[-1]}] field 'base'" if seen else f"{path}"
        raise ConfigError(f"{where}: no table [{name}]; tables: {sorted(tables)}")
    if name in seen:
        raise ConfigError(f"{path}: [{name}] field 'base': cycle {' -> '.join((*seen, name))}")
    table = tables[name]
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{name}] is not a table")
    base = table.get("base")
    merged: dict[str, Any] = {}
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"{path}: [{name}] field 'base' must be a table name, got {base!r}")
        merged = _resolve(path, tables, base, (*seen, name))
    merged.update({k: val for k, val in table.items() if k != "base"})
    return merged


def load_algorithm_config(name: str, path: str | os.PathLike | None = None) -> AlgorithmConfig:
    """Load the algorithm table `name` from `path` (default `missions_dir()/algorithms.toml`).

    Raises ConfigError naming the file and field for an unknown table, an unknown, missing or
    mistyped field, or an out-of-range value.
    """
    file = Path(path) if path is not None else missions_dir() / ALGORITHMS_FILE
    tables = read_toml(file, missing=f"file not found (set {MISSIONS_ENV_VAR}?)")
    raw = _resolve(file, tables, name, ())
    where = f"{file}: [{name}]"
    typo = misspelt_key(_FIELDS, raw, _FIELDS)
    if typo:
        raise ConfigError(f"{where}: {typo}")
    unknown = sorted(set(raw) - set(_FIELDS))
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}' (known: {sorted(_FIELDS)})")
    missing = sorted(set(_FIELDS) - set(raw))
    if missing:
        raise ConfigError(f"{where}: {missing_key(missing[0])}")
    values = {k: _coerce(where, k, raw[k]) for k in _FIELDS}
    _check_ranges(where, values)
    return AlgorithmConfig(name=name, **values)
