"""Training DDPG / TD3 / AHP-TD3 (and the ablations) on the search-and-rescue environment.

One environment step, one gradient update (after ``learning_starts``), as in TD3.
A run trains for at least ``steps`` steps and ends with the episode in progress, so
its final checkpoint, evaluation and episode row are written and training it again
with the same ``steps`` does nothing.
Everything a run needs to continue lives in ``<out>/checkpoint.pt``, written at
episode ends: networks, optimisers, replay buffer, every random generator and the
counters, so a resumed run continues exactly where the interrupted one would have.
Logs: ``episodes.csv`` (one row per training episode), ``eval.csv`` (periodic
evaluation on fixed seeds), TensorBoard where it is installed, and ``policy.pt``
(the actor alone) at the end.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from .config import load_algorithm_config
from .env import SarEnv
from .evaluate import EVAL_SEED_BASE, run_episodes
from .policy_io import save_policy
from .td3 import TD3Agent

log = logging.getLogger("agents.train")

EPISODE_FIELDS = (
    "episode",
    "step",
    "world_seed",
    "return",
    "length",
    "success",
    "collision",
    "human_failure",
    "flee_events",
    "out_of_area",
    "battery_empty",
    "path_length_m",
    "energy_j",
    "discomfort_events",
    "wall_s",
)
EVAL_FIELDS = (
    "step",
    "episode",
    "episodes",
    "success_rate",
    "collision_rate",
    "human_failure_rate",
    "mean_return",
    "wall_s",
)


@dataclass(frozen=True)
class TrainConfig:
    """What to train, where, for how long."""

    algo: str = "ahp_td3"
    mission: str = "train"
    seed: int = 0
    steps: int = 300_000
    out: str = "runs/ahp_td3_s0"
    checkpoint_every: int = 10_000
    eval_every: int = 25_000
    eval_episodes: int = 20
    eval_mission: str = "e2"
    threads: int = 2
    l4_variant: str = "table1"
    progress: bool = True


def _write_csv_rows(path: Path, fields: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        if new:
            w.writeheader()
        w.writerows(rows)


def _truncate_csv(path: Path, keep: int) -> None:
    """Keep the header and the first ``keep`` rows (a resume drops what came after)."""
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows[: keep + 1])


class _Board:
    """TensorBoard scalars where the package is installed; silently nothing otherwise."""

    def __init__(self, out: Path) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            self.w = None
        else:
            self.w = SummaryWriter(str(out / "tb"))

    def scalars(self, step: int, **values: float) -> None:
        if self.w is not None:
            for k, v in values.items():
                self.w.add_scalar(k, v, step)

    def close(self) -> None:
        if self.w is not None:
            self.w.close()


def train(cfg: TrainConfig) -> dict[str, Any]:
    """Train (or resume) a run; returns a summary. Interrupt-safe at checkpoints."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    algo = load_algorithm_config(cfg.algo)
    env = SarEnv(cfg.mission, ahp=algo.ahp, l4_variant=cfg.l4_variant)
    eval_env: SarEnv | None = None
    agent = TD3Agent.from_spaces(env.observation_space, env.action_space, algo, seed=cfg.seed)
    buffer = agent.make_buffer(n_labels=4, seed=cfg.seed + 7)
    ckpt_path = out / "checkpoint.pt"
    counters = {"step": 0, "episode": 0, "eval_rows": 0, "wall_s": 0.0}
    recent: deque[tuple[float, bool]] = deque(maxlen=100)
    if ckpt_path.exists():
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        if ck["train_config"]["algo"] != cfg.algo or ck["train_config"]["seed"] != cfg.seed:
            raise ValueError(
                f"{ckpt_path} is a run of {ck['train_config']['algo']} seed "
                f"{ck['train_config']['seed']}, not {cfg.algo} seed {cfg.seed}; "
                "choose another --out"
            )
        agent.load_state_dict(ck["agent"])
        buffer.load_state_dict(ck["buffer"])
        env.np_random.bit_generator.state = ck["env_rng"]
        counters = ck["counters"]
        recent.extend(tuple(x) for x in ck["recent"])
        _truncate_csv(out / "episodes.csv", counters["episode"])
        _truncate_csv(out / "eval.csv", counters["eval_rows"])
        log.info(
            "resumed %s at step %d, episode %d", ckpt_path, counters["step"], counters["episode"]
        )
        obs, info = env.reset()
    else:
        for stale in ("episodes.csv", "eval.csv"):
            (out / stale).unlink(missing_ok=True)
        (out / "config.json").write_text(
            json.dumps({"train": asdict(cfg), "algorithm": algo.to_dict()}, indent=2)
        )
        obs, info = env.reset(seed=cfg.seed)
    board = _Board(out)
    next_ckpt = (counters["step"] // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    next_eval = (counters["step"] // cfg.eval_every + 1) * cfg.eval_every
    t_start = time.perf_counter() - counters["wall_s"]
    bar = tqdm(
        total=cfg.steps,
        initial=counters["step"],
        disable=not cfg.progress,
        unit="step",
        dynamic_ncols=True,
        desc=f"{cfg.algo} s{cfg.seed}",
    )
    ep_return, ep_len, world_seed = 0.0, 0, info["world_seed"]
    losses: dict[str, torch.Tensor] = {}
    try:
        # a run ends with its episode, so the last checkpoint and evaluation are at the end
        while counters["step"] < cfg.steps or ep_len > 0:
            label = env.label
            action = agent.act(obs, explore=True)
            next_obs, reward, terminated, truncated, info = env.step(action)
            buffer.add(obs, action, reward, next_obs, terminated, label)
            obs = next_obs
            ep_return += reward
            ep_len += 1
            counters["step"] += 1
            bar.update(1)
            if agent.ready_to_update(buffer):
                losses = agent.update(buffer, env.label)
            if not (terminated or truncated):
                continue
            counters["episode"] += 1
            counters["wall_s"] = time.perf_counter() - t_start
            recent.append((ep_return, bool(info["is_success"])))
            row = {
                "episode": counters["episode"],
                "step": counters["step"],
                "world_seed": world_seed,
                "return": round(ep_return, 4),
                "length": ep_len,
                "success": int(info["is_success"]),
                "collision": int(info["collision"]),
                "human_failure": int(info["human_failure"]),
                "flee_events": info["flee_events"],
                "out_of_area": int(info["out_of_area"]),
                "battery_empty": int(info["battery_empty"]),
                "path_length_m": round(info["path_length_m"], 2),
                "energy_j": round(info["energy_j"], 1),
                "discomfort_events": info["discomfort_events"],
                "wall_s": round(counters["wall_s"], 2),
            }
            _write_csv_rows(out / "episodes.csv", EPISODE_FIELDS, [row])
            success = float(np.mean([s for _, s in recent]))
            mean_ret = float(np.mean([r for r, _ in recent]))
            bar.set_postfix(ret=f"{mean_ret:.1f}", success=f"{success:.0%}", ep=counters["episode"])
            scalars = {"train/return": ep_return, "train/success_rate_100": success}
            scalars.update({f"loss/{k}": float(v) for k, v in losses.items()})
            board.scalars(counters["step"], **scalars)
            if counters["step"] >= next_eval or counters["step"] >= cfg.steps:
                next_eval += cfg.eval_every
                if eval_env is None:
                    eval_env = SarEnv(cfg.eval_mission, ahp=False)
                stats = run_episodes(eval_env, agent, cfg.eval_episodes, EVAL_SEED_BASE)
                erow = {
                    "step": counters["step"],
                    "episode": counters["episode"],
                    "episodes": cfg.eval_episodes,
                    "success_rate": stats["success_rate"],
                    "collision_rate": stats["collision_rate"],
                    "human_failure_rate": stats["human_failure_rate"],
                    "mean_return": stats["mean_reward"],
                    "wall_s": round(time.perf_counter() - t_start, 2),
                }
                _write_csv_rows(out / "eval.csv", EVAL_FIELDS, [erow])
                counters["eval_rows"] += 1
                board.scalars(
                    counters["step"],
                    **{f"eval/{k}": v for k, v in erow.items() if k.endswith("rate")},
                )
                log.info("eval at %d: %s", counters["step"], json.dumps(erow))
            if counters["step"] >= next_ckpt or counters["step"] >= cfg.steps:
                next_ckpt += cfg.checkpoint_every
                _checkpoint(ckpt_path, cfg, agent, buffer, env, counters, recent)
            obs, info = env.reset()
            ep_return, ep_len, world_seed = 0.0, 0, info["world_seed"]
    finally:
        bar.close()
        board.close()
        env.close()
        if eval_env is not None:
            eval_env.close()
    card = {
        "algorithm": cfg.algo,
        "mission": cfg.mission,
        "seed": cfg.seed,
        "steps": counters["step"],
        "episodes": counters["episode"],
        "wall_s": round(counters["wall_s"], 1),
        "train_success_rate_last_100": float(np.mean([s for _, s in recent])) if recent else 0.0,
    }
    save_policy(agent, out / "policy.pt", card)
    return card


def _checkpoint(
    path: Path,
    cfg: TrainConfig,
    agent: TD3Agent,
    buffer: Any,
    env: SarEnv,
    counters: dict[str, Any],
    recent: deque,
) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(
        {
            "train_config": asdict(cfg),
            "agent": agent.state_dict(),
            "buffer": buffer.state_dict(),
            "env_rng": env.np_random.bit_generator.state,
            "counters": dict(counters),
            "recent": list(recent),
            "obs_dim": agent.obs_dim,
            "action_low": agent.low.tolist(),
            "action_high": agent.high.tolist(),
        },
        tmp,
    )
    os.replace(tmp, path)
