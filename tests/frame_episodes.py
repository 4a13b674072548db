"""Episodes of a fixed policy, summarised for the mission-frame regression fixture.

The policy is ``tests/data/flight_policy.pt`` (the first grid's AHP-TD3, seed 0), so
the fixture does not change when the shipped policy does.

``python tests/frame_episodes.py`` records ``tests/data/shipped_e2_episodes.json``
from the code as it is; ``test_mission_frame_episodes`` flies the same episodes
and compares. Each episode keeps its outcome, length, return, a digest of every
observation and action (float32 bytes) and the observations of every 25th step.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import torch

from agents.env.sar_env import SarEnv
from agents.learn.policy_io import load_policy
from agents.learn.rollout import Episode, greedy

FIXTURE = Path(__file__).parent / "data" / "shipped_e2_episodes.json"
FLIGHT_POLICY = Path(__file__).parent / "data" / "flight_policy.pt"
SEEDS = (1_000_000, 1_000_001, 1_000_002)
EVERY = 25


def _summary(env: SarEnv, act, seed: int) -> dict:
    ep = Episode(env, seed)
    obs = [np.asarray(ep.obs, np.float32)]
    while not ep.done:
        ep.step(act(ep.obs))
        obs.append(np.asarray(ep.obs, np.float32))
    all_obs = np.stack(obs)
    actions = np.stack(ep.actions).astype(np.float32)
    last = len(all_obs) - 1
    return {
        "seed": seed,
        "outcome": str(ep.outcome.value if ep.outcome else None),
        "steps": ep.length,
        "return": float(ep.ret),
        "obs_sha256": hashlib.sha256(all_obs.tobytes()).hexdigest(),
        "actions_sha256": hashlib.sha256(actions.tobytes()).hexdigest(),
        "obs": {str(i): all_obs[i].tolist() for i in [*range(0, last, EVERY), last]},
    }


def fly_episodes(endpoint: str | None = None, seeds: tuple[int, ...] = SEEDS) -> list[dict]:
    """Fly the fixed policy greedily on e2 for ``seeds``; one summary per episode."""
    torch.set_num_threads(1)
    agent, _ = load_policy(FLIGHT_POLICY)
    env = SarEnv("e2", endpoint=endpoint, periods_per_step=1)  # as the policy was trained
    try:
        return [_summary(env, greedy(agent), seed) for seed in seeds]
    finally:
        env.close()


if __name__ == "__main__":
    episodes = fly_episodes()
    FIXTURE.write_text(json.dumps({"mission": "e2", "episodes": episodes}, indent=0) + "\n")
    for e in episodes:
        print(e["seed"], e["outcome"], e["steps"], e["return"], file=sys.stderr)
