"""TD3, DDPG and similarity-based experience replay (SER) in one file.

TD3 (Fujimoto et al. 2018): twin critics with the clipped double-Q target, target policy
smoothing (clipped Gaussian noise on the target action), actor and target networks updated
every `policy_update_frequency` critic updates. DDPG is the same code with one critic, no
smoothing and a delay of 1 (`missions/algorithms.toml` [ddpg]).

SER (the paper's section III-B-3): each update draws a batch E_s of experiences whose label
is the current context's, and a batch E_r drawn uniformly. Both TD errors are computed under
the current networks; element i of the training batch is E_s[i] if
|delta(E_s[i])| >= |delta(E_r[i])|, else E_r[i]. With twin critics
    y        = r + gamma * (1 - terminated) * min_j Q'_j(s', clip(pi'(s') + eps))
    |delta|  = max_j |y - Q_j(s, a)|
i.e. eq. (3) with TD3's target in place of max_a' Q(s', a'), and the larger of the two
critics' errors (as TD3's authors prioritise with twin critics in LAP, Fujimoto et al. 2020):
an experience is worth replaying if either critic is wrong about it. The same y (same
smoothing noise) is then the regression target of the update, and the critics' forward pass
that scores the 256 candidates also serves the chosen 128's regression (`Critics.trace`,
`Critics.grads`), so nothing is computed twice.

Speed on CPU: no Python loops over a batch, no host syncs in `update`, fused Adam, Polyak
averaging by `torch._foreach_lerp_`, the critics' parameters frozen during the actor's
backward pass (no weight gradient is computed only to be thrown away), and denormal floats
flushed to zero while updating (see `update`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from agents.learn.algorithm_config import AlgorithmConfig
from agents.learn.replay import Batch, ReplayBuffer


class SerPick(NamedTuple):
    """SER's chosen training rows (`TD3Agent.ser_sample`): their buffer slots, True where
    E_s[i] won, their observations, TD targets y (batch,), the critics' Q (n, batch), and
    each critic layer's input for `Critics.grads`."""

    index: torch.Tensor
    chose_s: torch.Tensor
    obs: torch.Tensor
    y: torch.Tensor
    q: torch.Tensor
    inputs: list[torch.Tensor]


_ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


def _mlp(sizes: Sequence[int], activation: str) -> nn.Sequential:
    """Linear layers of `sizes` with `activation` between them (none after the last)."""
    layers: list[nn.Module] = []
    for k in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[k], sizes[k + 1]))
        if k < len(sizes) - 2:
            layers.append(_ACTIVATIONS[activation]())
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy: MLP, tanh output scaled to [low, high] per action dimension."""

    def __init__(
        self,
        obs_dim: int,
        action_low: torch.Tensor,
        action_high: torch.Tensor,
        hidden: Sequence[int],
        activation: str,
    ) -> None:
        super().__init__()
        self.net = _mlp([obs_dim, *hidden, action_low.numel()], activation)
        self.register_buffer("scale", (action_high - action_low) / 2)
        self.register_buffer("bias", (action_high + action_low) / 2)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs)) * self.scale + self.bias

    def infer(self, obs: torch.Tensor) -> torch.Tensor:
        """`forward` for acting, without autograd and without the module-call machinery.

        The same torch ops in the same order on the same shapes (`F.linear` on each layer's
        weights, the activation modules' own `forward`, then tanh, scale, bias), so the same
        result bit for bit. The weights are detached on each call (views of the parameters'
        storage, so always the current values): no graph is recorded and no grad mode is
        entered. On a batch of one this takes about half the time of ``forward`` under
        ``torch.inference_mode()`` (docs/TRAINING.md, Evaluation time).
        """
        h = obs
        for m in self.net:
            if type(m) is nn.Linear:
                h = F.linear(h, m.weight.detach(), m.bias.detach())
            else:
                h = m.forward(h)
        return torch.tanh(h) * self.scale + self.bias


class Critics(nn.Module):
    """`n` independent Q(s, a) MLPs stored as stacked weights and evaluated as one.

    Layer k holds weight (n, in, out) and bias (n, 1, out); a forward pass is one batched
    matmul per layer for all critics, output shape (n, batch). Measured against n separate
    `nn.Linear` stacks: equal on 1 thread, faster on 2 (the batched matmul splits across
    threads by critic). Initialised like `nn.Linear` (uniform, bound 1/sqrt(fan_in)).
    """

    def __init__(
        self, obs_dim: int, action_dim: int, hidden: Sequence[int], activation: str, n: int
    ) -> None:
        super().__init__()
        sizes = [obs_dim + action_dim, *hidden, 1]
        self.n = n
        self.act = _ACTIVATIONS[activation]()
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(
                nn.Parameter(torch.empty(n, fan_in, fan_out).uniform_(-bound, bound))
            )
            self.biases.append(nn.Parameter(torch.empty(n, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self._layers(obs, action, None)

    def trace(
        self, obs: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """`forward` without autograd, also returning each layer's input for `grads`.

        The inputs are the concatenated (obs, action) rows (batch, in), then each hidden
        layer's activations (n, batch, width). Rows are computed independently, so rows
        picked from them equal a forward pass over those rows alone.
        """
        inputs: list[torch.Tensor] = []
        with torch.no_grad():
            q = self._layers(obs, action, inputs)
        return q, inputs

    def _layers(
        self, obs: torch.Tensor, action: torch.Tensor, inputs: list[torch.Tensor] | None
    ) -> torch.Tensor:
        """Q (n, batch); each layer's input is appended to ``inputs`` unless it is None."""
        x = torch.cat((obs, action), dim=1)
        if inputs is not None:
            inputs.append(x)
        h = x.expand(self.n, *x.shape)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if k < last:
                h = self.act(h)
                if inputs is not None:
                    inputs.append(h)
        return h.squeeze(2)

    def grads(self, inputs: Sequence[torch.Tensor], grad_q: torch.Tensor) -> list[torch.Tensor]:
        """Gradients of a loss L for `parameters()` order (weights, then biases), given
        dL/dQ (n, batch) and `trace`'s layer inputs for the same rows.

        The ops are those autograd runs backward through `forward` (baddbmm's formulas,
        the bias gradient summed over the batch, ReLU's threshold_backward), in the same
        memory layouts, so the gradients are autograd's bit for bit (`tests/test_td3.py`).
        ReLU only: other activations have no such backward here.
        """
        if not isinstance(self.act, nn.ReLU):
            raise ValueError(f"Critics.grads needs ReLU, not {type(self.act).__name__}")
        with torch.no_grad():
            x = inputs[0]
            layer_in = [x.expand(self.n, *x.shape), *inputs[1:]]
            g = grad_q.unsqueeze(2)
            gw: list[torch.Tensor] = [g] * len(self.weights)
            gb: list[torch.Tensor] = [g] * len(self.weights)
            for k in range(len(self.weights) - 1, -1, -1):
                h = layer_in[k]
                gw[k] = h.transpose(1, 2).bmm(g)
                gb[k] = g.sum(1, keepdim=True)
                if k > 0:
                    g = torch.ops.aten.threshold_backward(
                        g.bmm(self.weights[k].transpose(1, 2)), h, 0
                    )
            return [*gw, *gb]

    def q1(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The first critic only (the actor's objective)."""
        h = torch.cat((obs, action), dim=1)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.addmm(b[0], h, w[0])
            if k < last:
                h = self.act(h)
        return h.squeeze(1)


def _adam(params: Any, lr: float) -> torch.optim.Adam:
    """Adam with the fused CPU kernel when this torch has one, else the foreach one."""
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr, foreach=True)


class TD3Agent:
    """TD3 / DDPG / TD3+SER agent for a continuous box action space.

    `act` picks actions, `update` does one gradient step (critics every call; actor and
    targets every `policy_update_frequency`-th), `state_dict`/`load_state_dict` checkpoint
    everything a bit-identical resume needs (networks, targets, optimisers, counters, RNGs).
    """

    def __init__(
        self,
        obs_dim: int,
        action_low: Sequence[float] | np.ndarray,
        action_high: Sequence[float] | np.ndarray,
        config: AlgorithmConfig,
        seed: int = 0,
    ) -> None:
        self.config = config
        self.obs_dim = int(obs_dim)
        low = torch.as_tensor(np.asarray(action_low, dtype=np.float32)).flatten()
        high = torch.as_tensor(np.asarray(action_high, dtype=np.float32)).flatten()
        if low.shape != high.shape or not bool((high > low).all()):
            raise ValueError("action bounds must have equal shapes and high > low")
        self.action_dim = low.numel()
        self.low, self.high = low, high
        self.scale = (high - low) / 2
        self._low_np, self._high_np = low.numpy(), high.numpy()
        self._scale_np = self.scale.numpy()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            h, act = config.hidden_sizes, config.activation
            self.actor = Actor(obs_dim, low, high, h, act)
            self.critic = Critics(obs_dim, self.action_dim, h, act, config.n_critics)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = _adam(self.actor.parameters(), config.actor_lr)
        self.critic_opt = _adam(self.critic.parameters(), config.critic_lr)
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._actor_target_params = list(self.actor_target.parameters())
        self._critic_target_params = list(self.critic_target.parameters())
        self.generator = torch.Generator().manual_seed(seed + 1)
        self.np_rng = np.random.default_rng(seed + 2)
        self.n_updates = 0
        self.env_steps = 0
        self.ser_one_pass = isinstance(self.critic.act, nn.ReLU)
        """SER by `_ser_update` (one critic pass, `Critics.grads`: ReLU only) rather than
        `ser_select` and autograd; the same result bit for bit, ~12 % less arithmetic."""

    @classmethod
    def from_spaces(
        cls, observation_space: Any, action_space: Any, config: AlgorithmConfig, seed: int = 0
    ) -> TD3Agent:
        """Build from gymnasium Box spaces."""
        obs_dim = int(np.prod(observation_space.shape))
        return cls(obs_dim, action_space.low, action_space.high, config, seed)

    def make_buffer(self, n_labels: int = 4, seed: int | None = None) -> ReplayBuffer:
        """A replay buffer sized by the config (`buffer_size`) for this agent's spaces."""
        s = int(self.np_rng.integers(2**31)) if seed is None else seed
        return ReplayBuffer(self.obs_dim, self.action_dim, self.config.buffer_size, n_labels, s)

    # acting

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        """Action(s) for `obs` (shape (obs_dim,) or (n, obs_dim)), within the bounds.

        With `explore`, each call counts as one environment step per observation: before
        `learning_starts` steps the action is uniform random, afterwards the policy's plus
        Gaussian noise of std `exploration_noise` times half the action range. Without it the
        policy acts deterministically and no step is counted.
        """
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        n = 1 if single else obs.shape[0]
        if explore and self.env_steps < self.config.learning_starts:
            a = self.np_rng.uniform(self._low_np, self._high_np, size=(n, self.action_dim))
        else:
            a = self.actor.infer(torch.from_numpy(obs.reshape(n, -1))).numpy()
            if explore:
                noise = self.np_rng.normal(0.0, self.config.exploration_noise, a.shape)
                a = a + noise * self._scale_np
        if explore:
            self.env_steps += n
        a = np.clip(a, self._low_np, self._high_np).astype(np.float32)
        return a[0] if single else a

    def ready_to_update(self, buffer: ReplayBuffer) -> bool:
        """True once `learning_starts` steps are done and the buffer holds a batch."""
        return self.env_steps >= self.config.learning_starts and len(buffer) >= max(
            1, self.config.batch_size
        )

    # learning

    def target_action(self, next_obs: torch.Tensor) -> torch.Tensor:
        """pi'(s'), plus TD3's smoothing noise clip(N(0, policy_noise), +-noise_clip) times
        half the action range, clipped to the bounds (no noise without smoothing)."""
        cfg = self.config
        with torch.no_grad():
            a2 = self.actor_target(next_obs)
            if cfg.target_policy_smoothing:
                eps = torch.randn(a2.shape, generator=self.generator)
                eps = eps.mul_(cfg.policy_noise).clamp_(-cfg.noise_clip, cfg.noise_clip)
                a2 = torch.clamp(a2 + eps * self.scale, self.low, self.high)
            return a2

    def td_target(self, batch: Batch) -> torch.Tensor:
        """y = r + gamma (1 - terminated) min_j Q'_j(s', a'), a' from `target_action`."""
        with torch.no_grad():
            q2 = self.critic_target(batch.next_obs, self.target_action(batch.next_obs)).amin(0)
            return batch.reward + self.config.gamma * (1.0 - batch.terminated) * q2

    def td_errors(self, batch: Batch, y: torch.Tensor | None = None) -> torch.Tensor:
        """max over critics of |y - Q_j(s, a)| per row; ``y`` defaults to `td_target`."""
        if y is None:
            y = self.td_target(batch)
        with torch.no_grad():
            return (y - self.critic(batch.obs, batch.action)).abs_().amax(0)

    def ser_select(
        self, batch_s: Batch, batch_r: Batch
    ) -> tuple[Batch, torch.Tensor, torch.Tensor]:
        """Pick, element by element, whichever of E_s[i], E_r[i] has the larger |TD error|.

        Returns (chosen batch, its TD targets y, bool mask: True where E_s[i] was chosen).
        Ties go to E_s. The two batches are evaluated as one of twice the size.
        """
        b = batch_s.obs.shape[0]
        both = Batch(*(torch.cat((s, r)) for s, r in zip(batch_s, batch_r, strict=True)))
        y = self.td_target(both)
        err = self.td_errors(both, y)
        chose_s = err[:b] >= err[b:]
        rows = torch.arange(b) + b * (~chose_s)
        return both.select(rows), y.index_select(0, rows), chose_s

    def update(
        self, source: ReplayBuffer | Batch, label: int | None = None
    ) -> dict[str, torch.Tensor]:
        """One gradient update; returns losses as 0-d tensors (call .item() only to log).

        `source` is a buffer to sample from or a ready batch (trained on as is). With `ser`
        and a buffer, `label` (the label of the environment's current state) selects E_s;
        `label` is ignored without `ser`.

        Runs with denormal floats flushed to zero (turned off again on return): Adam's first
        moments of dead ReLU units decay into the denormal range within ~1000 updates, and
        arithmetic on them made updates ~1.5x slower after a few seconds of training.
        """
        torch.set_flush_denormal(True)
        try:
            return self._update(source, label)
        finally:
            torch.set_flush_denormal(False)

    def _update(self, source: ReplayBuffer | Batch, label: int | None) -> dict[str, torch.Tensor]:
        cfg = self.config
        info: dict[str, torch.Tensor] = {}
        if isinstance(source, ReplayBuffer):
            if cfg.ser:
                if label is None:
                    raise ValueError("SER needs the current context's label")
                if self.ser_one_pass:
                    return self._ser_update(source, label, info)
                batch_s = source.sample_label(label, cfg.batch_size)
                batch_r = source.sample(cfg.batch_size)
                batch, y, chose_s = self.ser_select(batch_s, batch_r)
                info["ser_similar_fraction"] = chose_s.float().mean()
            else:
                batch = source.sample(cfg.batch_size)
                y = self.td_target(batch)
        else:
            batch = source
            y = self.td_target(batch)

        q = self.critic(batch.obs, batch.action)
        critic_loss = (q - y).square().mean(1).sum()  # sum over critics of each MSE
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        info["critic_loss"] = critic_loss.detach()
        self._actor_step(batch.obs, info)
        return info

    def ser_sample(self, source: ReplayBuffer, label: int) -> SerPick:
        """Draw E_s (label `label`) and E_r (uniform), score both, pick per row as
        `ser_select` does, and keep the critics' pass over both for the regression.

        The same draws from the buffer's generator, in the same order, as `sample_label`
        then `sample`; one gather and one critic pass for the 2 x batch rows.
        """
        b = self.config.batch_size
        index = torch.cat((source.sample_label_indices(label, b), source.sample_indices(b)))
        both = source.gather(index)
        y_both = self.td_target(both)
        q_both, inputs = self.critic.trace(both.obs, both.action)
        with torch.no_grad():
            err = (y_both - q_both).abs_().amax(0)
            chose_s = err[:b] >= err[b:]
            rows = torch.arange(b) + b * (~chose_s)
            return SerPick(
                index.index_select(0, rows),
                chose_s,
                both.obs.index_select(0, rows),
                y_both.index_select(0, rows),
                q_both.index_select(1, rows),
                [inputs[0].index_select(0, rows), *(h.index_select(1, rows) for h in inputs[1:])],
            )

    def _ser_update(
        self, source: ReplayBuffer, label: int, info: dict[str, torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        """`ser_select` and the critic step of `_update` with one critic pass for both.

        The critics' forward pass over E_s and E_r, which scores them, also serves the
        chosen rows' regression: their activations are picked from it (`ser_sample`) and
        the gradients computed from them by `Critics.grads`, instead of a second forward
        pass and autograd. Same batches, same TD targets, same gradients bit for bit as
        `ser_select` followed by autograd (`tests/test_ser_one_pass.py`).
        """
        pick = self.ser_sample(source, label)
        with torch.no_grad():
            d = pick.q - pick.y
            critic_loss = d.square().mean(1).sum()
            # d loss / dq as autograd forms it: (1 / b, from the mean) * (2 d, from square)
            grad_q = torch.ones_like(d).div_(d.shape[1]).mul_(d.mul(2.0))
        for p, g in zip(self._critic_params, self.critic.grads(pick.inputs, grad_q), strict=True):
            p.grad = g
        self.critic_opt.step()
        info["ser_similar_fraction"] = pick.chose_s.float().mean()
        info["critic_loss"] = critic_loss
        self._actor_step(pick.obs, info)
        return info

    def _actor_step(self, obs: torch.Tensor, info: dict[str, torch.Tensor]) -> None:
        """Count the critic update; every `policy_update_frequency`-th, the actor's step on
        `obs` and the targets' Polyak step."""
        cfg = self.config
        self.n_updates += 1
        if self.n_updates % cfg.policy_update_frequency == 0:
            self.critic.requires_grad_(False)
            actor_loss = -self.critic.q1(obs, self.actor(obs)).mean()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            self.critic.requires_grad_(True)
            info["actor_loss"] = actor_loss.detach()
            with torch.no_grad():
                torch._foreach_lerp_(self._critic_target_params, self._critic_params, cfg.tau)
                torch._foreach_lerp_(self._actor_target_params, self._actor_params, cfg.tau)

    # checkpoints

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume bit-identically (buffer saved separately)."""
        return {
            "config": self.config.to_dict(),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "n_updates": self.n_updates,
            "env_steps": self.env_steps,
            "generator": self.generator.get_state(),
            "np_rng": self.np_rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a `state_dict()`; the network shapes must match this agent's config."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.n_updates = int(state["n_updates"])
        self.env_steps = int(state["env_steps"])
        self.generator.set_state(state["generator"])
        self.np_rng.bit_generator.state = state["np_rng"]


__all__ = [
    "Actor",
    "Critics",
    "SerPick",
    "TD3Agent",
]
