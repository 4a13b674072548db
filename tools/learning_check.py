"""A quick learning check: TD3 on a mission, deterministic evaluation every 10k steps, JSON lines.

The training loop of ``agents.learn.train`` without checkpoints or logs, with the per-step
turn limit and the exploration noise as arguments, and the share of saturated
actions (|a| > 0.99) over states from the buffer, which tells a policy stuck at the
tanh limits apart from one that is still learning.

    python tools/learning_check.py missions/open.toml 45 0.1 30000 near45 [policy.pt]

With a sixth argument the final policy is saved there (``agents.learn.policy_io``).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys
import time

import numpy as np
import torch

from agents.env.sar_env import SarEnv
from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.evaluate import run_episodes
from agents.learn.policy_io import save_policy
from agents.learn.rollout import Episode, StopRollout, Transition, rollout
from agents.learn.td3 import TD3Agent


def main(argv: list[str]) -> int:
    mission, turn, noise, steps, tag = (
        argv[0],
        float(argv[1]),
        float(argv[2]),
        int(argv[3]),
        argv[4],
    )
    torch.set_num_threads(1)
    env = SarEnv(mission, ahp=False, max_turn_deg=turn)
    ev_env = SarEnv(mission, ahp=False, max_turn_deg=turn)
    cfg = dataclasses.replace(load_algorithm_config("td3"), exploration_noise=noise)
    agent = TD3Agent.from_spaces(env.observation_space, env.action_space, cfg, seed=0)
    buf = agent.make_buffer(seed=1)
    t = time.perf_counter()
    steps_done = 0

    def on_step(ep: Episode, tr: Transition) -> None:
        nonlocal steps_done
        buf.add(tr.obs, tr.action, tr.reward, tr.next_obs, tr.terminated, tr.label)
        if agent.ready_to_update(buf):
            agent.update(buf, tr.next_label)
        steps_done += 1
        if steps_done % 10000 == 0:
            ev = run_episodes(ev_env, agent, 10, 500)
            rows = range(0, len(buf), max(1, len(buf) // 200))
            acts = np.array([agent.act(buf.obs[i].numpy(), explore=False) for i in rows])
            print(
                json.dumps(
                    {
                        "tag": tag,
                        "step": steps_done,
                        "s": round(time.perf_counter() - t),
                        "ret": round(ev["mean_reward"], 1),
                        "success": ev["success_rate"],
                        "timeout": ev["timeout_rate"],
                        "sat": float(np.mean(np.abs(acts) > 0.99)),
                    }
                ),
                flush=True,
            )
        if steps_done >= steps:
            raise StopRollout

    if steps > 0:
        explore = lambda obs: agent.act(obs, explore=True)  # noqa: E731
        rollout(env, explore, itertools.chain([0], itertools.repeat(None)), on_step=on_step)
    if len(argv) > 5:
        save_policy(agent, argv[5], {"algo": "td3", "mission": mission, "steps": steps})
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
