"""The one episode loop: training, evaluation, the tools and the tests fly episodes with it.

An :class:`Episode` is one episode of a gymnasium environment from its reset. It steps
the environment and keeps the return, the actions taken (so the episode can be flown
again exactly) and the SER context label of the current state. The label protocol:
a step's ``info["label"]`` is the label of the state the step led to; before the first
step, the environment's ``label`` attribute gives the reset state's (0 for an
environment without labels). A transition carries both: ``label``, the context the
action was taken in (stored with the experience), and ``next_label``, the context of
the update that follows the step.

:func:`rollout` flies one episode per seed to its end and calls the hooks: ``on_start``
before an episode's first step, ``on_step`` after every step, ``on_episode`` after its
last. A hook ends the loop early by raising :class:`StopRollout`; any other exception
propagates.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .outcome import Outcome

Policy = Callable[[np.ndarray], np.ndarray]


class StopRollout(Exception):  # noqa: N818 (a signal to the loop, not an error)
    """Raised by a hook to end :func:`rollout` at once, mid-episode if need be."""


@dataclass(frozen=True)
class Transition:
    """One environment step and the SER labels around it."""

    obs: np.ndarray
    action: np.ndarray
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    info: dict[str, Any]
    label: int
    next_label: int

    @property
    def done(self) -> bool:
        return bool(self.terminated or self.truncated)


_END = object()


def _reset_label(env: Any) -> int:
    return int(getattr(env.unwrapped, "label", 0))


class Episode:
    """One episode from its reset: current observation and info, return, actions, label.

    ``seed`` None lets the environment's own generator choose the world; ``keep_rng``
    then records that generator's state before the reset (``env_rng``), which with the
    actions (kept as float32, as a policy gives them) is enough to fly the episode again.
    """

    def __init__(self, env: Any, seed: int | None = None, keep_rng: bool = False) -> None:
        self.env = env
        self.reset_seed = seed
        self.env_rng: dict[str, Any] | None = None
        if keep_rng and seed is None:
            self.env_rng = copy.deepcopy(env.np_random.bit_generator.state)
        self.obs, self.info = env.reset(seed=seed)
        self.reset_info: dict[str, Any] = self.info
        self.label = _reset_label(env)
        self.ret = 0.0
        self.actions: list[np.ndarray] = []
        self.done = False

    @property
    def length(self) -> int:
        return len(self.actions)

    @property
    def world_seed(self) -> int | None:
        return self.reset_info.get("world_seed")

    @property
    def outcome(self) -> Outcome | None:
        """How the episode ended (SarEnv's ``info["outcome"]``), None while it goes on."""
        return self.info.get("outcome")

    def step(self, action: np.ndarray) -> Transition:
        """Step the environment with ``action``; the episode is ``done`` after its last step."""
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        next_label = int(info.get("label", 0))
        t = Transition(
            self.obs, action, reward, next_obs, terminated, truncated, info, self.label, next_label
        )
        self.actions.append(np.asarray(action, np.float32).copy())
        self.ret += reward
        self.obs, self.info, self.label = next_obs, info, next_label
        self.done = t.done
        return t


def rollout(
    env: Any,
    act: Policy,
    seeds: Iterable[int | None],
    *,
    on_start: Callable[[Episode], None] | None = None,
    on_step: Callable[[Episode, Transition], None] | None = None,
    on_episode: Callable[[Episode], None] | None = None,
    first: Episode | None = None,
    keep_rng: bool = False,
) -> int:
    """Fly ``first`` (an episode in progress) to its end, then one episode per seed.

    ``act(obs)`` chooses each action. ``seeds`` is read lazily, one seed when the next
    episode is about to start, so a generator can decide from what the hooks counted
    whether another episode follows. Returns the number of episodes ended.
    """
    ended = 0
    ep = first
    remaining = iter(seeds)
    try:
        while True:
            if ep is None:
                seed = next(remaining, _END)
                if seed is _END:
                    return ended
                ep = Episode(env, seed, keep_rng)  # type: ignore[arg-type]
            if on_start is not None:
                on_start(ep)
            while not ep.done:
                t = ep.step(act(ep.obs))
                if on_step is not None:
                    on_step(ep, t)
            ended += 1
            if on_episode is not None:
                on_episode(ep)
            ep = None
    except StopRollout:
        return ended


def fly(
    env: Any,
    act: Policy,
    seeds: Iterable[int | None],
    on_step: Callable[[Episode, Transition], None] | None = None,
) -> list[Episode]:
    """Fly one episode per seed; the ended episodes (final ``info``, ``ret``, ``actions``)."""
    done: list[Episode] = []
    rollout(env, act, seeds, on_step=on_step, on_episode=done.append)
    return done


def greedy(agent: Any) -> Policy:
    """The deterministic policy of an agent with ``act(obs, explore=...)``."""
    return lambda obs: agent.act(obs, explore=False)
