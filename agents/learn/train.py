"""Training DDPG / TD3 / AHP-TD3 (and the ablations) on the search-and-rescue environment.

One environment step, one gradient update (after ``learning_starts``), as in TD3.
A run trains until ``steps`` steps, ``max_episodes`` episodes or the plateau of its
training success (``agents.learn.stopping``), whichever comes first, and ends with the
episode in progress, so its final checkpoint, evaluation and episode row are written
and training it again with the same settings does nothing.
Everything a run needs to continue lives in ``<out>/checkpoint.pt``: networks,
optimisers, replay buffer, every random generator, the counters and the actions of
the episode in progress, so a resumed run continues exactly where the interrupted
one would have (the episode in progress is flown again from its reset with the same
actions, which reproduces it). It is written every ``checkpoint_every`` steps at the
episode's end, at the end of the run, and at once on SIGINT or SIGTERM (then
``TrainingInterrupted`` is raised). It holds only tensors and plain data and is
written atomically (``agents.learn.torch_files``). A folder holds one run: resuming it with
another algorithm, mission, seed or AHP variant is refused unless ``force``, which
starts it afresh.
Logs: ``episodes.csv`` (one row per training episode), ``eval.csv`` (periodic
evaluation on fixed seeds), TensorBoard where it is installed, and ``policy.pt``
(the actor alone) at the end.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from agents.env.sar_env import SarEnv
from agents.interrupt import StopSignals
from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.evaluate import run_episodes
from agents.learn.policy_io import save_policy
from agents.learn.rollout import Episode, rollout
from agents.learn.run_folder import Board, existing_run, truncate_csv
from agents.learn.stopping import StopRule
from agents.learn.td3 import TD3Agent
from agents.learn.torch_files import FileError
from agents.learn.train_hooks import (
    Checkpointing,
    EpisodeLog,
    Learning,
    PeriodicEvaluation,
    Stopping,
    TrainingInterrupted,
    TrainState,
)

__all__ = ["TrainConfig", "TrainingInterrupted", "train"]

SER_LABELS = 4
"""Context labels of the similarity-based replay: the AHP categories l1..l4."""
BUFFER_SEED_OFFSET = 7
"""The replay buffer's generator is seeded with the run's seed plus this."""

log = logging.getLogger("agents.learn.train")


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
    max_episodes: int = 0
    plateau_window_steps: int = 0
    plateau_min_gain: float = 0.02
    plateau_min_steps: int = 0


def train(cfg: TrainConfig, force: bool = False) -> dict[str, Any]:
    """Train (or resume) a run; returns a summary.

    Raises ``TrainingInterrupted`` after saving a checkpoint on SIGINT/SIGTERM,
    ``FileError`` for an unreadable checkpoint, ``ValueError`` for a bad setting or
    a folder holding another run. A run folder this call created is removed again
    if it fails before its first checkpoint.
    """
    if cfg.threads < 1:
        raise ValueError(f"threads must be at least 1, got {cfg.threads}")
    out = Path(cfg.out)
    algo = load_algorithm_config(cfg.algo)
    ck = existing_run(out, asdict(cfg), force)
    created = not out.exists()
    try:
        return _train(cfg, algo, out, ck)
    except BaseException:
        if created and not (out / "checkpoint.pt").exists():
            shutil.rmtree(out, ignore_errors=True)
        raise


def _train(cfg: TrainConfig, algo: Any, out: Path, ck: dict[str, Any] | None) -> dict[str, Any]:
    torch.set_num_threads(cfg.threads)
    with StopSignals() as stops:
        env = SarEnv(cfg.mission, ahp=algo.ahp, l4_variant=cfg.l4_variant)
        try:
            return _loop(cfg, algo, out, ck, env, stops)
        finally:
            env.close()


def _loop(
    cfg: TrainConfig,
    algo: Any,
    out: Path,
    ck: dict[str, Any] | None,
    env: SarEnv,
    stops: StopSignals,
) -> dict[str, Any]:
    agent = TD3Agent.from_spaces(env.observation_space, env.action_space, algo, seed=cfg.seed)
    buffer = agent.make_buffer(n_labels=SER_LABELS, seed=cfg.seed + BUFFER_SEED_OFFSET)
    ckpt_path = out / "checkpoint.pt"
    rule = StopRule(
        cfg.steps,
        cfg.max_episodes,
        cfg.plateau_window_steps,
        cfg.plateau_min_gain,
        cfg.plateau_min_steps,
    )
    first: Episode | None = None
    out.mkdir(parents=True, exist_ok=True)
    if ck is not None:
        agent.load_state_dict(ck["agent"])
        buffer.load_state_dict(ck["buffer"])
        state = TrainState.from_checkpoint(ck, cfg.checkpoint_every, cfg.eval_every)
        if "stop_rule" in ck:
            rule.load_state_dict(ck["stop_rule"])
        truncate_csv(out / "episodes.csv", state.episode)
        truncate_csv(out / "eval.csv", state.eval_rows)
        if state.pending_eval:  # stopped in an evaluation after an episode: the reset is to come
            env.np_random.bit_generator.state = ck["env_rng"]
        else:
            episode = ck.get("episode", {"reset_seed": None, "actions": []})
            first = _replay(env, ckpt_path, ck["env_rng"], episode)
            if first.length == 0 and rule.reason(state.step) is not None:
                first = None  # a finished run: its last episode is over, nothing to fly
        log.info("resumed %s at step %d, episode %d", ckpt_path, state.step, state.episode)
    else:
        state = TrainState(next_ckpt=cfg.checkpoint_every, next_eval=cfg.eval_every)
        for stale in ("episodes.csv", "eval.csv"):
            (out / stale).unlink(missing_ok=True)
        (out / "config.json").write_text(
            json.dumps({"train": asdict(cfg), "algorithm": algo.to_dict()}, indent=2)
        )
        first = Episode(env, cfg.seed, keep_rng=True)
    board = Board(out)
    state.start_clock()
    bar = tqdm(
        total=cfg.steps,
        initial=state.step,
        disable=not cfg.progress,
        unit="step",
        dynamic_ncols=True,
        desc=f"{cfg.algo} s{cfg.seed}",
    )
    stopping = Stopping(rule, state)
    checkpointing = Checkpointing(
        ckpt_path, cfg.checkpoint_every, asdict(cfg), agent, buffer, env, state, stopping,
        stops, cfg.steps,
    )  # fmt: skip
    evaluation = PeriodicEvaluation(
        cfg.eval_every, cfg.eval_episodes, cfg.eval_mission, run_episodes, out, agent, state,
        stopping, checkpointing, stops, board,
    )  # fmt: skip
    hooks = [
        Learning(agent, buffer, state),
        EpisodeLog(out, state, bar, board),
        stopping,
        evaluation,
        checkpointing,
    ]
    try:
        with stops.held():
            if state.pending_eval:
                evaluation.run_pending()
                checkpointing.between_episodes()
            rollout(
                env,
                lambda obs: agent.act(obs, explore=True),
                stopping.seeds(),
                hooks=hooks,
                first=first,
                keep_rng=True,
            )
    finally:
        bar.close()
        board.close()
        evaluation.close()
    card = {
        "algorithm": cfg.algo,
        "mission": cfg.mission,
        "periods_per_step": env.periods_per_step,
        "seed": cfg.seed,
        "steps": state.step,
        "episodes": state.episode,
        "wall_s": round(state.wall_s, 1),
        "train_success_rate_last_100": state.success_rate() if state.recent else 0.0,
        "stopped_by": rule.reason(state.step),
        "train_success_gain_last_window": rule.gain(state.step),
    }
    save_policy(agent, out / "policy.pt", card)
    return card


def _replay(env: SarEnv, path: Path, env_rng: dict, saved: dict[str, Any]) -> Episode:
    """Reset as the saved episode was reset and fly its actions again; FileError if it differs."""
    if saved["reset_seed"] is None:
        env.np_random.bit_generator.state = env_rng
    ep = Episode(env, saved["reset_seed"], keep_rng=True)
    for a in np.asarray(saved["actions"], np.float32).reshape(-1, 2):
        ep.step(a)
        if ep.done:
            break
    if ep.length != len(saved["actions"]) or (
        saved.get("obs") is not None
        and not (np.array_equal(ep.obs, saved["obs"].numpy()) and ep.ret == saved["return"])
    ):
        raise FileError(
            f"{path}: flying the episode in progress again did not reproduce it (after "
            f"{ep.length} of {len(saved['actions'])} steps); the environment has changed "
            "since it was saved; --force starts the run afresh"
        )
    return ep
