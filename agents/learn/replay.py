"""Replay buffer with context labels, for TD3 and similarity-based experience replay.

Experiences E = (s, a, r, s', terminated, l) live in tensors preallocated at full capacity
(a ring: the oldest is overwritten once full). The label l in 0..n_labels-1 is the state's
context category (l1..l4 of the paper as 0..3). For each label the buffer keeps the slots
holding that label in a dense index array, maintained incrementally on every write (swap
removal on overwrite), so a label-conditioned batch costs O(batch), like a uniform one.

Sampling uses a `torch.Generator` owned by the buffer; `state_dict()` includes its state, so
a run resumed from a checkpoint draws the same batches as an uninterrupted one.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch


class Batch(NamedTuple):
    """A batch of experiences, one row each. `terminated` is 1.0 at a true terminal state."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    label: torch.Tensor
    index: torch.Tensor

    def select(self, rows: torch.Tensor) -> Batch:
        """Rows `rows` of every field (a gather, no Python loop)."""
        return Batch(*(t.index_select(0, rows) for t in self))


class ReplayBuffer:
    """Ring buffer of labelled transitions with uniform and label-conditioned sampling.

    Store `terminated` (episode ended in a terminal state), not `truncated`: a time-limit
    cut must still bootstrap from s'.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        capacity: int,
        n_labels: int = 4,
        seed: int = 0,
    ) -> None:
        if capacity <= 0 or n_labels <= 0:
            raise ValueError("capacity and n_labels must be positive")
        self.obs_dim, self.action_dim = int(obs_dim), int(action_dim)
        self.capacity, self.n_labels = int(capacity), int(n_labels)
        self.obs = torch.zeros(capacity, obs_dim, dtype=torch.float32)
        self.next_obs = torch.zeros(capacity, obs_dim, dtype=torch.float32)
        self.action = torch.zeros(capacity, action_dim, dtype=torch.float32)
        self.reward = torch.zeros(capacity, dtype=torch.float32)
        self.terminated = torch.zeros(capacity, dtype=torch.float32)
        self.label = torch.zeros(capacity, dtype=torch.int64)
        # label_slots[l, :label_count[l]] are the slots holding label l (in no order);
        # slot_rank[i] is slot i's position in its label's row.
        self.label_slots = torch.zeros(n_labels, capacity, dtype=torch.int64)
        self.slot_rank = torch.zeros(capacity, dtype=torch.int64)
        self.label_count = [0] * n_labels
        self.pos = 0
        self.size = 0
        self.generator = torch.Generator().manual_seed(seed)
        # numpy views share memory with the tensors: per-step writes are cheaper through them.
        self._np = {
            k: getattr(self, k).numpy()
            for k in (
                "obs",
                "next_obs",
                "action",
                "reward",
                "terminated",
                "label",
                "label_slots",
                "slot_rank",
            )
        }

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        label: int,
    ) -> None:
        """Store one transition, overwriting the oldest when full."""
        label = int(label)
        if not 0 <= label < self.n_labels:
            raise ValueError(f"label {label} outside 0..{self.n_labels - 1}")
        a = self._np
        i = self.pos
        if self.size == self.capacity:
            self._remove_slot(i, int(a["label"][i]))
        a["obs"][i] = obs
        a["next_obs"][i] = next_obs
        a["action"][i] = action
        a["reward"][i] = reward
        a["terminated"][i] = float(terminated)
        a["label"][i] = label
        n = self.label_count[label]
        a["label_slots"][label, n] = i
        a["slot_rank"][i] = n
        self.label_count[label] = n + 1
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def _remove_slot(self, i: int, label: int) -> None:
        """Drop slot i from its label's index row by moving that row's last entry into it."""
        slots, rank = self._np["label_slots"], self._np["slot_rank"]
        last = self.label_count[label] - 1
        r = rank[i]
        moved = slots[label, last]
        slots[label, r] = moved
        rank[moved] = r
        self.label_count[label] = last

    def count(self, label: int) -> int:
        """Number of stored experiences with `label`."""
        return self.label_count[label]

    def sample_indices(self, batch_size: int) -> torch.Tensor:
        """Slots drawn uniformly with replacement from the whole buffer."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        return torch.randint(0, self.size, (batch_size,), generator=self.generator)

    def sample_label_indices(self, label: int, batch_size: int) -> torch.Tensor:
        """Slots drawn uniformly with replacement among experiences with `label`.

        Falls back to uniform sampling over the whole buffer when no experience has that
        label yet (early in training, or a context the agent has not visited).
        """
        n = self.label_count[label]
        if n == 0:
            return self.sample_indices(batch_size)
        j = torch.randint(0, n, (batch_size,), generator=self.generator)
        return self.label_slots[label].index_select(0, j)

    def gather(self, index: torch.Tensor) -> Batch:
        """The experiences at slots `index`."""
        return Batch(
            self.obs.index_select(0, index),
            self.action.index_select(0, index),
            self.reward.index_select(0, index),
            self.next_obs.index_select(0, index),
            self.terminated.index_select(0, index),
            self.label.index_select(0, index),
            index,
        )

    def sample(self, batch_size: int) -> Batch:
        """A uniform batch."""
        return self.gather(self.sample_indices(batch_size))

    def sample_label(self, label: int, batch_size: int) -> Batch:
        """A batch of experiences with `label` (uniform if none has it yet)."""
        return self.gather(self.sample_label_indices(label, batch_size))

    def state_dict(self) -> dict[str, Any]:
        """Contents (only the filled rows), ring position, label indices and sampler RNG."""
        n = self.size
        return {
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "capacity": self.capacity,
            "n_labels": self.n_labels,
            "pos": self.pos,
            "size": n,
            "obs": self.obs[:n].clone(),
            "next_obs": self.next_obs[:n].clone(),
            "action": self.action[:n].clone(),
            "reward": self.reward[:n].clone(),
            "terminated": self.terminated[:n].clone(),
            "label": self.label[:n].clone(),
            "slot_rank": self.slot_rank[:n].clone(),
            "label_count": list(self.label_count),
            "label_slots": [
                self.label_slots[k, :c].clone() for k, c in enumerate(self.label_count)
            ],
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a `state_dict()` into this buffer (same dimensions and capacity)."""
        for key in ("obs_dim", "action_dim", "capacity", "n_labels"):
            if state[key] != getattr(self, key):
                raise ValueError(f"buffer {key} {getattr(self, key)} != saved {state[key]}")
        n = state["size"]
        for key in ("obs", "next_obs", "action", "reward", "terminated", "label", "slot_rank"):
            getattr(self, key)[:n] = state[key]
        self.label_count = list(state["label_count"])
        for k, slots in enumerate(state["label_slots"]):
            self.label_slots[k, : len(slots)] = slots
        self.pos, self.size = state["pos"], n
        self.generator.set_state(state["generator"])
