"""A minimal gymnasium loop for ``TD3Agent``: train and score it on any gymnasium env.

Used to check the agent against other implementations on standard tasks
(``tools/check_pendulum.py``, ``tests/test_td3.py``), on ``agents.learn.rollout``'s loop.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

from agents.learn.replay import ReplayBuffer
from agents.learn.rollout import Episode, StopRollout, Transition, fly_episodes, greedy, rollout
from agents.learn.td3 import TD3Agent


def train_gym(
    env: Any,
    agent: TD3Agent,
    buffer: ReplayBuffer,
    total_steps: int,
    seed: int = 0,
    callback: Callable[[int], None] | None = None,
) -> list[float]:
    """Minimal off-policy loop for a gymnasium env: act, store, update once per step.

    The first episode resets with ``seed``, the rest from the env's generator. The
    label of the state an action was taken in is stored with the experience and the
    label of the state it led to drives SER (``agents.learn.rollout``'s protocol; 0 for an
    env without labels). ``callback(step)`` runs after every step (e.g. periodic
    evaluation). Returns the returns of the episodes that ended.
    """
    returns: list[float] = []
    steps = 0

    def on_step(ep: Episode, t: Transition) -> None:
        nonlocal steps
        buffer.add(t.obs, t.action, float(t.reward), t.next_obs, bool(t.terminated), t.label)
        steps += 1
        if agent.ready_to_update(buffer):
            agent.update(buffer, t.next_label)
        if callback is not None:
            callback(steps)
        if steps >= total_steps:
            raise StopRollout

    if total_steps > 0:
        rollout(
            env,
            lambda obs: agent.act(obs, explore=True),
            itertools.chain([seed], itertools.repeat(None)),
            on_step=on_step,
            on_episode=lambda ep: returns.append(ep.ret),
        )
    return returns


def evaluate_gym(env: Any, agent: TD3Agent, episodes: int, seed: int) -> float:
    """Mean undiscounted return of the deterministic policy over `episodes` episodes."""
    total = 0.0

    def on_step(ep: Episode, t: Transition) -> None:
        nonlocal total
        total += float(t.reward)

    fly_episodes(env, greedy(agent), range(seed, seed + episodes), on_step)
    return total / max(1, episodes)
