"""TD3 / DDPG / SER: target smoothing, delays, Polyak, SER selection, resume, learning, config."""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.learn.algorithm_config import (
    AlgorithmConfig,
    ConfigError,
    load_algorithm_config,
    missions_dir,
)
from agents.learn.replay import Batch, ReplayBuffer
from agents.learn.rollout import fly_episodes
from agents.learn.td3 import TD3Agent
from agents.learn.td3_gym import evaluate_gym, train_gym

OBS, ACT = 5, 2
LOW, HIGH = np.array([-2.0, -1.0]), np.array([2.0, 3.0])


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    """Small networks gain nothing from threads, and a busy machine makes them stall."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def small(name: str = "td3", **over: object) -> AlgorithmConfig:
    """A named config shrunk for tests."""
    base = load_algorithm_config(name)
    kw = {"hidden_sizes": (32, 32), "buffer_size": 1000, "batch_size": 16, "learning_starts": 0}
    return dataclasses.replace(base, **{**kw, **over})


def filled(agent: TD3Agent, n: int = 200, seed: int = 0) -> ReplayBuffer:
    rng = np.random.default_rng(seed)
    buf = agent.make_buffer(seed=seed)
    for _ in range(n):
        buf.add(
            rng.normal(size=OBS),
            rng.uniform(LOW, HIGH),
            float(rng.normal()),
            rng.normal(size=OBS),
            bool(rng.random() < 0.1),
            int(rng.integers(4)),
        )
    return buf


def flat(params: object) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in params])


def zero_q(agent: TD3Agent) -> None:
    """Make every critic (online and target) output exactly 0."""
    with torch.no_grad():
        for c in (agent.critic, agent.critic_target):
            c.weights[-1].zero_()
            c.biases[-1].zero_()


# configuration


def test_five_algorithms_load_with_table_ii_values() -> None:
    cfgs = {n: load_algorithm_config(n) for n in ("ddpg", "td3", "ahp_td3", "td3_ahp", "td3_ser")}
    td3 = cfgs["td3"]
    assert (td3.actor_lr, td3.critic_lr, td3.gamma, td3.tau) == (1e-4, 1e-3, 0.99, 0.005)
    assert (td3.batch_size, td3.buffer_size, td3.hidden_sizes) == (128, 500_000, (400, 300))
    assert (td3.policy_noise, td3.noise_clip, td3.exploration_noise) == (0.2, 0.5, 0.1)
    assert (td3.policy_update_frequency, td3.n_critics, td3.activation) == (2, 2, "relu")
    assert (td3.ahp, td3.ser) == (False, False)
    assert [(cfgs[n].ahp, cfgs[n].ser) for n in ("ahp_td3", "td3_ahp", "td3_ser")] == [
        (True, True),
        (True, False),
        (False, True),
    ]
    ddpg = cfgs["ddpg"]
    assert (ddpg.n_critics, ddpg.policy_update_frequency, ddpg.target_policy_smoothing) == (
        1,
        1,
        False,
    )
    same = ("actor_lr", "critic_lr", "gamma", "tau", "batch_size", "hidden_sizes")
    assert all(getattr(c, f) == getattr(td3, f) for c in cfgs.values() for f in same)
    with pytest.raises(dataclasses.FrozenInstanceError):
        td3.gamma = 0.5  # type: ignore[misc]


def test_missions_dir_env_override(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    assert (missions_dir() / "algorithms.toml").is_file()
    monkeypatch.setenv("UAV_SAR_MISSIONS", str(tmp_path))
    assert missions_dir() == tmp_path


@pytest.mark.parametrize(
    ("old", "new", "field", "table"),
    [
        ("batch_size = 128", "batchsize = 128", "batchsize", "td3"),
        ("noise_clip = 0.5", "", "noise_clip", "td3"),
        ("gamma = 0.99", "gamma = 'high'", "gamma", "td3"),
        ("batch_size = 128", "batch_size = 128.0", "batch_size", "td3"),
        ("ser = false", "ser = 1", "ser", "td3"),
        ("hidden_sizes = [400, 300]", "hidden_sizes = [400, 0]", "hidden_sizes", "td3"),
        ("tau = 0.005", "tau = 0.0", "tau", "td3"),
        ('[ahp_td3]\nbase = "td3"', '[ahp_td3]\nbase = "nope"', "base", "ahp_td3"),
        ("[td3_ser]\n", "[td3_ser]\nn_critics = 3\n", "n_critics", "td3_ser"),
    ],
)
def test_config_errors_name_file_and_field(
    tmp_path: Path, old: str, new: str, field: str, table: str
) -> None:
    text = (missions_dir() / "algorithms.toml").read_text()
    assert old in text
    path = tmp_path / "algs.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_algorithm_config(table, path)
    assert str(path) in str(err.value) and f"'{field}'" in str(err.value)
    assert f"[{table}]" in str(err.value)


def test_unknown_algorithm_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"no table \[sac\]"):
        load_algorithm_config("sac")
    with pytest.raises(ConfigError, match="not found"):
        load_algorithm_config("td3", tmp_path / "none.toml")


# networks and acting


def test_actor_bounds_and_fused_critics() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(), seed=0)
    obs = torch.randn(64, OBS) * 100
    a = agent.actor(obs)
    assert torch.all(a >= torch.as_tensor(LOW, dtype=torch.float32))
    assert torch.all(a <= torch.as_tensor(HIGH, dtype=torch.float32))
    q = agent.critic(obs, a)
    assert q.shape == (2, 64)
    assert torch.allclose(q[0], agent.critic.q1(obs, a), atol=1e-5)
    assert not torch.allclose(q[0], q[1])


def test_act_random_before_learning_starts_then_policy() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(learning_starts=50), seed=0)
    obs = np.zeros(OBS, np.float32)
    first = np.array([agent.act(obs, explore=True) for _ in range(50)])
    assert agent.env_steps == 50
    assert np.all(first >= LOW) and np.all(first <= HIGH)
    assert first.std(0).min() > 0.3  # uniform over the box, not the policy
    greedy = agent.act(obs, explore=False)
    assert agent.env_steps == 50 and np.array_equal(greedy, agent.act(obs, explore=False))
    noisy = np.array([agent.act(obs, explore=True) for _ in range(200)])
    spread = noisy.std(0) / ((HIGH - LOW) / 2)
    assert np.allclose(spread, 0.1, rtol=0.3)  # exploration noise 0.1 of the half range
    assert agent.act(np.zeros((3, OBS)), explore=False).shape == (3, ACT)


def _act_as_forward(agent: TD3Agent, obs: np.ndarray) -> np.ndarray:
    """What `TD3Agent.act(obs, explore=False)` computed before `Actor.infer`: the module
    call under inference mode, clipped to the bounds."""
    with torch.inference_mode():
        a = agent.actor(torch.from_numpy(obs.reshape(-1, agent.obs_dim))).numpy()
    a = np.clip(a, agent._low_np, agent._high_np).astype(np.float32)
    return a[0] if obs.ndim == 1 else a


def _observations(n: int, dim: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1.0, 1.0, (n, dim)).astype(np.float32)
    obs[: n // 4] *= 50.0  # saturating the tanh, clipped at the bounds
    obs[n // 4 : n // 2] = np.round(obs[n // 4 : n // 2])  # exact zeros and ones
    return obs


def test_act_equals_the_module_forward_bit_for_bit_for_the_shipped_policy() -> None:
    from agents.learn.policy_io import load_policy

    agent, _ = load_policy(Path(__file__).resolve().parents[1] / "agents/policies/ahp_td3.pt")
    obs = _observations(1000, agent.obs_dim, seed=1)
    for o in obs:
        assert agent.act(o, explore=False).tobytes() == _act_as_forward(agent, o).tobytes()
    assert (
        agent.act(obs[:64], explore=False).tobytes() == _act_as_forward(agent, obs[:64]).tobytes()
    )


@pytest.mark.parametrize("activation", ["relu", "tanh", "elu"])
def test_act_follows_the_parameters_through_updates_and_loads(activation: str) -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(activation=activation, policy_update_frequency=1), 3)
    buf = filled(agent)
    obs = _observations(300, OBS, seed=2)

    def same() -> bool:
        return all(
            agent.act(o, explore=False).tobytes() == _act_as_forward(agent, o).tobytes()
            for o in obs
        )

    assert same()
    before = agent.act(obs[0], explore=False)
    for _ in range(5):
        agent.update(buf)
    assert not np.array_equal(before, agent.act(obs[0], explore=False))  # the actor moved
    assert same()
    other = TD3Agent(OBS, LOW, HIGH, small(activation=activation), seed=9)
    agent.actor.load_state_dict(other.actor.state_dict())
    assert same()
    agent.actor.load_state_dict(other.actor.state_dict(), assign=True)
    assert same()
    assert agent.act(obs[0], explore=False).tobytes() == _act_as_forward(other, obs[0]).tobytes()


# TD3 mechanics


def test_target_policy_smoothing_is_clipped() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(policy_noise=100.0, noise_clip=0.3), seed=0)
    with torch.no_grad():  # pi'(s') = middle of the box, so the bounds do not clip
        agent.actor_target.net[-1].weight.zero_()
        agent.actor_target.net[-1].bias.zero_()
    mid = torch.as_tensor((LOW + HIGH) / 2, dtype=torch.float32)
    half = torch.as_tensor((HIGH - LOW) / 2, dtype=torch.float32)
    a2 = agent.target_action(torch.randn(4000, OBS))
    dev = (a2 - mid) / half
    assert torch.all(dev.abs() <= 0.3 + 1e-6)
    assert (dev.abs() > 0.3 - 1e-6).float().mean() > 0.95  # noise std 100: nearly all clipped
    assert dev.mean().abs() < 0.05

    ddpg = TD3Agent(OBS, LOW, HIGH, small("ddpg", policy_noise=100.0), seed=0)
    s2 = torch.randn(10, OBS)
    assert torch.equal(ddpg.target_action(s2), ddpg.actor_target(s2))


def test_td3_delays_actor_and_targets() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(), seed=0)
    buf = filled(agent)
    actor_changed, target_changed, critic_changed, logged = [], [], [], []
    for _ in range(6):
        before = [
            flat(m.parameters())
            for m in (agent.actor, agent.actor_target, agent.critic_target, agent.critic)
        ]
        info = agent.update(buf)
        after = [
            flat(m.parameters())
            for m in (agent.actor, agent.actor_target, agent.critic_target, agent.critic)
        ]
        changed = [not torch.equal(b, a) for b, a in zip(before, after, strict=True)]
        actor_changed.append(changed[0])
        target_changed.append(changed[1] and changed[2])
        assert changed[1] == changed[2]
        critic_changed.append(changed[3])
        logged.append("actor_loss" in info)
        assert info["critic_loss"].ndim == 0
    assert actor_changed == [False, True] * 3
    assert target_changed == [False, True] * 3
    assert logged == [False, True] * 3
    assert all(critic_changed)
    assert agent.n_updates == 6


def test_ddpg_one_critic_actor_every_update() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small("ddpg"), seed=0)
    assert agent.critic.weights[0].shape[0] == 1
    assert agent.critic(torch.zeros(3, OBS), torch.zeros(3, ACT)).shape == (1, 3)
    buf = filled(agent)
    for _ in range(4):
        a0, t0 = flat(agent.actor.parameters()), flat(agent.critic_target.parameters())
        info = agent.update(buf)
        assert "actor_loss" in info
        assert not torch.equal(a0, flat(agent.actor.parameters()))
        assert not torch.equal(t0, flat(agent.critic_target.parameters()))


def test_polyak_update_math() -> None:
    cfg = small(tau=0.1)
    agent = TD3Agent(OBS, LOW, HIGH, cfg, seed=0)
    buf = filled(agent)
    agent.update(buf)
    # desynchronise targets from the online nets so the average is visible
    with torch.no_grad():
        for p in agent.actor_target.parameters():
            p.add_(1.0)
        for p in agent.critic_target.parameters():
            p.mul_(-2.0)
    old_a, old_c = flat(agent.actor_target.parameters()), flat(agent.critic_target.parameters())
    agent.update(buf)  # second update: actor and targets move
    new_a, new_c = flat(agent.actor.parameters()), flat(agent.critic.parameters())
    want_a = (1 - cfg.tau) * old_a + cfg.tau * new_a
    want_c = (1 - cfg.tau) * old_c + cfg.tau * new_c
    assert torch.allclose(flat(agent.actor_target.parameters()), want_a, atol=1e-6)
    assert torch.allclose(flat(agent.critic_target.parameters()), want_c, atol=1e-6)


def test_td_target_uses_min_of_twin_targets() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(target_policy_smoothing=False, gamma=0.9), seed=0)
    buf = filled(agent)
    b = buf.sample(32)
    q = agent.critic_target(b.next_obs, agent.actor_target(b.next_obs))
    want = b.reward + 0.9 * (1 - b.terminated) * torch.minimum(q[0], q[1])
    assert torch.allclose(agent.td_target(b), want, atol=1e-6)


# similarity-based experience replay


def make_batch(obs_id: torch.Tensor, reward: torch.Tensor, label: int) -> Batch:
    """Terminal experiences (so y = r) whose obs encode their identity."""
    n = obs_id.numel()
    obs = obs_id.float().unsqueeze(1).repeat(1, OBS)
    return Batch(
        obs,
        torch.zeros(n, ACT),
        reward.float(),
        torch.zeros(n, OBS),
        torch.ones(n),
        torch.full((n,), label, dtype=torch.int64),
        obs_id.long(),
    )


def test_ser_picks_larger_td_error_elementwise() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(ser=True), seed=0)
    zero_q(agent)  # Q = 0 everywhere and terminal, so delta = r exactly
    r_s = torch.tensor([5.0, -1.0, 0.5, -30.0, 2.0, 0.0, 7.0, -7.0])
    r_r = torch.tensor([1.0, -4.0, 0.6, 10.0, -2.0, 0.0, -8.0, 6.0])
    e_s = make_batch(torch.arange(8), r_s, label=2)
    e_r = make_batch(100 + torch.arange(8), r_r, label=0)
    batch, y, chose_s = agent.ser_select(e_s, e_r)
    want = torch.tensor([True, False, False, True, True, True, False, True])  # ties -> E_s
    assert torch.equal(chose_s, want)
    assert torch.equal(batch.index, torch.where(want, e_s.index, e_r.index))
    assert torch.equal(batch.obs[:, 0], torch.where(want, e_s.obs[:, 0], e_r.obs[:, 0]))
    assert torch.equal(batch.label, torch.where(want, 2, 0))
    assert torch.equal(y, torch.where(want, r_s, r_r))


def test_ser_td_error_is_max_over_twin_critics() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(ser=True, target_policy_smoothing=False), seed=3)
    buf = filled(agent, seed=3)
    e_s, e_r = buf.sample(64), buf.sample(64)

    def err(b: Batch) -> torch.Tensor:
        q2 = agent.critic_target(b.next_obs, agent.actor_target(b.next_obs)).amin(0)
        y = b.reward + agent.config.gamma * (1 - b.terminated) * q2
        q = agent.critic(b.obs, b.action)
        return torch.maximum((y - q[0]).abs(), (y - q[1]).abs())

    with torch.no_grad():
        want = err(e_s) >= err(e_r)
    _, _, chose_s = agent.ser_select(e_s, e_r)
    assert torch.equal(chose_s, want)
    assert 0 < int(want.sum()) < 64
    with torch.no_grad():
        torch.testing.assert_close(agent.td_errors(e_s), err(e_s))


def test_ser_update_draws_the_context_label() -> None:
    agent = TD3Agent(OBS, LOW, HIGH, small(ser=True, batch_size=256), seed=0)
    zero_q(agent)
    buf = agent.make_buffer(seed=0)
    for k in range(400):  # label 0: large rewards; labels 1-3: zero reward
        lab = k % 4
        buf.add(np.zeros(OBS), np.zeros(ACT), 50.0 if lab == 0 else 0.0, np.zeros(OBS), True, lab)
    frac = agent.update(buf, label=0)["ser_similar_fraction"]
    assert frac.item() == 1.0  # every E_s element beats (or ties) its E_r partner
    agent2 = TD3Agent(OBS, LOW, HIGH, small(ser=True, batch_size=256), seed=0)
    zero_q(agent2)
    frac2 = agent2.update(buf, label=1)["ser_similar_fraction"].item()
    assert 0.6 < frac2 < 0.9  # E_r wins exactly where it drew a label-0 experience (~1/4)
    with pytest.raises(ValueError, match="label"):
        agent2.update(buf)


# checkpoints


@pytest.mark.parametrize("name", ["td3", "ahp_td3", "ddpg"])
def test_save_load_continue_is_bit_identical(name: str) -> None:
    def make() -> tuple[TD3Agent, ReplayBuffer]:
        agent = TD3Agent(OBS, LOW, HIGH, small(name, learning_starts=20), seed=0)
        return agent, filled(agent, n=100)

    def steps(agent: TD3Agent, buf: ReplayBuffer, n: int, start: int) -> list[np.ndarray]:
        acts = []
        for k in range(start, start + n):
            a = agent.act(np.full(OBS, 0.1 * k, np.float32), explore=True)
            buf.add(np.full(OBS, 0.1 * k), a, float(k % 3), np.full(OBS, 0.1 * k), False, k % 4)
            agent.update(buf, label=k % 4)
            acts.append(a)
        return acts

    a, abuf = make()
    steps(a, abuf, 15, 0)
    blob = io.BytesIO()
    torch.save({"agent": a.state_dict(), "buffer": abuf.state_dict()}, blob)
    tail_a = steps(a, abuf, 15, 15)

    blob.seek(0)
    ckpt = torch.load(blob, weights_only=False)
    b = TD3Agent(OBS, LOW, HIGH, small(name, learning_starts=20), seed=123)
    bbuf = b.make_buffer(seed=77)
    b.load_state_dict(ckpt["agent"])
    bbuf.load_state_dict(ckpt["buffer"])
    tail_b = steps(b, bbuf, 15, 15)

    assert all(np.array_equal(x, y) for x, y in zip(tail_a, tail_b, strict=True))
    for m in ("actor", "critic", "actor_target", "critic_target"):
        sa, sb = getattr(a, m).state_dict(), getattr(b, m).state_dict()
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    for opt in ("actor_opt", "critic_opt"):
        sa, sb = getattr(a, opt).state_dict()["state"], getattr(b, opt).state_dict()["state"]
        assert all(torch.equal(sa[i][k], sb[i][k]) for i in sa for k in sa[i])
    assert (a.n_updates, a.env_steps) == (b.n_updates, b.env_steps) == (30, 30)


# learning


def test_short_pendulum_run_beats_random_policy() -> None:
    cfg = dataclasses.replace(
        load_algorithm_config("td3"),
        hidden_sizes=(64, 64),
        actor_lr=1e-3,
        batch_size=64,
        buffer_size=10_000,
    )
    env, eval_env = gym.make("Pendulum-v1"), gym.make("Pendulum-v1")
    agent = TD3Agent.from_spaces(env.observation_space, env.action_space, cfg, seed=0)
    buf = agent.make_buffer(seed=0)
    eval_env.action_space.seed(0)
    sample = lambda _: eval_env.action_space.sample()  # noqa: E731
    rand = [ep.ret for ep in fly_episodes(eval_env, sample, range(500, 510))]
    train_gym(env, agent, buf, total_steps=7000, seed=0)
    trained = evaluate_gym(eval_env, agent, episodes=10, seed=500)
    assert np.mean(rand) < -900
    assert trained > -500 and trained > np.mean(rand) + 500
