"""The critic's action gap, on a critic built to known values and on the real environment."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import load_tool

from agents.env.sar_env import SarEnv
from agents.learn.action_gap import ActionGrid, critic_gaps, summarise_gaps
from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.policy_io import load_checkpoint_agent, save_policy
from agents.learn.td3 import TD3Agent
from agents.learn.torch_files import FileError, save_atomic

OBS, ACT = 6, 2


def _agent(obs_dim: int = OBS, hidden: tuple[int, ...] = (8, 8)) -> TD3Agent:
    cfg = dataclasses.replace(
        load_algorithm_config("td3"), hidden_sizes=hidden, buffer_size=1000, batch_size=16
    )
    return TD3Agent(obs_dim, -np.ones(ACT), np.ones(ACT), cfg, seed=3)


def _linear_in_speed(agent: TD3Agent, slope: float, offset: float) -> None:
    """Make Q1(s, a) = offset + slope * (a0 + 2) exactly: one ReLU path carries a0."""
    with torch.no_grad():
        for w, b in zip(agent.critic.weights, agent.critic.biases, strict=True):
            w.zero_()
            b.zero_()
        w0, w1, w2 = agent.critic.weights
        b0, _, b2 = agent.critic.biases
        w0[0, OBS, 0] = 1.0  # a0 enters hidden unit 0
        b0[0, 0, 0] = 2.0  # a0 + 2 > 0 on the whole box, so the ReLU passes it
        w1[0, 0, 0] = 1.0
        w2[0, 0, 0] = slope
        b2[0, 0, 0] = offset


def test_gap_value_and_shortfall_of_a_critic_with_known_values() -> None:
    agent = _agent()
    _linear_in_speed(agent, slope=0.25, offset=-30.0)
    grid = ActionGrid(agent, 5)
    obs = np.zeros(OBS, np.float32)
    gap, value, shortfall = grid.measure(obs, np.array([0.0, 0.7], np.float32))
    assert gap == pytest.approx(0.25 * 2.0)  # a0 from -1 to 1
    assert value == pytest.approx(-30.0 + 0.25 * 2.0)
    assert shortfall == pytest.approx(0.25)  # the grid's best is a0 = 1
    _, _, none_short = grid.measure(obs, np.array([1.0, -1.0], np.float32))
    assert none_short == pytest.approx(0.0, abs=1e-6)


def test_a_critic_blind_to_the_action_has_no_gap() -> None:
    agent = _agent()
    _linear_in_speed(agent, slope=0.0, offset=-12.0)
    gap, value, shortfall = ActionGrid(agent, 9).measure(np.ones(OBS), np.zeros(ACT))
    assert (gap, shortfall) == (0.0, 0.0)
    assert value == pytest.approx(-12.0)


def test_grid_spans_the_action_box_and_rejects_a_single_point() -> None:
    agent = _agent()
    grid = ActionGrid(agent, 3)
    assert grid.actions.shape == (9, ACT)
    assert grid.actions.min().item() == -1.0 and grid.actions.max().item() == 1.0
    with pytest.raises(ValueError, match="at least 2 points"):
        ActionGrid(agent, 1)


def test_episodes_on_the_real_environment_and_their_summary() -> None:
    env = SarEnv("e1", ahp=False)
    obs_dim = env.observation_space.shape[0]
    env.close()
    agent = _agent(obs_dim, hidden=(16, 16))
    rows = critic_gaps(agent, "e1", episodes=2, points=3)
    assert [r["seed"] for r in rows] == [1_000_000, 1_000_001]
    for r in rows:
        assert r["steps"] >= 1 and r["median_gap"] >= 0.0 and r["median_shortfall"] >= 0.0
    summary = summarise_gaps(rows)
    assert sum(s["episodes"] for s in summary.values()) == 2
    with pytest.raises(ValueError, match="episodes"):
        critic_gaps(agent, "e1", episodes=0)


def test_only_a_training_checkpoint_is_accepted(tmp_path: Path) -> None:
    agent = _agent()
    _linear_in_speed(agent, slope=0.5, offset=1.0)
    policy = save_policy(agent, tmp_path / "policy.pt", {"algo": "td3"})
    with pytest.raises(FileError, match="policy.pt: not a training checkpoint"):
        load_checkpoint_agent(policy)
    ck = tmp_path / "checkpoint.pt"
    save_atomic(
        {
            "agent": agent.state_dict(),
            "buffer": agent.make_buffer().state_dict(),
            "obs_dim": OBS,
            "action_low": agent.low.tolist(),
            "action_high": agent.high.tolist(),
        },
        ck,
    )
    loaded = load_checkpoint_agent(ck)
    gap, _, _ = ActionGrid(loaded, 3).measure(np.zeros(OBS), np.zeros(ACT))
    assert gap == pytest.approx(1.0)  # the critics came with it: 0.5 * 2
    assert load_tool("action_gap").main([str(policy)]) == 2
