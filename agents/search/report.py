"""What a batch of search missions came to: shares with their 95 % intervals, and times."""

from __future__ import annotations

import math
import statistics

from .flight import SearchResult

Z95 = 1.959964


def wilson(successes: int, n: int) -> tuple[float, float]:
    """Wilson's 95 % interval of a proportion (0, 1 for no trials)."""
    if n == 0:
        return 0.0, 1.0
    phat = successes / n
    den = 1.0 + Z95 * Z95 / n
    mid = (phat + Z95 * Z95 / (2 * n)) / den
    half = Z95 * math.sqrt(phat * (1 - phat) / n + Z95 * Z95 / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def _median(values: list[float]) -> float:
    values = [v for v in values if not math.isnan(v)]
    return statistics.median(values) if values else math.nan


def _p95(values: list[float]) -> float:
    values = sorted(v for v in values if not math.isnan(v))
    if not values:
        return math.nan
    return values[min(len(values) - 1, math.ceil(0.95 * len(values)) - 1)]


def summarise(results: list[SearchResult]) -> dict:
    """Shares (found, success) with intervals, outcomes, median times and errors."""
    n = len(results)
    found = sum(r.found for r in results)
    ok = sum(r.success for r in results)
    outcomes: dict[str, int] = {}
    for r in results:
        outcomes[r.outcome] = outcomes.get(r.outcome, 0) + 1
    return {
        "episodes": n,
        "found": found / n if n else math.nan,
        "found_ci95": wilson(found, n),
        "success": ok / n if n else math.nan,
        "success_ci95": wilson(ok, n),
        "success_given_found": ok / found if found else math.nan,
        "outcomes": dict(sorted(outcomes.items())),
        "detection_time_s_median": _median([r.detection_time_s for r in results]),
        "mission_time_s_median": _median([r.mission_time_s for r in results]),
        "mission_time_s_median_success": _median([r.mission_time_s for r in results if r.success]),
        "estimate_error_m_median": _median([r.estimate_error_m for r in results if r.found]),
        "estimate_error_m_p95": _p95([r.estimate_error_m for r in results if r.found]),
        "path_m_median": _median([r.path_m for r in results]),
    }
