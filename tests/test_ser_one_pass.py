"""SER's one-pass update against the two-pass one it replaced, bit for bit.

`reference_ser_update` is a frozen copy of the update as it was computed before
`TD3Agent.ser_one_pass` (E_s and E_r gathered apart, scored by `td_errors`, the chosen
rows run through the critics again and differentiated by autograd). Both run side by
side from the same seed at Table II's sizes; batches, choices, losses and every tensor
of the agent's state must be equal, not close.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from conftest import load_tool
from test_td3 import one_thread  # noqa: F401 (autouse: one torch thread)

from agents.learn.algorithm_config import AlgorithmConfig, load_algorithm_config
from agents.learn.replay import Batch, ReplayBuffer
from agents.learn.td3 import Critics, SerPick, TD3Agent

tensors = load_tool("same_run").tensors

OBS, ACT = 84, 2


def table2(**over: object) -> AlgorithmConfig:
    """Table II's TD3 with SER; a small buffer (the networks and batch are Table II's)."""
    cfg = load_algorithm_config("td3_ser")
    return dataclasses.replace(cfg, **{"buffer_size": 3000, "learning_starts": 0, **over})


def filled(agent: TD3Agent, n: int, seed: int) -> ReplayBuffer:
    """A buffer of n random transitions, labels skewed so that label 3 is rare."""
    rng = np.random.default_rng(seed)
    buf = agent.make_buffer(seed=seed)
    for _ in range(n):
        buf.add(
            rng.normal(size=OBS),
            rng.uniform(-1, 1, ACT),
            float(rng.normal()),
            rng.normal(size=OBS),
            bool(rng.random() < 0.05),
            int(rng.choice(4, p=[0.5, 0.3, 0.17, 0.03])),
        )
    return buf


def reference_ser_update(
    agent: TD3Agent, buf: ReplayBuffer, label: int
) -> tuple[dict[str, torch.Tensor], Batch, Batch, torch.Tensor, torch.Tensor]:
    """The SER update of commit 638c14e, frozen: returns (info, E_s, E_r, chosen slots,
    chose_s)."""
    cfg = agent.config
    b = cfg.batch_size
    torch.set_flush_denormal(True)
    try:
        batch_s = buf.sample_label(label, b)
        batch_r = buf.sample(b)
        both = Batch(*(torch.cat((s, r)) for s, r in zip(batch_s, batch_r, strict=True)))
        y = agent.td_target(both)
        with torch.no_grad():
            err = (y - agent.critic(both.obs, both.action)).abs_().amax(0)
        chose_s = err[:b] >= err[b:]
        rows = torch.arange(b) + b * (~chose_s)
        batch, y = both.select(rows), y.index_select(0, rows)
        q = agent.critic(batch.obs, batch.action)
        critic_loss = (q - y).square().mean(1).sum()
        agent.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        agent.critic_opt.step()
        info = {"critic_loss": critic_loss.detach()}
        agent.n_updates += 1
        if agent.n_updates % cfg.policy_update_frequency == 0:
            agent.critic.requires_grad_(False)
            actor_loss = -agent.critic.q1(batch.obs, agent.actor(batch.obs)).mean()
            agent.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            agent.actor_opt.step()
            agent.critic.requires_grad_(True)
            info["actor_loss"] = actor_loss.detach()
            with torch.no_grad():
                torch._foreach_lerp_(agent._critic_target_params, agent._critic_params, cfg.tau)
                torch._foreach_lerp_(agent._actor_target_params, agent._actor_params, cfg.tau)
    finally:
        torch.set_flush_denormal(False)
    return info, batch_s, batch_r, batch.index, chose_s


def assert_same_state(a: TD3Agent, b: TD3Agent) -> None:
    ta, tb = dict(tensors(a.state_dict())), dict(tensors(b.state_dict()))
    assert ta.keys() == tb.keys() and len(ta) > 20
    for key, t in ta.items():
        assert torch.equal(t, tb[key]), key


def side_by_side(cfg: AlgorithmConfig, updates: int, one_pass: bool) -> None:
    """`updates` updates of the reference and of `TD3Agent.update`, compared each time."""
    ref = TD3Agent(OBS, -np.ones(ACT), np.ones(ACT), cfg, seed=7)
    new = TD3Agent(OBS, -np.ones(ACT), np.ones(ACT), cfg, seed=7)
    new.ser_one_pass = one_pass
    buf_ref, buf_new = filled(ref, 2000, seed=8), filled(new, 2000, seed=8)
    gathered: list[torch.Tensor] = []
    picks: list[SerPick] = []
    gather, ser_sample = buf_new.gather, new.ser_sample

    def spy_gather(index: torch.Tensor) -> Batch:
        gathered.append(index)
        return gather(index)

    def spy_sample(source: ReplayBuffer, label: int) -> SerPick:
        picks.append(ser_sample(source, label))
        return picks[-1]

    buf_new.gather = spy_gather  # type: ignore[method-assign]
    new.ser_sample = spy_sample  # type: ignore[method-assign]
    labels = np.random.default_rng(9).choice(4, size=updates, p=[0.4, 0.3, 0.2, 0.1])
    similar = []
    for k, label in enumerate(labels):
        info_ref, e_s, e_r, chosen, chose_s = reference_ser_update(ref, buf_ref, int(label))
        gathered.clear()
        info_new = new.update(buf_new, int(label))
        drawn = torch.cat([g for g in gathered])
        assert torch.equal(drawn, torch.cat((e_s.index, e_r.index))), k
        if one_pass:
            assert torch.equal(picks[-1].index, chosen), k
            assert torch.equal(picks[-1].chose_s, chose_s), k
        assert info_new.keys() - {"ser_similar_fraction"} == info_ref.keys()
        for key, v in info_ref.items():
            assert torch.equal(info_new[key], v), (k, key)
        assert info_new["ser_similar_fraction"] == chose_s.float().mean()
        similar.append(float(chose_s.float().mean()))
    assert len(picks) == (updates if one_pass else 0)
    # both kinds of choice happen, so the test exercises the row picking
    assert 0.05 < min(similar) and max(similar) < 0.95
    assert torch.equal(buf_ref.generator.get_state(), buf_new.generator.get_state())
    assert_same_state(ref, new)
    # the agents learned: the weights moved from their initial values
    init = TD3Agent(OBS, -np.ones(ACT), np.ones(ACT), cfg, seed=7)
    assert not torch.equal(init.critic.weights[1], new.critic.weights[1])


def test_one_pass_equals_two_pass_at_table_ii_sizes_over_200_updates() -> None:
    side_by_side(table2(), 200, one_pass=True)


def test_one_pass_equals_two_pass_with_odd_batch_and_ddpg_style_critic() -> None:
    side_by_side(table2(batch_size=100, hidden_sizes=(64, 48)), 40, one_pass=True)
    side_by_side(
        table2(
            batch_size=96, n_critics=1, target_policy_smoothing=False, policy_update_frequency=1
        ),
        40,
        one_pass=True,
    )


def test_two_pass_path_is_the_reference() -> None:
    """What `tools/bench_updates.py` times as `ours_td3_ser_two_pass`."""
    side_by_side(table2(hidden_sizes=(64, 48)), 30, one_pass=False)


def test_critic_grads_equal_autograd() -> None:
    torch.manual_seed(0)
    critic = Critics(OBS, ACT, (400, 300), "relu", 2)
    obs, act = torch.randn(128, OBS), torch.rand(128, ACT)
    y = torch.randn(128)
    q = critic(obs, act)
    ((q - y).square().mean(1).sum()).backward()
    q_t, inputs = critic.trace(obs, act)
    assert torch.equal(q_t, q.detach())
    d = q_t - y
    grad_q = torch.ones_like(d).div_(128).mul_(d.mul(2.0))
    for p, g in zip(critic.parameters(), critic.grads(inputs, grad_q), strict=True):
        assert p.grad is not None and torch.equal(p.grad, g)


def test_grads_refuse_other_activations_and_agent_falls_back() -> None:
    critic = Critics(OBS, ACT, (8,), "tanh", 2)
    q, inputs = critic.trace(torch.zeros(4, OBS), torch.zeros(4, ACT))
    with pytest.raises(ValueError, match="needs ReLU, not Tanh"):
        critic.grads(inputs, torch.ones_like(q))
    agent = TD3Agent(OBS, -np.ones(ACT), np.ones(ACT), table2(activation="tanh"), seed=0)
    assert not agent.ser_one_pass
    buf = filled(agent, 300, seed=1)
    assert "ser_similar_fraction" in agent.update(buf, 1)
