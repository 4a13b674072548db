"""Evaluating a policy on the test worlds E1, E2, E3 under one common reward.

Every algorithm is scored with the same evaluation reward: the environment's
reward with equal objective weights (no AHP), so AHP-TD3's own reward scale
cannot flatter it. Episodes use fixed world seeds, the same for every policy.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import multiprocessing
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from agents.env.outcome import FLAGS, flags
from agents.env.sar_env import SarEnv
from agents.learn.algorithm_config import AlgorithmConfig
from agents.learn.eval_seeds import EVAL_CHUNK, EVAL_SEED_BASE
from agents.learn.rollout import Episode, Policy, Transition, fly_episodes, greedy
from agents.learn.td3 import TD3Agent
from sar_common.provenance import machine_info

EVAL_THREADS = 1
"""Torch threads of an evaluation unless told otherwise."""
METRICS = (
    *(f"{flag}_rate" for flag in FLAGS),
    "flee_rate",
    "mean_reward",
    "path_length_m",
    "flight_time_s",
    "energy_j",
    "discomfort_events",
)


def episode_row(ep: Episode) -> dict[str, Any]:
    """One ended episode's numbers: its seed, return, outcome and its flags, path, energy."""
    info = ep.info
    return {
        "seed": ep.reset_seed,
        "steps": ep.length,
        "reward": ep.ret,
        "outcome": info["outcome"].value,
        **flags(info["outcome"]),
        "fled": info["flee_events"] > 0,
        "path_length_m": info["path_length_m"],
        "flight_time_s": info["flight_time_s"],
        "energy_j": info["energy_j"],
        "discomfort_events": info["discomfort_events"],
    }


def run_episodes(
    env: SarEnv,
    agent: TD3Agent,
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    record_paths: bool = False,
) -> dict[str, Any]:
    """Deterministic rollouts on seeds seed_base .. seed_base + episodes - 1."""
    paths: list[list[tuple[Any, Any]]] = []

    def record(ep: Episode, t: Transition) -> None:
        if ep.length == 1:
            paths.append([])
        paths[-1].append((t.info["position_ned"], t.info["survivor_position_ned"]))

    ended = fly_episodes(
        env, greedy(agent), range(seed_base, seed_base + episodes), record if record_paths else None
    )
    rows = [episode_row(ep) for ep in ended]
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
        **{f"{flag}_rate": rate(flag) for flag in FLAGS},
        "flee_rate": rate("fled"),
        "mean_reward": rate("reward"),
        "path_length_m": float(np.mean([r["path_length_m"] for r in ok])) if ok else math.nan,
        "flight_time_s": float(np.mean([r["flight_time_s"] for r in ok])) if ok else math.nan,
        "energy_j": float(np.mean([r["energy_j"] for r in ok])) if ok else math.nan,
        "discomfort_events": rate("discomfort_events"),
    }


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run with ``n`` torch threads, then restore the previous count."""
    if n < 1:
        raise ValueError(f"threads must be at least 1, got {n}")
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def evaluate(
    agent: TD3Agent,
    missions: list[str],
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    drone_profile: str | None = None,
    endpoint: str | None = None,
    progress: bool = False,
    threads: int = EVAL_THREADS,
    per_episode: bool = False,
    faults: str | None = None,
    workers: int = 1,
    periods_per_step: int | None = None,
    chunk: int = EVAL_CHUNK,
) -> dict[str, dict[str, Any]]:
    """Metrics per mission; ``progress`` shows a bar per mission on stderr.

    ``faults`` is a world-control fault schedule every episode injects ("gps_off",
    "motor_off:2@4,lidar_stuck"; docs/FAULTS.md); the rows then say whether the fault
    came before the episode ended and which failsafe action the vehicle took first.

    ``per_episode`` keeps every episode's row (seed, steps, return, outcome, ...) under
    ``"episodes"``, so two evaluations can be compared episode by episode.

    The policy runs on one torch thread whatever ``threads`` says (recorded only): a
    matrix-vector product rounds differently when torch splits it over more threads
    (measured on the shipped policy: 2 of 600 action components differ between 1 and 2
    threads), which changes episodes, so one thread gives the same numbers everywhere.

    ``workers`` > 1 cuts each mission's seeds into pieces of ``chunk`` episodes and flies
    them in that many spawned processes, each piece in a fresh simulator with a copy of
    the actor on one torch thread; a worker takes the next piece when it is free, so a
    long world (E3) is shared out instead of deciding the wall time. An episode depends
    on its seed alone, not on the episodes flown before it in the same simulator, so the
    rows are the same as in one process; they come back in ``missions`` and seed order.

    ``periods_per_step`` is the control periods one action is held for, as the policy
    was trained (``policy_io.card_periods``); None takes each mission's.
    """
    if threads < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if workers > 1 and endpoint is not None:
        raise ValueError("workers > 1 needs the in-process simulator, not an endpoint")
    if chunk < 1:
        raise ValueError(f"chunk must be at least 1 episode, got {chunk}")
    if workers == 1:
        act = greedy(agent)
        rows_by_mission = [
            _mission_rows(
                act,
                m,
                episodes,
                seed_base,
                drone_profile,
                endpoint,
                progress,
                k,
                faults,
                periods_per_step,
            )
            for k, m in enumerate(missions)
        ]
    else:
        rows_by_mission = _rows_in_workers(
            PolicyCopy.of(agent),
            missions,
            episodes,
            seed_base,
            workers,
            chunk,
            progress,
            PieceFlight(drone_profile, faults, periods_per_step),
        )
    results = {}
    for mission, rows in zip(missions, rows_by_mission, strict=True):
        results[mission] = summarise(rows)
        if faults is not None:
            results[mission]["faults"] = faults
            results[mission]["faulted_rate"] = float(np.mean([r["faulted"] for r in rows]))
            actions = [r["failsafe"] for r in rows]
            results[mission]["failsafes"] = {a: actions.count(a) for a in sorted(set(actions))}
        if per_episode:
            results[mission]["episodes"] = rows
    return results


@dataclasses.dataclass(frozen=True)
class PolicyCopy:
    """What a worker process needs to act as ``agent.act(obs, explore=False)`` does:
    the spaces, the algorithm config and the actor's weights."""

    obs_dim: int
    low: np.ndarray
    high: np.ndarray
    config: AlgorithmConfig
    actor: dict[str, torch.Tensor]

    @classmethod
    def of(cls, agent: TD3Agent) -> PolicyCopy:
        return cls(
            agent.obs_dim,
            agent.low.numpy().copy(),
            agent.high.numpy().copy(),
            agent.config,
            {k: v.clone() for k, v in agent.actor.state_dict().items()},
        )

    def agent(self) -> TD3Agent:
        """A fresh agent with this actor (its critics are untrained and unused)."""
        agent = TD3Agent(self.obs_dim, self.low, self.high, self.config)
        agent.actor.load_state_dict(self.actor)
        return agent


def _mission_rows(
    act: Policy,
    mission: str,
    episodes: int,
    seed_base: int,
    drone_profile: str | None,
    endpoint: str | None,
    progress: bool,
    position: int,
    faults: str | None,
    periods_per_step: int | None = None,
) -> list[dict[str, Any]]:
    """One mission's episode rows, flown with ``act`` on one torch thread; under
    ``faults`` each row also says whether the fault came and the first failsafe taken."""
    seen: list[list[str]] = []

    def on_step(ep: Episode, t: Transition, bar: Any) -> None:
        if ep.length == 1:
            seen.append([])
        seen[-1].extend(e for e in t.info["events"] if e == "fault" or e[:3] == "fs_")
        if t.done:
            bar.update(1)

    with torch_threads(1):
        env = SarEnv(
            mission,
            endpoint=endpoint,
            ahp=False,
            drone_profile=drone_profile,
            periods_per_step=periods_per_step,
        )
        try:
            if faults is not None:
                env.world.set_faults(faults)
            bar = tqdm(
                total=episodes, desc=mission, unit="ep", disable=not progress, position=position
            )
            with bar:
                ended = fly_episodes(
                    env,
                    act,
                    range(seed_base, seed_base + episodes),
                    on_step=lambda ep, t: on_step(ep, t, bar),
                )
        finally:
            if faults is not None:
                env.world.set_faults("none")
            env.close()
    rows = [episode_row(ep) for ep in ended]
    if faults is not None:
        for row, names in zip(rows, seen, strict=True):
            row["faulted"] = "fault" in names
            row["failsafe"] = next((n[3:] for n in names if n[:3] == "fs_"), "none")
    return rows


@dataclasses.dataclass(frozen=True)
class PieceFlight:
    """How a worker flies each piece of seeds: the vehicle profile, the fault schedule
    and the control periods a step (on the in-process simulator, without a bar)."""

    drone_profile: str | None
    faults: str | None
    periods_per_step: int | None


def _mission_rows_in_worker(
    policy: PolicyCopy, flight: PieceFlight, mission: str, episodes: int, seed_base: int
) -> list[dict[str, Any]]:
    """`_mission_rows` in a worker process, with the actor rebuilt from ``policy``."""
    return _mission_rows(
        greedy(policy.agent()),
        mission,
        episodes,
        seed_base,
        flight.drone_profile,
        None,
        False,
        0,
        flight.faults,
        flight.periods_per_step,
    )


def _rows_in_workers(
    policy: PolicyCopy,
    missions: list[str],
    episodes: int,
    seed_base: int,
    workers: int,
    chunk: int,
    progress: bool,
    flight: PieceFlight,
) -> list[list[dict[str, Any]]]:
    """Each mission's rows, its seeds flown in pieces of ``chunk`` by ``workers`` spawned
    processes as ``flight`` says. One bar a mission on stderr, moved as its pieces come
    back; a piece that fails cancels those not yet started and raises."""
    pieces = [
        (k, start, min(chunk, episodes - start))
        for k in range(len(missions))
        for start in range(0, episodes, chunk)
    ]
    done: dict[tuple[int, int], list[dict[str, Any]]] = {}
    ctx = multiprocessing.get_context("spawn")
    with contextlib.ExitStack() as stack:
        bars = [
            stack.enter_context(
                tqdm(total=episodes, desc=m, unit="ep", disable=not progress, position=k)
            )
            for k, m in enumerate(missions)
        ]
        pool = stack.enter_context(
            ProcessPoolExecutor(max(1, min(workers, len(pieces))), mp_context=ctx)
        )
        futures = {
            pool.submit(
                _mission_rows_in_worker, policy, flight, missions[k], n, seed_base + start
            ): (k, start)
            for k, start, n in pieces
        }
        try:
            for future in as_completed(futures):
                k, start = futures[future]
                done[k, start] = future.result()
                bars[k].update(len(done[k, start]))
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return [
        [row for start in range(0, episodes, chunk) for row in done[k, start]]
        for k in range(len(missions))
    ]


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


def format_fault_table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """A Markdown table: one row per fault schedule (and mission), its outcomes and what
    the vehicle did (failsafe actions taken first, by episode count)."""
    head = (
        "| mission | faults | n | faulted | success | collision | human failure | out of area "
        "| timeout | mean reward | failsafe taken (episodes) |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|---|"]
    for schedule, per_mission in results.items():
        for mission, r in per_mission.items():
            taken = ", ".join(f"{a} {n}" for a, n in r.get("failsafes", {}).items())
            rates = " | ".join(
                f"{100 * r[k]:.0f} %"
                for k in (
                    "faulted_rate",
                    "success_rate",
                    "collision_rate",
                    "human_failure_rate",
                    "out_of_area_rate",
                    "timeout_rate",
                )
            )
            lines.append(
                f"| {mission} | {schedule} | {r['n']} | {rates} | {r['mean_reward']:.2f} | "
                f"{taken or '-'} |"
            )
    return "\n".join(lines)


def write_results(results: dict[str, dict[str, Any]], out: Path, meta: dict[str, Any]) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {**meta, "machine": machine_info()}
    out.write_text(json.dumps({"meta": meta, "results": results}, indent=2))
