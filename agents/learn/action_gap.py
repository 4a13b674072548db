"""How much the critic's value depends on the action, along a greedy policy's episodes.

A TD3 actor climbs its first critic's gradient in the action. When Q(s, a) hardly
changes with a beside how large Q(s, .) is, the critic's fitting error swamps the
difference between actions and the actor learns noise: it dithers between the bounds
and makes no headway. That is the time-discretisation problem of Q-learning (Tallec,
Blier and Ollivier, "Making deep Q-learning methods robust to time discretization",
ICML 2019): the shorter the control period against the vehicle's response, the
smaller the effect of one action, and our quadrotor answers a velocity setpoint in
about a second while the agent acts ten times a second.

At every step of an episode on the fixed evaluation seeds, the first critic is
evaluated over a grid of actions spanning the action box. Per step:

- ``gap``: max minus min of Q1 over the grid (how much one action can matter to it);
- ``value``: Q1 at the policy's own action;
- ``shortfall``: the best grid value minus ``value`` (how far the actor is from its
  own critic's best on the grid).

Per episode the medians, and per outcome (arrival, step limit, ...) the medians over
episodes, so that episodes which failed can be set beside those which did not.
"""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np
import torch

from agents.learn.eval_seeds import EVAL_SEED_BASE
from agents.learn.failure_analysis import greedy_episodes
from agents.learn.rollout import Episode, Transition
from agents.learn.td3 import TD3Agent


class ActionGrid:
    """The first critic over an evenly spaced grid of the action box, one state at a time."""

    def __init__(self, agent: TD3Agent, points: int) -> None:
        if points < 2:
            raise ValueError(f"the action grid needs at least 2 points a dimension, got {points}")
        axes = [
            np.linspace(lo, hi, points, dtype=np.float32)
            for lo, hi in zip(agent.low.tolist(), agent.high.tolist(), strict=True)
        ]
        mesh = np.meshgrid(*axes, indexing="ij")
        self.actions = torch.as_tensor(np.stack([m.ravel() for m in mesh], axis=1))
        self.agent = agent

    def measure(self, obs: np.ndarray, action: np.ndarray) -> tuple[float, float, float]:
        """(gap, value, shortfall) of Q1 at ``obs`` for the policy's ``action``."""
        o = torch.as_tensor(np.asarray(obs, np.float32)).unsqueeze(0)
        a = torch.as_tensor(np.asarray(action, np.float32)).unsqueeze(0)
        with torch.no_grad():
            grid = self.agent.critic.q1(o.expand(len(self.actions), -1), self.actions)
            value = float(self.agent.critic.q1(o, a)[0])
        best, worst = float(grid.max()), float(grid.min())
        return best - worst, value, max(best - value, 0.0)


def critic_gaps(
    agent: TD3Agent,
    mission: str,
    episodes: int,
    points: int = 9,
    seed_base: int = EVAL_SEED_BASE,
    periods_per_step: int | None = None,
) -> list[dict[str, Any]]:
    """One row per greedy episode on seeds ``seed_base ..``: its outcome and Q1's medians
    (each action held ``periods_per_step`` control periods, as trained; None: the mission's)."""
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    grid = ActionGrid(agent, points)
    per_episode: list[list[tuple[float, float, float]]] = []

    def on_start(ep: Episode) -> None:
        per_episode.append([])

    def on_step(ep: Episode, t: Transition) -> None:
        per_episode[-1].append(grid.measure(t.obs, t.action))

    ended = greedy_episodes(
        agent, mission, range(seed_base, seed_base + episodes), periods_per_step, on_start, on_step
    )
    rows = []
    for ep, steps in zip(ended, per_episode, strict=True):
        gaps, values, shortfalls = (np.asarray(col) for col in zip(*steps, strict=True))
        rows.append(
            {
                "seed": ep.reset_seed,
                "outcome": ep.info["outcome"].value,
                "steps": ep.length,
                "median_gap": round(float(np.median(gaps)), 4),
                "median_value": round(float(np.median(values)), 3),
                "median_relative_gap": round(
                    float(np.median(gaps / np.maximum(np.abs(values), 1e-6))), 5
                ),
                "median_shortfall": round(float(np.median(shortfalls)), 4),
            }
        )
    return rows


def summarise_gaps(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per outcome: episodes and the medians over them of each episode's medians."""
    out: dict[str, Any] = {}
    for outcome in sorted({r["outcome"] for r in rows}):
        group = [r for r in rows if r["outcome"] == outcome]
        out[outcome] = {"episodes": len(group)}
        for key in ("median_gap", "median_value", "median_relative_gap", "median_shortfall"):
            out[outcome][key] = round(statistics.median(r[key] for r in group), 5)
    return out
