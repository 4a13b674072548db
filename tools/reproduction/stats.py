"""Confidence intervals: Student t over seeds, the two-stage bootstrap over seeds and
episodes; trailing means."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

# Two-sided 95 % Student t quantiles t(0.975, df) for df = 1 .. 30.
T975 = (
    12.7062047362, 4.3026527297, 3.1824463053, 2.7764451052, 2.5705818356,
    2.4469118511, 2.3646242516, 2.3060041352, 2.2621571628, 2.2281388520,
    2.2009851601, 2.1788128297, 2.1603686565, 2.1447866879, 2.1314495456,
    2.1199052992, 2.1098155778, 2.1009220402, 2.0930240544, 2.0859634473,
    2.0796138447, 2.0738730679, 2.0686576104, 2.0638985616, 2.0595385528,
    2.0555294386, 2.0518305165, 2.0484071418, 2.0452296421, 2.0422724563,
)  # fmt: skip
Z975 = 1.959963984540054
BOOTSTRAP_DRAWS = 10_000
BOOTSTRAP_SEED = 20_240_607
"""Fixed, so that a report made twice from the same cells is the same byte for byte."""
_CHUNK_VALUES = (
    1 << 16
)  # resampled values per chunk of replicates (memory and cache, not the result)


def t_quantile_975(df: int) -> float:
    """t(0.975, df): tabulated up to 30, Cornish-Fisher expansion beyond (error < 1e-5)."""
    if df < 1:
        raise ValueError(f"degrees of freedom must be at least 1, got {df}")
    if df <= len(T975):
        return T975[df - 1]
    z = Z975
    g1 = (z**3 + z) / 4.0
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96.0
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384.0
    return z + g1 / df + g2 / df**2 + g3 / df**3


def mean_ci(values: Iterable[float | None]) -> tuple[float, float, int]:
    """Mean, 95 % confidence half-width (Student t) and n of the finite values.

    The half-width is NaN for fewer than two values; the mean is NaN for none.
    """
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = len(x)
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(x[0]), math.nan, 1
    half = t_quantile_975(n - 1) * float(np.std(x, ddof=1)) / math.sqrt(n)
    return float(x.mean()), half, n


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` values (fewer at the start)."""
    x = np.asarray(x, dtype=float)
    c = np.concatenate(([0.0], np.cumsum(x)))
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


def fmt(mean: float, half: float, scale: float) -> str:
    """``mean ± half`` scaled, to one decimal; ``–`` for no mean, no ``±`` for no half-width."""
    if not math.isfinite(mean):
        return "–"
    if not math.isfinite(half):
        return f"{scale * mean:.1f}"
    return f"{scale * mean:.1f} ± {scale * half:.1f}"


def fmt_interval(mean: float, low: float, high: float, scale: float, signed: bool = False) -> str:
    """``mean [low, high]`` scaled, to one decimal (with a sign when ``signed``); ``–`` for no
    mean, the mean alone for no interval."""
    if not math.isfinite(mean):
        return "–"
    f = "{:+.1f}" if signed else "{:.1f}"

    def show(x: float) -> str:
        # a value that rounds to zero prints as zero, never as "-0.0"
        return f.format(round(scale * x, 1) + 0.0)

    text = show(mean)
    if not (math.isfinite(low) and math.isfinite(high)):
        return text
    return f"{text} [{show(low)}, {show(high)}]"


def _streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Separate generators for the seed stage and the episode stage, so that the episode
    draws do not depend on how many seeds there are."""
    first, second = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(first), np.random.default_rng(second)


def _as_columns(values: np.ndarray) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if x.ndim not in (1, 2) or len(x) == 0:
        raise ValueError(f"expected a non-empty 1-D or 2-D array of episodes, got shape {x.shape}")
    return x[:, None] if x.ndim == 1 else x


def two_stage_mean(groups: Sequence[np.ndarray]) -> np.ndarray:
    """The mean over groups (seeds) of each group's mean over its rows (episodes), per column."""
    return np.mean([_as_columns(g).mean(axis=0) for g in groups], axis=0)


def episode_bootstrap(
    values: np.ndarray, draws: int = BOOTSTRAP_DRAWS, seed: int = BOOTSTRAP_SEED
) -> np.ndarray:
    """Bootstrap replicates (draws x columns) of the mean of one seed's episodes, resampled
    with replacement."""
    x = _as_columns(values)
    n = len(x)
    _, rng = _streams(seed)
    out = np.empty((draws, x.shape[1]))
    step = max(1, _CHUNK_VALUES // n)
    for lo in range(0, draws, step):
        c = min(step, draws - lo)
        idx = rng.integers(0, n, size=(c, n))
        for col in range(x.shape[1]):
            out[lo : lo + c, col] = x[:, col][idx].sum(axis=-1) / n
    return out


def hierarchical_bootstrap(
    groups: Sequence[np.ndarray], draws: int = BOOTSTRAP_DRAWS, seed: int = BOOTSTRAP_SEED
) -> np.ndarray:
    """Two-stage bootstrap replicates (draws x columns) of ``two_stage_mean``.

    Each replicate draws the groups (training seeds) with replacement, then within each
    drawn group its rows (episodes) with replacement, and takes the mean over the drawn
    groups of their resampled means. Groups may differ in length. With one group it is
    ``episode_bootstrap`` of that group, draw for draw.
    """
    if not groups:
        raise ValueError("the bootstrap needs at least one group of episodes")
    xs = [_as_columns(g) for g in groups]
    width = {x.shape[1] for x in xs}
    if len(width) != 1:
        raise ValueError(f"groups differ in their number of columns: {sorted(width)}")
    k, most, m = len(xs), max(len(x) for x in xs), width.pop()
    sizes = np.array([len(x) for x in xs])
    ragged = bool(np.any(sizes != most))
    # one row of ``most + 1`` values per group; a short group's unused places point at the
    # zero in the last column, so that they add nothing to its sum
    table = np.zeros((m, k, most + 1))
    for j, x in enumerate(xs):
        table[:, j, : len(x)] = x.T
    flat = table.reshape(m, -1)
    rng_groups, rng_rows = _streams(seed)
    out = np.empty((draws, m))
    step = max(1, _CHUNK_VALUES // (k * most))
    for lo in range(0, draws, step):
        c = min(step, draws - lo)
        pick = rng_groups.integers(0, k, size=(c, k)) if k > 1 else np.zeros((c, 1), np.intp)
        n = sizes[pick]
        if ragged:
            size = n[..., None]
            idx = np.minimum((rng_rows.random((c, k, most)) * size).astype(np.intp), size - 1)
            idx = np.where(np.arange(most) < size, idx, most)
        else:
            idx = rng_rows.integers(0, most, size=(c, k, most))
        if k > 1:
            idx += (pick * (most + 1))[..., None]
        for col in range(m):
            out[lo : lo + c, col] = (flat[col][idx].sum(axis=-1) / n).mean(axis=1)
    return out


def percentile_interval(
    replicates: np.ndarray, confidence: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """The percentile interval of bootstrap replicates, per column."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(replicates, [tail, 1.0 - tail], axis=0)
    return low, high
