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
last. A hook is a :class:`RolloutHook` (an object with its own state, as SB3's callbacks
are) or, for a one-off, a plain callable per event; hooks run in the order given. A hook
ends the loop early by raising :class:`StopRollout`; any other exception propagates.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.env.outcome import Outcome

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


class RolloutHook:
    """What :func:`rollout` calls around the episodes it flies; each event does nothing
    unless a hook overrides it."""

    def on_start(self, ep: Episode) -> None:
        """Before the first step of ``ep`` (or of the episode in progress it resumes)."""

    def on_step(self, ep: Episode, t: Transition) -> None:
        """After each step of ``ep``; ``t`` is the step."""

    def on_episode(self, ep: Episode) -> None:
        """After the last step of ``ep``."""


def rollout(
    env: Any,
    act: Policy,
    seeds: Iterable[int | None],
    *,
    on_start: Callable[[Episode], None] | None = None,
    on_step: Callable[[Episode, Transition], None] | None = None,
    on_episode: Callable[[Episode], None] | None = None,
    hooks: Sequence[RolloutHook] = (),
    first: Episode | None = None,
    keep_rng: bool = False,
) -> int:
    """Fly ``first`` (an episode in progress) to its end, then one episode per seed.

    ``act(obs)`` chooses each action. ``seeds`` is read lazily, one seed when the next
    episode is about to start, so a generator can decide from what the hooks counted
    whether another episode follows. The callables ``on_start``, ``on_step`` and
    ``on_episode`` run before ``hooks``. Returns the number of episodes ended.
    """
    starts = [f for f in (on_start, *(h.on_start for h in hooks)) if f is not None]
    steps = [f for f in (on_step, *(h.on_step for h in hooks)) if f is not None]
    ends = [f for f in (on_episode, *(h.on_episode for h in hooks)) if f is not None]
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
            for start in starts:
                start(ep)
            while not ep.done:
                t = ep.step(act(ep.obs))
                for on_t in steps:
                    on_t(ep, t)
            ended += 1
            for end in ends:
                end(ep)
            ep = None
    except StopRollout:
        return ended


def fly_episodes(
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
