"""Short TD3 runs on the real simulator learn to approach the survivor, for three seeds.

``missions/near.toml`` is the open field with the survivor 15-30 m away and 100-step
episodes. After 16k steps (about two minutes on one core) Table II's TD3 closes
several times more of the distance than a uniformly random policy on the same fixed
episodes, whatever the seed (measured on the current reward: seeds 1 and 2 gain 18.7
and 19.4 m of about 22 m against random's 1.7 m, and seed 0 passes too; on the first
grid's reward 9.3, 9.3 and 21.4 m, and an earlier draft of the current one, with R_t
at 10 m/s and the hover power in R_e, gained 4.5 m for seed 0 and failed). Arriving,
slowly enough, takes far longer for most seeds (docs/TRAINING.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import train_config

from agents.env.sar_env import SarEnv
from agents.learn.policy_io import load_policy
from agents.learn.train import train

SEEDS = range(3_000_000, 3_000_012)


class _Uniform:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)


def _score(env: SarEnv, policy) -> tuple[float, float]:
    """Mean return and mean closest approach gained (start distance - closest distance)."""
    returns, gains = [], []
    for seed in SEEDS:
        obs, info = env.reset(seed=seed)
        start = closest = info["survivor_distance_m"]
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy.act(obs, explore=False))
            total += reward
            closest = min(closest, info["survivor_distance_m"])
            done = terminated or truncated
        returns.append(total)
        gains.append(start - closest)
    return float(np.mean(returns)), float(np.mean(gains))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_short_td3_run_beats_random(tmp_path: Path, seed: int) -> None:
    cfg = train_config(
        tmp_path / "run",
        16000,
        algo="td3",
        mission="near",
        seed=seed,
        checkpoint_every=10**9,
        eval_episodes=1,
        eval_mission="near",
    )
    train(cfg)
    agent, _ = load_policy(tmp_path / "run" / "policy.pt")
    env = SarEnv("near", ahp=False)
    try:
        random_return, random_gain = _score(env, _Uniform(0))
        trained_return, trained_gain = _score(env, agent)
    finally:
        env.close()
    print(f"seed {seed}: trained gain {trained_gain:.1f} m, random {random_gain:.1f} m")
    assert trained_gain > 3.0 * random_gain and trained_gain > random_gain + 5.0, (
        trained_gain,
        random_gain,
        trained_return,
        random_return,
    )
