"""agents.learn.rollout: hooks in order, stopping mid-episode, the SER label protocol, replay."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.env.sar_env import SarEnv
from agents.learn.rollout import Episode, StopRollout, Transition, fly_episodes, rollout


class Countdown:
    """An episode of ``length`` steps; the observation counts them; no labels."""

    def __init__(self, length: int) -> None:
        self.length = length
        self.unwrapped = self
        self.n = 0

    def reset(self, *, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self.n = 0
        return np.zeros(1), {"world_seed": seed}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.n += 1
        return np.array([self.n]), 1.0, self.n >= self.length, False, {}


def test_hooks_run_in_order_and_a_hook_can_stop_the_loop() -> None:
    env, calls = Countdown(3), []

    def on_step(ep: Episode, t: Transition) -> None:
        calls.append(("step", ep.world_seed, ep.length, t.done, t.label, t.next_label))

    n = rollout(
        env,
        lambda obs: np.zeros(2),
        [7, 8],
        on_start=lambda ep: calls.append(("start", ep.world_seed)),
        on_step=on_step,
        on_episode=lambda ep: calls.append(("end", ep.world_seed, ep.ret)),
    )
    assert n == 2 and calls[:5] == [
        ("start", 7),
        ("step", 7, 1, False, 0, 0),
        ("step", 7, 2, False, 0, 0),
        ("step", 7, 3, True, 0, 0),
        ("end", 7, 3.0),
    ]
    assert calls[5] == ("start", 8) and len(calls) == 10

    def stop_at_4(ep: Episode, t: Transition) -> None:
        stop_at_4.steps += 1
        if stop_at_4.steps == 4:
            raise StopRollout

    stop_at_4.steps = 0
    assert rollout(env, lambda obs: np.zeros(2), iter(lambda: None, 0), on_step=stop_at_4) == 1
    (ep,) = fly_episodes(env, lambda obs: np.ones(2), [5])
    assert ep.done and ep.length == 3 and ep.reset_seed == 5 and len(ep.actions) == 3


def test_label_protocol_and_exact_replay() -> None:
    env = SarEnv("near", ahp=False)
    try:
        env.reset(seed=3)
        ep = Episode(env, keep_rng=True)
        assert ep.label == env.label and ep.env_rng is not None
        rng = np.random.default_rng(0)
        for _ in range(30):
            before = env.label
            t = ep.step(rng.uniform(-1, 1, 2).astype(np.float32))  # as a policy acts
            assert t.label == before and t.next_label == env.label == t.info["label"]
            if t.done:
                break
        again_rng = ep.env_rng
        env.np_random.bit_generator.state = again_rng
        again = Episode(env, keep_rng=True)
        for a in ep.actions:
            again.step(a)
        assert again.world_seed == ep.world_seed and np.array_equal(again.obs, ep.obs)
        assert again.ret == ep.ret and again.label == ep.label
    finally:
        env.close()
