"""Saving and loading trained policies: a small actor-only file for flying, evaluating, shipping.

Both kinds of file, policy and training checkpoint, hold only tensors and plain
data and are read with ``torch.load(weights_only=True)`` (``agents.learn.torch_files``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.learn.algorithm_config import AlgorithmConfig
from agents.learn.td3 import TD3Agent
from agents.learn.torch_files import FileError, load_dict, save_atomic

POLICY_FORMAT = "uav-sar-sim policy 1"


def save_policy(agent: TD3Agent, path: str | os.PathLike[str], card: dict[str, Any]) -> Path:
    """Write the actor's weights with its configuration and a card of how it was trained."""
    return save_atomic(
        {
            "format": POLICY_FORMAT,
            "config": agent.config.to_dict(),
            "obs_dim": agent.obs_dim,
            "action_low": agent.low.tolist(),
            "action_high": agent.high.tolist(),
            "actor": {k: v.clone() for k, v in agent.actor.state_dict().items()},
            "card": card,
        },
        path,
    )


def load_policy(path: str | os.PathLike[str]) -> tuple[TD3Agent, dict[str, Any]]:
    """An agent whose actor is the saved one (critics untrained), and the card.

    Accepts a policy file or a training checkpoint; raises ``FileError`` (one line,
    naming the file) for anything else.
    """
    path = Path(path)
    data = load_dict(path, "policy")
    if "agent" in data and "buffer" in data:  # a training checkpoint
        return _loaded(path, lambda: _checkpoint_agent(data)), data.get("card", {})
    if data.get("format") != POLICY_FORMAT:
        raise FileError(
            f"{path}: not a policy file (neither a uav-sar-sim policy nor a checkpoint)"
        )
    return _loaded(path, lambda: _policy_agent(data)), data.get("card", {})


def card_periods(card: dict[str, Any]) -> int:
    """The control periods per action the policy was trained with (its card's
    ``periods_per_step``); 1 for a card written before the field, when every policy acted
    each control period."""
    periods = card.get("periods_per_step", 1)
    if isinstance(periods, bool) or not isinstance(periods, int) or periods < 1:
        raise FileError(f"policy card: periods_per_step must be an integer >= 1, got {periods!r}")
    return periods


def load_checkpoint_agent(path: str | os.PathLike[str]) -> TD3Agent:
    """The whole agent of a training checkpoint, critics included.

    For tools that question the critics; a policy file holds the actor alone, so it
    raises ``FileError`` naming the file, as it does for anything that is not a checkpoint.
    """
    path = Path(path)
    data = load_dict(path, "checkpoint")
    if not ("agent" in data and "buffer" in data):
        raise FileError(
            f"{path}: not a training checkpoint (a policy file holds the actor alone, "
            "without the critics)"
        )
    return _loaded(path, lambda: _checkpoint_agent(data))


def _loaded(path: Path, build: Callable[[], TD3Agent]) -> TD3Agent:
    """``build()``, with a damaged file's error turned into one ``FileError`` naming it."""
    try:
        return build()
    except KeyError as exc:
        raise FileError(f"{path}: not a policy file (damaged: no {exc} entry)") from exc
    except RuntimeError as exc:  # load_state_dict: missing, unexpected or misshapen tensors
        raise FileError(
            f"{path}: not a policy file (damaged: its weights do not fit its network)"
        ) from exc
    except (TypeError, ValueError) as exc:
        raise FileError(f"{path}: not a policy file (damaged: a bad network setting)") from exc


def _checkpoint_agent(data: dict[str, Any]) -> TD3Agent:
    agent_state = data["agent"]
    agent = _agent(data, agent_state["config"])
    agent.load_state_dict(agent_state)
    return agent


def _policy_agent(data: dict[str, Any]) -> TD3Agent:
    agent = _agent(data, data["config"])
    agent.actor.load_state_dict(data["actor"])
    return agent


def _agent(data: dict[str, Any], config: dict[str, Any]) -> TD3Agent:
    d = dict(config)
    d["hidden_sizes"] = tuple(d["hidden_sizes"])
    return TD3Agent(data["obs_dim"], data["action_low"], data["action_high"], AlgorithmConfig(**d))
