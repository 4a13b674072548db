"""The parts of a training run, as hooks on the episode loop (``agents.learn.rollout``).

A run's counters and schedule are one :class:`TrainState`; each part is a
:class:`~agents.learn.rollout.RolloutHook` given that state and what else it needs:
:class:`Learning` stores transitions and updates the agent, :class:`EpisodeLog` writes
the episode rows, the progress bar and the board, :class:`Stopping` feeds the stop rule
and says whether another episode follows, :class:`PeriodicEvaluation` evaluates on fixed
seeds when due, and :class:`Checkpointing` writes the checkpoint when due, at the end
and on SIGINT / SIGTERM. ``agents.learn.train`` composes them in that order, which is the
order the events of one step or episode end must happen in.
"""

from __future__ import annotations

import json
import logging
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from agents.env.outcome import flags
from agents.env.sar_env import SarEnv
from agents.interrupt import Interrupted, StopSignals
from agents.learn.eval_seeds import EVAL_SEED_BASE
from agents.learn.rollout import Episode, RolloutHook, Transition
from agents.learn.run_folder import EPISODE_FIELDS, EVAL_FIELDS, Board, write_csv_rows
from agents.learn.stopping import StopRule
from agents.learn.td3 import TD3Agent
from agents.learn.torch_files import save_atomic

log = logging.getLogger("agents.learn.train")

RECENT_EPISODES = 100
"""Training episodes behind the success rate and mean return on the bar and the board."""


class TrainingInterrupted(Interrupted):
    """SIGINT or SIGTERM stopped training; the checkpoint to resume from is saved."""

    def __init__(self, signum: int, checkpoint: Path, step: int, steps: int) -> None:
        super().__init__(signum)
        self.checkpoint = checkpoint
        self.step = step
        self.steps = steps


@dataclass
class TrainState:
    """The counters and schedule of a run: what its checkpoint keeps besides networks,
    buffer, generators and the episode in progress."""

    next_ckpt: int
    next_eval: int
    step: int = 0
    episode: int = 0
    eval_rows: int = 0
    wall_s: float = 0.0
    pending_eval: bool = False
    """An evaluation is due before the next episode starts (set while it runs)."""
    recent: deque[tuple[float, bool]] = field(default_factory=lambda: deque(maxlen=RECENT_EPISODES))
    """(return, success) of the last training episodes."""
    losses: dict[str, torch.Tensor] = field(default_factory=dict)
    """The latest update's losses (not kept: the board shows them, nothing reads them)."""
    t_start: float = 0.0

    @classmethod
    def from_checkpoint(
        cls, ck: dict[str, Any], checkpoint_every: int, eval_every: int
    ) -> TrainState:
        """The state a checkpoint saved (older checkpoints have no schedule: the next
        multiples of the periods)."""
        counters = ck["counters"]
        step = counters["step"]
        saved = ck.get("schedule", {})
        state = cls(
            next_ckpt=saved.get("next_ckpt", (step // checkpoint_every + 1) * checkpoint_every),
            next_eval=saved.get("next_eval", (step // eval_every + 1) * eval_every),
            step=step,
            episode=counters["episode"],
            eval_rows=counters["eval_rows"],
            wall_s=counters["wall_s"],
            pending_eval=bool(saved.get("pending_eval", False)),
        )
        state.recent.extend(tuple(x) for x in ck["recent"])
        return state

    def start_clock(self) -> None:
        """Count wall time from now on top of what the run has taken so far."""
        self.t_start = time.perf_counter() - self.wall_s

    def elapsed(self) -> float:
        """Wall seconds of the run so far (resumed runs included)."""
        return time.perf_counter() - self.t_start

    def counters(self) -> dict[str, Any]:
        """The counters as the checkpoint keeps them."""
        return {
            "step": self.step,
            "episode": self.episode,
            "eval_rows": self.eval_rows,
            "wall_s": self.wall_s,
        }

    def schedule(self) -> dict[str, Any]:
        """The schedule as the checkpoint keeps it."""
        return {
            "next_ckpt": self.next_ckpt,
            "next_eval": self.next_eval,
            "pending_eval": self.pending_eval,
        }

    def success_rate(self) -> float:
        """Success rate of the recent training episodes."""
        return float(np.mean([s for _, s in self.recent]))


class Learning(RolloutHook):
    """Stores each transition, counts the step, updates the agent once it is ready (one
    update per step, as TD3); counts each ended episode."""

    def __init__(self, agent: TD3Agent, buffer: Any, state: TrainState) -> None:
        self.agent = agent
        self.buffer = buffer
        self.state = state

    def on_step(self, ep: Episode, t: Transition) -> None:
        self.buffer.add(t.obs, t.action, t.reward, t.next_obs, t.terminated, t.label)
        self.state.step += 1
        if self.agent.ready_to_update(self.buffer):
            self.state.losses = self.agent.update(self.buffer, t.next_label)

    def on_episode(self, ep: Episode) -> None:
        state = self.state
        state.episode += 1
        state.wall_s = state.elapsed()
        state.recent.append((ep.ret, flags(ep.outcome)["success"]))


class EpisodeLog(RolloutHook):
    """One ``episodes.csv`` row per training episode, the progress bar and the board."""

    def __init__(self, out: Path, state: TrainState, bar: tqdm, board: Board) -> None:
        self.path = out / "episodes.csv"
        self.state = state
        self.bar = bar
        self.board = board

    def on_step(self, ep: Episode, t: Transition) -> None:
        self.bar.update(1)

    def on_episode(self, ep: Episode) -> None:
        state = self.state
        info = ep.info
        ended = flags(ep.outcome)
        row = {
            "episode": state.episode,
            "step": state.step,
            "world_seed": ep.world_seed,
            "return": round(ep.ret, 4),
            "length": ep.length,
            **{k: int(v) for k, v in ended.items() if k in EPISODE_FIELDS},
            "flee_events": info["flee_events"],
            "path_length_m": round(info["path_length_m"], 2),
            "energy_j": round(info["energy_j"], 1),
            "discomfort_events": info["discomfort_events"],
            "wall_s": round(state.wall_s, 2),
        }
        write_csv_rows(self.path, EPISODE_FIELDS, [row])
        success = state.success_rate()
        mean_ret = float(np.mean([r for r, _ in state.recent]))
        self.bar.set_postfix(ret=f"{mean_ret:.1f}", success=f"{success:.0%}", ep=state.episode)
        scalars = {"train/return": ep.ret, "train/success_rate_100": success}
        scalars.update({f"loss/{k}": float(v) for k, v in state.losses.items()})
        self.board.scalars(state.step, **scalars)


class Stopping(RolloutHook):
    """Feeds each ended episode to the stop rule; ``seeds`` yields while it lets the run go on."""

    def __init__(self, rule: StopRule, state: TrainState) -> None:
        self.rule = rule
        self.state = state

    def on_episode(self, ep: Episode) -> None:
        self.rule.add(self.state.step, self.state.recent[-1][1])

    @property
    def finishing(self) -> bool:
        """Whether the run stops at its present step."""
        return self.rule.reason(self.state.step) is not None

    def seeds(self) -> Iterator[None]:
        """One seed (None: the environment's own generator) per episode still to fly;
        a run ends with its episode, so the last checkpoint and evaluation are at the end."""
        while not self.finishing:
            yield None


class Checkpointing(RolloutHook):
    """Writes ``checkpoint.pt``: at the first episode end after every ``every`` steps, when
    the run finishes, and at once when a stop signal has come (then raises
    ``TrainingInterrupted``)."""

    def __init__(
        self,
        path: Path,
        every: int,
        train_config: dict[str, Any],
        agent: TD3Agent,
        buffer: Any,
        env: SarEnv,
        state: TrainState,
        stopping: Stopping,
        stops: StopSignals,
        steps: int,
    ) -> None:
        self.path = path
        self.every = every
        self.train_config = train_config
        self.agent = agent
        self.buffer = buffer
        self.env = env
        self.state = state
        self.stopping = stopping
        self.stops = stops
        self.steps = steps

    def on_start(self, ep: Episode) -> None:
        self._stop_if_signalled(ep)

    def on_step(self, ep: Episode, t: Transition) -> None:
        if not t.done:
            self._stop_if_signalled(ep)

    def on_episode(self, ep: Episode) -> None:
        self.between_episodes()

    def between_episodes(self) -> None:
        """The checkpoint after an episode (and its evaluation), when due or finishing."""
        state = self.state
        if state.step >= state.next_ckpt or self.stopping.finishing:
            state.next_ckpt += self.every
            self.save(None)

    def interrupted(self, signum: int) -> TrainingInterrupted:
        """The error that ends the run after a stop signal."""
        return TrainingInterrupted(signum, self.path, self.state.step, self.steps)

    def _stop_if_signalled(self, ep: Episode) -> None:
        if self.stops.received is not None:
            self.save(ep)
            raise self.interrupted(self.stops.received)

    def save(self, episode: Episode | None) -> None:
        """Write everything to resume from; ``episode`` None: between episodes, reset pending."""
        state = self.state
        state.wall_s = state.elapsed()
        env = self.env
        if episode is None:
            env_rng = env.np_random.bit_generator.state
        else:
            env_rng = episode.env_rng if episode.env_rng is not None else {}
        agent = self.agent
        save_atomic(
            {
                "train_config": self.train_config,
                "agent": agent.state_dict(),
                "buffer": self.buffer.state_dict(),
                "env_rng": env_rng,
                "counters": state.counters(),
                "recent": list(state.recent),
                "episode": episode_state(episode),
                "schedule": state.schedule(),
                "stop_rule": self.stopping.rule.state_dict(),
                "obs_dim": agent.obs_dim,
                "action_low": agent.low.tolist(),
                "action_high": agent.high.tolist(),
            },
            self.path,
        )


def episode_state(ep: Episode | None) -> dict[str, Any]:
    """How the episode in progress was reset and the actions taken since (None: no episode)."""
    actions = [] if ep is None else ep.actions
    tensor = torch.from_numpy(np.array(actions, np.float32).reshape(-1, 2))
    obs = None if ep is None or ep.length == 0 else torch.from_numpy(np.array(ep.obs, np.float32))
    return {
        "reset_seed": None if ep is None else ep.reset_seed,
        "actions": tensor,
        "return": 0.0 if ep is None else ep.ret,
        "obs": obs,
    }


class PeriodicEvaluation(RolloutHook):
    """Every ``every`` steps (at the next episode end) and when the run finishes,
    ``episodes`` greedy episodes on ``mission`` from fixed seeds, one ``eval.csv`` row.

    ``run(env, agent, episodes, seed_base)`` flies them (``evaluate.run_episodes``).
    A stop signal during the evaluation saves a checkpoint that evaluates again on resume.
    """

    def __init__(
        self,
        every: int,
        episodes: int,
        mission: str,
        run: Callable[..., dict[str, Any]],
        out: Path,
        agent: TD3Agent,
        state: TrainState,
        stopping: Stopping,
        checkpointing: Checkpointing,
        stops: StopSignals,
        board: Board,
    ) -> None:
        self.every = every
        self.episodes = episodes
        self.mission = mission
        self.run = run
        self.path = out / "eval.csv"
        self.agent = agent
        self.state = state
        self.stopping = stopping
        self.checkpointing = checkpointing
        self.stops = stops
        self.board = board
        self.env: SarEnv | None = None

    def on_episode(self, ep: Episode) -> None:
        state = self.state
        if state.step >= state.next_eval or self.stopping.finishing:
            state.next_eval += self.every
            state.pending_eval = True
        self.run_pending()

    def run_pending(self) -> None:
        """Evaluate now if an evaluation is pending."""
        state = self.state
        if not state.pending_eval:
            return
        if self.env is None:
            self.env = SarEnv(self.mission, ahp=False)
        try:
            with self.stops.raising():
                stats = self.run(self.env, self.agent, self.episodes, EVAL_SEED_BASE)
        except Interrupted as exc:
            self.checkpointing.save(None)
            raise self.checkpointing.interrupted(exc.signum) from None
        state.pending_eval = False
        self._row(stats)

    def _row(self, stats: dict[str, Any]) -> None:
        state = self.state
        erow = {
            "step": state.step,
            "episode": state.episode,
            "episodes": self.episodes,
            "success_rate": stats["success_rate"],
            "collision_rate": stats["collision_rate"],
            "human_failure_rate": stats["human_failure_rate"],
            "mean_return": stats["mean_reward"],
            "wall_s": round(state.elapsed(), 2),
        }
        write_csv_rows(self.path, EVAL_FIELDS, [erow])
        state.eval_rows += 1
        self.board.scalars(
            state.step, **{f"eval/{k}": v for k, v in erow.items() if k.endswith("rate")}
        )
        log.info("eval at %d: %s", state.step, json.dumps(erow))

    def close(self) -> None:
        """Close the evaluation environment, if one was opened."""
        if self.env is not None:
            self.env.close()
