"""Evaluating a policy on the test worlds E1, E2, E3 under one common reward.

Every algorithm is scored with the same evaluation reward: the environment's
reward with equal objective weights (no AHP), so AHP-TD3's own reward scale
cannot flatter it. Episodes use fixed world seeds, the same for every policy.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .env import SarEnv
from .outcome import Outcome
from .td3 import TD3Agent

EVAL_SEED_BASE = 1_000_000
METRICS = (
    "success_rate",
    "collision_rate",
    "human_failure_rate",
    "out_of_area_rate",
    "battery_empty_rate",
    "timeout_rate",
    "flee_rate",
    "mean_reward",
    "path_length_m",
    "flight_time_s",
    "energy_j",
    "discomfort_events",
)


def run_episodes(
    env: SarEnv,
    agent: TD3Agent,
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    record_paths: bool = False,
) -> dict[str, Any]:
    """Deterministic rollouts on seeds seed_base .. seed_base + episodes - 1."""
    rows = []
    paths = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed_base + k)
        total, done, info = 0.0, False, {}
        path = []
        while not done:
            obs, reward, terminated, truncated, info = env.step(agent.act(obs, explore=False))
            total += reward
            done = terminated or truncated
            if record_paths:
                path.append((info["position_ned"], info["survivor_position_ned"]))
        rows.append(
            {
                "seed": seed_base + k,
                "reward": total,
                "outcome": info["outcome"].value,
                "success": info["is_success"],
                "collision": info["collision"],
                "human_failure": info["human_failure"],
                "out_of_area": info["out_of_area"],
                "battery_empty": info["battery_empty"],
                "timeout": info["outcome"] is Outcome.STEP_LIMIT,
                "fled": info["flee_events"] > 0,
                "path_length_m": info["path_length_m"],
                "flight_time_s": info["flight_time_s"],
                "energy_j": info["energy_j"],
                "discomfort_events": info["discomfort_events"],
            }
        )
        paths.append(path)
    out = summarise(rows)
    out["episodes"] = rows
    if record_paths:
        out["paths"] = paths
    return out


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates and means of a list of episode rows (success-only means for path and time)."""
    n = len(rows)

    def rate(key: str) -> float:
        return float(np.mean([r[key] for r in rows])) if n else math.nan

    ok = [r for r in rows if r["success"]]
    return {
        "n": n,
        "success_rate": rate("success"),
        "collision_rate": rate("collision"),
        "human_failure_rate": rate("human_failure"),
        "out_of_area_rate": rate("out_of_area"),
        "battery_empty_rate": rate("battery_empty"),
        "timeout_rate": rate("timeout"),
        "flee_rate": rate("fled"),
        "mean_reward": rate("reward"),
        "path_length_m": float(np.mean([r["path_length_m"] for r in ok])) if ok else math.nan,
        "flight_time_s": float(np.mean([r["flight_time_s"] for r in ok])) if ok else math.nan,
        "energy_j": float(np.mean([r["energy_j"] for r in ok])) if ok else math.nan,
        "discomfort_events": rate("discomfort_events"),
    }


def evaluate(
    agent: TD3Agent,
    missions: list[str],
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    drone_profile: str | None = None,
    endpoint: str | None = None,
    progress: bool = False,
) -> dict[str, dict[str, Any]]:
    """Metrics per mission; ``progress`` shows a bar per mission on stderr."""
    results = {}
    for mission in missions:
        env = SarEnv(mission, endpoint=endpoint, ahp=False, drone_profile=drone_profile)
        try:
            rows = []
            for k in tqdm(range(episodes), desc=mission, unit="ep", disable=not progress):
                rows += run_episodes(env, agent, 1, seed_base + k)["episodes"]
        finally:
            env.close()
        results[mission] = summarise(rows)
    return results


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """A Markdown table: one row per metric, one column per mission."""
    missions = list(results)
    lines = ["| metric | " + " | ".join(missions) + " |", "|---|" + "---|" * len(missions)]
    for m in METRICS:
        cells = []
        for mission in missions:
            v = results[mission][m]
            cells.append(f"{100 * v:.1f} %" if m.endswith("rate") else f"{v:.2f}")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_results(results: dict[str, dict[str, Any]], out: Path, meta: dict[str, Any]) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"meta": meta, "results": results}, indent=2))
