"""What similarity-based experience replay feeds the learner, measured on a saved run (JSON).

Loads a training checkpoint (networks and replay buffer) and draws SER batches the way
an update does: for a context label, E_s from the experiences with that label and E_r
uniformly, keeping per element whichever has the larger |TD error|. Context labels are
drawn as the buffer holds them (the states the agent was in). It reports how often E_s
wins, how much larger the chosen batch's |TD error| is than a uniform batch's, and how
often the chosen experience shares the context's label, against a uniform batch.

    python tools/ser_batches.py runs/reproduce/ahp_td3_s0/checkpoint.pt --updates 200
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces

from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.td3 import TD3Agent
from agents.learn.torch_files import load_dict
from sar_common.cli_help import HelpFormatter


def load_run(path: str | Path) -> tuple[TD3Agent, object, dict]:
    """The agent and replay buffer of a checkpoint written by ``agents.learn.train``."""
    ck = load_dict(path, "checkpoint")
    algo = load_algorithm_config(ck["train_config"]["algo"])
    obs_space = spaces.Box(-np.inf, np.inf, (int(ck["obs_dim"]),), np.float32)
    act_space = spaces.Box(
        np.array(ck["action_low"], np.float32), np.array(ck["action_high"], np.float32)
    )
    agent = TD3Agent.from_spaces(obs_space, act_space, algo, seed=0)
    agent.load_state_dict(ck["agent"])
    buffer = agent.make_buffer(n_labels=4, seed=0)
    buffer.load_state_dict(ck["buffer"])
    return agent, buffer, ck


def measure(agent: TD3Agent, buffer, updates: int, seed: int = 0) -> dict[str, object]:
    """Statistics of ``updates`` SER selections against uniform batches of the same size."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    b = agent.config.batch_size
    stored = buffer.gather(buffer.sample_indices(len(buffer))).label.numpy()
    chose_s, err_chosen, err_uniform, match_chosen, match_uniform = [], [], [], [], []
    for _ in range(updates):
        label = int(rng.choice(stored))
        batch_s, batch_r = buffer.sample_label(label, b), buffer.sample(b)
        chosen, _, mask = agent.ser_select(batch_s, batch_r)
        uniform = buffer.sample(b)
        chose_s.append(mask.float().mean().item())
        err_chosen.append(agent.td_errors(chosen).mean().item())
        err_uniform.append(agent.td_errors(uniform).mean().item())
        match_chosen.append((chosen.label == label).float().mean().item())
        match_uniform.append((uniform.label == label).float().mean().item())
    counts = np.bincount(stored.astype(int), minlength=4)
    return {
        "buffer_size": len(buffer),
        "label_share": [round(float(c) / counts.sum(), 3) for c in counts],
        "updates": updates,
        "batch_size": b,
        "similar_chosen_fraction": round(float(np.mean(chose_s)), 3),
        "td_error_chosen": round(float(np.mean(err_chosen)), 4),
        "td_error_uniform": round(float(np.mean(err_uniform)), 4),
        "td_error_ratio": round(float(np.mean(err_chosen) / np.mean(err_uniform)), 3),
        "label_match_chosen": round(float(np.mean(match_chosen)), 3),
        "label_match_uniform": round(float(np.mean(match_uniform)), 3),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("checkpoint", help="a training run's checkpoint.pt")
    ap.add_argument("--updates", type=int, default=200, help="SER selections to measure")
    ap.add_argument("--seed", type=int, default=0, help="seed of the batch sampler")
    args = ap.parse_args(argv)
    if args.updates < 1:
        ap.error("--updates must be at least 1")
    if not Path(args.checkpoint).is_file():
        ap.error(f"no checkpoint at {args.checkpoint}")
    agent, buffer, ck = load_run(args.checkpoint)
    out = {
        "checkpoint": args.checkpoint,
        "algo": ck["train_config"]["algo"],
        "step": ck["counters"]["step"],
        **measure(agent, buffer, args.updates, args.seed),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
