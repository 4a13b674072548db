"""AHP reward weights: pairwise comparison matrices -> per-category criterion weights.

The reward (eq. 2 of the paper) weighs four criteria, in this order: time efficiency, energy
efficiency, obstacle avoidance and human preference. Which weights apply depends on the
state's category (section III-B-2):

    l1  far from survivor and obstacle        l3  near survivor, far from obstacle
    l2  near obstacle and near survivor       l4  near obstacle, far from survivor

Each category has a Saaty pairwise comparison matrix in ``missions/ahp.toml``; its weights
are the principal (Perron) eigenvector, and a matrix whose consistency ratio (CR) is 0.1 or
more is refused unless the file overrides the limit for it with a stated reason. Two
matrices are kept for l4 (see ``docs/AHP.md``): ``l4`` reproduces Table I but needs a CR
override, ``l4_consistent`` is the consistent matrix closest to it.

File format: a top-level ``criteria`` list (the order above), a ``[categories]`` table with
the near/far thresholds, and one table per matrix (``l1``, ``l2``, ``l3``, ``l4``,
``l4_consistent``) holding either ``upper`` (the upper triangle by rows,
``[[a12, a13, a14], [a23, a24], [a34]]``, reciprocals filled in) or ``matrix`` (all four
rows). Entries are integers 1..9 or strings ``"1/2"`` .. ``"1/9"``; a number within 0.5% of a
scale value (``0.333``) is read as that value. Optional ``cr_limit`` and
``cr_override_reason`` raise the CR limit of one matrix.

Run ``uav-sar-agent ahp`` (or ``python -m agents.env.ahp_report``) to print the weight
table beside the paper's Table I.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from sar_common.config import ConfigError, is_number, missions_dir, misspelt_key, read_toml

CRITERIA = ("time_efficiency", "energy_efficiency", "obstacle_avoidance", "human_preference")
CATEGORIES = ("l1", "l2", "l3", "l4")
CATEGORY_MEANING = {
    "l1": "far from survivor and obstacle",
    "l2": "near obstacle and near survivor",
    "l3": "near survivor, far from obstacle",
    "l4": "near obstacle, far from survivor",
}
L4_VARIANTS = {"table1": "l4", "consistent": "l4_consistent"}
MATRIX_TABLES = ("l1", "l2", "l3", "l4", "l4_consistent")
AHP_FILE = "ahp.toml"

PAPER_TABLE1 = {
    "l1": (0.417, 0.417, 0.083, 0.083),
    "l2": (0.083, 0.083, 0.417, 0.417),
    "l3": (0.136, 0.191, 0.042, 0.631),
    "l4": (0.103, 0.137, 0.724, 0.035),
}
"""Table I of the paper as printed (category -> weights in ``CRITERIA`` order)."""

RANDOM_INDEX = {
    1: 0.0,
    2: 0.0,
    3: 0.58,
    4: 0.90,
    5: 1.12,
    6: 1.24,
    7: 1.32,
    8: 1.41,
    9: 1.45,
    10: 1.49,
}
"""Saaty's random consistency index RI by matrix order n."""

CR_LIMIT = 0.1
SAATY_SCALE = tuple(Fraction(1, k) for k in range(9, 1, -1)) + tuple(
    Fraction(k) for k in range(1, 10)
)
SCALE_RTOL = 0.005
RECIPROCAL_RTOL = 0.01
_MATRIX_KEYS = {"upper", "matrix", "cr_limit", "cr_override_reason"}
_CATEGORY_KEYS = {"obstacle_near_m", "survivor_near_m"}
_TOP_KEYS = {"criteria", "categories", *MATRIX_TABLES}


class AHPError(ConfigError):
    """An AHP file or matrix is missing, malformed, off Saaty's scale or too inconsistent."""


@dataclass(frozen=True)
class CategoryThresholds:
    """Distances below which an obstacle or the survivor counts as near (metres)."""

    obstacle_near_m: float
    survivor_near_m: float

    def __post_init__(self) -> None:
        for name in ("obstacle_near_m", "survivor_near_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"{name} must be a positive finite number of metres, got {value!r}"
                )


def categorize(
    min_obstacle_m: float | np.ndarray,
    survivor_range_m: float | np.ndarray,
    thresholds: CategoryThresholds,
) -> int | np.ndarray:
    """State category 0..3 for l1..l4 from the nearest-obstacle and survivor distances.

    A distance strictly below its threshold is near, so a reading exactly at the threshold is
    far (the paper's obstacle term acts for d_n < 20). A lidar reports its maximum range on a
    beam that sees nothing, which reads as far as long as that range is not below
    ``obstacle_near_m``. Scalars give an ``int``; arrays (broadcast together) give an integer
    array of labels, for labelling whole batches.
    """
    if type(min_obstacle_m) is float and type(survivor_range_m) is float:
        # one state, as every environment step asks: the same rule without numpy
        if math.isnan(min_obstacle_m) or math.isnan(survivor_range_m):
            raise ValueError("categorize: distances must not be NaN")
        if min_obstacle_m < thresholds.obstacle_near_m:
            return 1 if survivor_range_m < thresholds.survivor_near_m else 3
        return 2 if survivor_range_m < thresholds.survivor_near_m else 0
    obstacle = np.asarray(min_obstacle_m, dtype=float)
    survivor = np.asarray(survivor_range_m, dtype=float)
    if np.isnan(obstacle).any() or np.isnan(survivor).any():
        raise ValueError("categorize: distances must not be NaN")
    near_obstacle = obstacle < thresholds.obstacle_near_m
    near_survivor = survivor < thresholds.survivor_near_m
    label = np.where(near_obstacle, np.where(near_survivor, 1, 3), np.where(near_survivor, 2, 0))
    if label.ndim == 0:
        return int(label)
    return label


def perron_weights(matrix: np.ndarray | Sequence[Sequence[float]]) -> tuple[np.ndarray, float]:
    """Principal (Perron) eigenvector normalised to sum 1, and the principal eigenvalue.

    For a positive matrix the Perron root is real, simple and largest, with a positive
    eigenvector: these are the AHP priorities and lambda_max.
    """
    a = np.asarray(matrix, dtype=float)
    values, vectors = np.linalg.eig(a)
    k = int(np.argmax(values.real))
    vector = np.abs(vectors[:, k].real)
    return vector / vector.sum(), float(values[k].real)


def consistency(lambda_max: float, n: int) -> tuple[float, float]:
    """Consistency index CI = (lambda_max - n) / (n - 1) and ratio CR = CI / RI(n).

    For n <= 2 every reciprocal matrix is consistent and both are 0.
    """
    if n not in RANDOM_INDEX:
        raise ValueError(f"no random index for matrices of order {n} (known: 1..10)")
    if n <= 2:
        return 0.0, 0.0
    ci = max(0.0, (lambda_max - n) / (n - 1))
    return ci, ci / RANDOM_INDEX[n]


@dataclass(frozen=True, eq=False)
class PairwiseMatrix:
    """One validated comparison matrix with its weights and consistency."""

    name: str
    matrix: np.ndarray
    weights: np.ndarray
    lambda_max: float
    ci: float
    cr: float
    cr_limit: float
    cr_override_reason: str | None

    @property
    def override_used(self) -> bool:
        """True when the matrix is accepted only because its table raised the CR limit."""
        return self.cr >= CR_LIMIT

    def upper_text(self) -> list[str]:
        """The upper triangle (a12, a13, a14, a23, a24, a34) as Saaty values ``"1/3"``, ``"5"``."""
        n = len(self.matrix)
        return [_scale_text(self.matrix[i, j]) for i in range(n) for j in range(i + 1, n)]


@dataclass(frozen=True, eq=False)
class AHPFile:
    """Every matrix of an AHP file, validated, and the category thresholds it sets."""

    path: Path
    matrices: dict[str, PairwiseMatrix]
    thresholds: CategoryThresholds


@dataclass(frozen=True, eq=False)
class AHPWeights:
    """The reward weight table: ``table[category, criterion]`` for l1..l4 x ``CRITERIA``.

    ``cr``, ``lambda_max`` and ``override_used`` are per category; ``l4_variant`` says which
    l4 matrix filled the last row.
    """

    table: np.ndarray
    cr: tuple[float, float, float, float]
    lambda_max: tuple[float, float, float, float]
    override_used: tuple[bool, bool, bool, bool]
    l4_variant: str
    thresholds: CategoryThresholds
    source: Path

    def weights(self, label: int | np.ndarray) -> np.ndarray:
        """Weights for a category label 0..3, or a (..., 4) array for an array of labels."""
        return self.table[label]

    def categorize(
        self, min_obstacle_m: float | np.ndarray, survivor_range_m: float | np.ndarray
    ) -> int | np.ndarray:
        """``categorize`` with this file's thresholds."""
        return categorize(min_obstacle_m, survivor_range_m, self.thresholds)


def _scale_text(value: float) -> str:
    fraction = Fraction(value).limit_denominator(9)
    if fraction.denominator == 1:
        return str(fraction.numerator)
    return f"{fraction.numerator}/{fraction.denominator}"


def _entry(raw: Any, where: str) -> float:
    """One matrix entry as a float on Saaty's scale, or an AHPError saying why not."""
    if isinstance(raw, bool) or not isinstance(raw, int | float | str):
        raise AHPError(f'{where}: expected a number or a string like "1/3", got {raw!r}')
    try:
        value = float(Fraction(raw.strip())) if isinstance(raw, str) else float(raw)
    except (ValueError, ZeroDivisionError):
        raise AHPError(f'{where}: {raw!r} is not a number or a fraction like "1/3"') from None
    if not (math.isfinite(value) and value > 0):
        raise AHPError(f"{where}: {raw!r} is not positive")
    for scale in SAATY_SCALE:
        if abs(value - float(scale)) <= SCALE_RTOL * float(scale):
            return float(scale)
    raise AHPError(f"{where}: {raw!r} is not on Saaty's scale (1..9 or 1/2..1/9)")


def _rows(raw: Any, lengths: Sequence[int], where: str, form: str) -> list[list[Any]]:
    if not isinstance(raw, list) or len(raw) != len(lengths):
        got = f"{len(raw)} rows" if isinstance(raw, list) else repr(raw)
        raise AHPError(f"{where}: expected {form} ({len(lengths)} rows), got {got}")
    for i, (row, length) in enumerate(zip(raw, lengths, strict=True)):
        if not isinstance(row, list) or len(row) != length:
            got = f"{len(row)} entries" if isinstance(row, list) else repr(row)
            raise AHPError(f"{where}: row {i + 1} must have {length} entries, got {got}")
    return raw


def _pair(i: int, j: int) -> str:
    return f"a{i + 1}{j + 1} ({CRITERIA[i]} vs {CRITERIA[j]})"


def _matrix_from_table(table: dict[str, Any], where: str) -> np.ndarray:
    """The full reciprocal matrix from ``upper`` or ``matrix``, checked entry by entry."""
    n = len(CRITERIA)
    has_upper, has_full = "upper" in table, "matrix" in table
    if has_upper == has_full:
        raise AHPError(f"{where}: give exactly one of 'upper' or 'matrix'")
    a = np.ones((n, n))
    if has_upper:
        form = "upper = [[a12, a13, a14], [a23, a24], [a34]]"
        rows = _rows(table["upper"], [n - 1 - i for i in range(n - 1)], f"{where} upper", form)
        for i, row in enumerate(rows):
            for k, raw in enumerate(row):
                j = i + 1 + k
                a[i, j] = _entry(raw, f"{where} upper {_pair(i, j)}")
                a[j, i] = 1.0 / a[i, j]
        return a
    rows = _rows(table["matrix"], [n] * n, f"{where} matrix", f"a {n}x{n} matrix")
    raw_values = np.ones((n, n))
    for i, row in enumerate(rows):
        for j, raw in enumerate(row):
            a[i, j] = _entry(raw, f"{where} matrix {_pair(i, j)}")
            raw_values[i, j] = float(Fraction(raw)) if isinstance(raw, str) else float(raw)
    for i in range(n):
        if a[i, i] != 1.0:
            raise AHPError(
                f"{where} matrix: diagonal a{i + 1}{i + 1} must be 1, got {rows[i][i]!r}"
            )
        for j in range(i + 1, n):
            if abs(raw_values[i, j] * raw_values[j, i] - 1.0) > RECIPROCAL_RTOL:
                raise AHPError(
                    f"{where} matrix: not reciprocal: {_pair(i, j)} = {rows[i][j]!r} but "
                    f"a{j + 1}{i + 1} = {rows[j][i]!r} (expected {_scale_text(1.0 / a[i, j])})"
                )
    return a


def _analyse(name: str, table: Any, path: Path) -> PairwiseMatrix:
    where = f"{path}: [{name}]"
    if not isinstance(table, dict):
        raise AHPError(f"{where}: must be a table")
    unknown = sorted(set(table) - _MATRIX_KEYS)
    if unknown:
        raise AHPError(f"{where}: unknown field(s) {', '.join(unknown)}")
    matrix = _matrix_from_table(table, where)
    limit: Any = table.get("cr_limit", CR_LIMIT)
    reason: Any = table.get("cr_override_reason")
    if not is_number(limit) or not 0 < limit < 1:
        raise AHPError(f"{where} cr_limit: must be a number between 0 and 1, got {limit!r}")
    if reason is not None and (not isinstance(reason, str) or not reason.strip()):
        raise AHPError(f"{where} cr_override_reason: must be a non-empty string")
    if limit > CR_LIMIT and reason is None:
        raise AHPError(
            f"{where} cr_limit: raising the limit above {CR_LIMIT} needs cr_override_reason"
        )
    if reason is not None and "cr_limit" not in table:
        raise AHPError(f"{where} cr_override_reason: given without cr_limit")
    weights, lambda_max = perron_weights(matrix)
    ci, cr = consistency(lambda_max, len(matrix))
    if cr >= limit:
        how = (
            f"add to [{name}] `cr_limit = {math.floor(cr * 100) / 100 + 0.01:.2f}` (above its CR) "
            'and `cr_override_reason = "why this inconsistency is accepted"`'
        )
        raise AHPError(
            f"{where}: consistency ratio CR = {cr:.4f} is not below the limit {limit:g}; the "
            f"judgements are too inconsistent. Revise the matrix, or to accept it explicitly {how}"
        )
    matrix.setflags(write=False)
    weights.setflags(write=False)
    return PairwiseMatrix(name, matrix, weights, lambda_max, ci, cr, float(limit), reason)


def _thresholds(table: Any, path: Path) -> CategoryThresholds:
    where = f"{path}: [categories]"
    if not isinstance(table, dict):
        raise AHPError(f"{where}: must be a table")
    typo = misspelt_key(sorted(_CATEGORY_KEYS), table, _CATEGORY_KEYS)
    if typo:
        raise AHPError(f"{where}: {typo}")
    unknown = sorted(set(table) - _CATEGORY_KEYS)
    if unknown:
        raise AHPError(f"{where}: unknown field(s) {', '.join(unknown)}")
    values = {}
    for key in sorted(_CATEGORY_KEYS):
        if key not in table:
            raise AHPError(f"{where}: missing field {key}")
        value = table[key]
        if not (is_number(value) and math.isfinite(value) and value > 0):
            raise AHPError(f"{where} {key}: must be a positive number of metres, got {value!r}")
        values[key] = float(value)
    return CategoryThresholds(**values)


def read_ahp_file(path: str | os.PathLike[str]) -> AHPFile:
    """Read and validate every matrix and the thresholds of an AHP TOML file."""
    path = Path(path)
    data = read_toml(path, lambda p, reason: AHPError(f"{p}: {reason}"), "AHP file not found")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise AHPError(f"{path}: unknown table(s) or field(s) {', '.join(unknown)}")
    if data.get("criteria") != list(CRITERIA):
        raise AHPError(
            f"{path}: criteria: must be {list(CRITERIA)} (the matrix order), "
            f"got {data.get('criteria')!r}"
        )
    for name in ("categories", *MATRIX_TABLES):
        if name not in data:
            raise AHPError(f"{path}: missing table [{name}]")
    matrices = {name: _analyse(name, data[name], path) for name in MATRIX_TABLES}
    return AHPFile(path, matrices, _thresholds(data["categories"], path))


def load_ahp(path: str | os.PathLike[str] | None = None, l4_variant: str = "table1") -> AHPWeights:
    """The reward weight table from an AHP file (default ``<missions>/ahp.toml``).

    ``l4_variant="table1"`` uses the matrix reproducing the paper's l4 weights (accepted by
    an explicit CR override); ``"consistent"`` uses the consistent matrix closest to them.
    """
    if l4_variant not in L4_VARIANTS:
        raise AHPError(f"l4_variant must be one of {sorted(L4_VARIANTS)}, got {l4_variant!r}")
    ahp = read_ahp_file(missions_dir() / AHP_FILE if path is None else path)
    rows = [ahp.matrices[name] for name in ("l1", "l2", "l3", L4_VARIANTS[l4_variant])]
    table = np.array([m.weights for m in rows])
    table.setflags(write=False)
    return AHPWeights(
        table=table,
        cr=tuple(m.cr for m in rows),
        lambda_max=tuple(m.lambda_max for m in rows),
        override_used=tuple(m.override_used for m in rows),
        l4_variant=l4_variant,
        thresholds=ahp.thresholds,
        source=ahp.path,
    )
