"""Why a policy fails: per-episode traces, a summary per world, E2 against E1 paired by seed.

Each episode of a greedy policy on fixed world seeds is reduced to what says how it
went wrong: its outcome, the steps it spent in each AHP category (l1..l4), its closest
approach to the survivor, where it was when the step limit came, its mean speed, how
often its actions flipped sign (a policy dithering between -1 and +1), and how far the
survivor was driven from where they stood. ``mcnemar_exact`` compares two worlds flown
on the same seeds (E1 and E2 share their layouts), episode by episode.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from agents.env.outcome import Outcome
from agents.env.sar_env import SarEnv
from agents.learn.eval_seeds import EVAL_SEED_BASE
from agents.learn.evaluate import torch_threads
from agents.learn.rollout import Episode, Transition, greedy, rollout
from agents.learn.td3 import TD3Agent

CATEGORIES = ("l1", "l2", "l3", "l4")


class _Trace:
    """What one episode did, gathered step by step."""

    def __init__(self, reset_info: dict[str, Any]) -> None:
        self.labels = [0, 0, 0, 0]
        self.closest = float(reset_info["survivor_distance_m"])
        self.start = tuple(reset_info.get("survivor_position_ned", (math.nan, math.nan)))[:2]
        self.drift = 0.0
        self.flips = 0
        self.last: np.ndarray | None = None

    def add(self, t: Transition) -> None:
        info = t.info
        self.labels[int(t.label)] += 1
        self.closest = min(self.closest, float(info["survivor_distance_m"]))
        sn, se = info["survivor_position_ned"][:2]
        if math.isfinite(sn) and all(math.isfinite(x) for x in self.start):
            self.drift = max(self.drift, math.hypot(sn - self.start[0], se - self.start[1]))
        a = np.sign(np.asarray(t.action, np.float64))
        if self.last is not None:
            self.flips += int(np.sum(a * self.last < 0))
        self.last = a


def greedy_episodes(
    agent: TD3Agent,
    mission: str,
    seeds: Iterable[int],
    periods_per_step: int | None,
    on_start: Callable[[Episode], None],
    on_step: Callable[[Episode, Transition], None],
) -> list[Episode]:
    """The greedy policy's episodes on ``seeds`` in a fresh environment, on one torch thread,
    with the callbacks of ``rollout``."""
    ended: list[Episode] = []
    with torch_threads(1):
        env = SarEnv(mission, ahp=False, periods_per_step=periods_per_step)
        try:
            rollout(
                env,
                greedy(agent),
                seeds,
                on_start=on_start,
                on_step=on_step,
                on_episode=ended.append,
            )
        finally:
            env.close()
    return ended


def trace_episodes(
    agent: TD3Agent,
    mission: str,
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    periods_per_step: int | None = None,
) -> list[dict[str, Any]]:
    """One row per episode of the greedy policy on seeds seed_base .. seed_base + episodes - 1,
    each action held ``periods_per_step`` control periods (None: the mission's)."""
    traces: list[_Trace] = []

    def on_start(ep: Episode) -> None:
        traces.append(_Trace(ep.reset_info))

    def on_step(ep: Episode, t: Transition) -> None:
        traces[-1].add(t)

    ended = greedy_episodes(
        agent, mission, range(seed_base, seed_base + episodes), periods_per_step, on_start, on_step
    )
    rows = []
    for ep, tr in zip(ended, traces, strict=True):
        info = ep.info
        steps = ep.length
        rows.append(
            {
                "seed": ep.reset_seed,
                "outcome": info["outcome"].value,
                "steps": steps,
                **{f"steps_{c}": n for c, n in zip(CATEGORIES, tr.labels, strict=True)},
                "closest_m": round(tr.closest, 3),
                "distance_at_step_limit_m": (
                    round(float(info["survivor_distance_m"]), 3)
                    if info["outcome"] is Outcome.STEP_LIMIT
                    else None
                ),
                "mean_speed_mps": round(
                    info["path_length_m"] / max(info["flight_time_s"], 1e-9), 3
                ),
                "sign_flips_per_100_steps": round(100.0 * tr.flips / max(steps, 1), 2),
                "survivor_drift_m": round(tr.drift, 3),
            }
        )
    return rows


def _speed(info: dict[str, Any]) -> float:
    """Mean ground speed over the episode, m/s."""
    return info["path_length_m"] / max(info["flight_time_s"], 1e-9)


def summarise_world(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Outcome shares, time per category and the medians that say how episodes failed."""
    n = len(rows)
    outcomes = sorted({r["outcome"] for r in rows})
    steps = sum(r["steps"] for r in rows)
    limits = [r["distance_at_step_limit_m"] for r in rows if r["outcome"] == "step limit"]
    drift = [r["survivor_drift_m"] for r in rows]
    return {
        "episodes": n,
        "outcome_share": {o: sum(r["outcome"] == o for r in rows) / n for o in outcomes},
        "step_share_per_category": {
            c: sum(r[f"steps_{c}"] for r in rows) / max(steps, 1) for c in CATEGORIES
        },
        "median_closest_m": float(np.median([r["closest_m"] for r in rows])),
        "never_within_20_m_share": sum(r["closest_m"] > 20.0 for r in rows) / n,
        "median_distance_at_step_limit_m": float(np.median(limits)) if limits else None,
        "mean_speed_mps": float(np.mean([r["mean_speed_mps"] for r in rows])),
        "sign_flips_per_100_steps": float(np.mean([r["sign_flips_per_100_steps"] for r in rows])),
        "survivor_moved_share": sum(d > 0.0 for d in drift) / n,
        "median_drift_if_moved_m": float(np.median([d for d in drift if d > 0.0]))
        if any(d > 0.0 for d in drift)
        else None,
    }


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for ``b`` and ``c`` discordant pairs."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2.0 * tail)


def paired_success(first: list[dict[str, Any]], second: list[dict[str, Any]]) -> dict[str, Any]:
    """Success in ``first`` against ``second`` on the same seeds: discordant pairs, p-value."""
    a = {r["seed"]: r["outcome"] == "arrival" for r in first}
    b = {r["seed"]: r["outcome"] == "arrival" for r in second}
    seeds = sorted(a.keys() & b.keys())
    only_first = sum(a[s] and not b[s] for s in seeds)
    only_second = sum(b[s] and not a[s] for s in seeds)
    return {
        "pairs": len(seeds),
        "success_first": sum(a[s] for s in seeds) / max(len(seeds), 1),
        "success_second": sum(b[s] for s in seeds) / max(len(seeds), 1),
        "only_first_succeeded": only_first,
        "only_second_succeeded": only_second,
        "mcnemar_exact_p": mcnemar_exact(only_first, only_second),
    }
