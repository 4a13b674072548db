"""Saving and loading trained policies: a small actor-only file for flying, evaluating, shipping."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from .config import AlgorithmConfig
from .td3 import TD3Agent


def save_policy(agent: TD3Agent, path: str | os.PathLike[str], card: dict[str, Any]) -> Path:
    """Write the actor's weights with its configuration and a card of how it was trained."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {
            "format": "uav-sar-sim policy 1",
            "config": agent.config.to_dict(),
            "obs_dim": agent.obs_dim,
            "action_low": agent.low.tolist(),
            "action_high": agent.high.tolist(),
            "actor": {k: v.clone() for k, v in agent.actor.state_dict().items()},
            "card": card,
        },
        path,
    )
    return path


def load_policy(path: str | os.PathLike[str]) -> tuple[TD3Agent, dict[str, Any]]:
    """An agent whose actor is the saved one (critics untrained), and the card.

    Accepts a policy file or a training checkpoint.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such policy or checkpoint")
    data = torch.load(path, map_location="cpu", weights_only=False)
    if "agent" in data:  # a training checkpoint
        agent_state = data["agent"]
        cfg = AlgorithmConfig(**_config(agent_state["config"]))
        agent = TD3Agent(data["obs_dim"], data["action_low"], data["action_high"], cfg)
        agent.load_state_dict(agent_state)
        return agent, data.get("card", {})
    if data.get("format") != "uav-sar-sim policy 1":
        raise ValueError(f"{path}: not a uav-sar-sim policy file")
    cfg = AlgorithmConfig(**_config(data["config"]))
    agent = TD3Agent(data["obs_dim"], data["action_low"], data["action_high"], cfg)
    agent.actor.load_state_dict(data["actor"])
    return agent, data.get("card", {})


def _config(d: dict[str, Any]) -> dict[str, Any]:
    d = dict(d)
    d["hidden_sizes"] = tuple(d["hidden_sizes"])
    return d
