"""Replay buffer: ring overwrite, per-label indices, label-conditioned sampling, save/load."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from agents.learn.replay import ReplayBuffer

OBS, ACT = 3, 2


def add(buf: ReplayBuffer, k: int, label: int) -> None:
    """Transition number k: obs = k, reward = k, so rows are identifiable."""
    buf.add(np.full(OBS, k), np.full(ACT, -k), float(k), np.full(OBS, k + 0.5), k % 7 == 0, label)


def check_label_index(buf: ReplayBuffer) -> None:
    """Each label's index row holds exactly the filled slots with that label."""
    labels = buf.label[: buf.size].numpy()
    for lab in range(buf.n_labels):
        slots = buf.label_slots[lab, : buf.count(lab)].numpy()
        assert sorted(slots) == list(np.flatnonzero(labels == lab))
        assert np.array_equal(buf.slot_rank[slots].numpy(), np.arange(len(slots)))
    assert sum(buf.count(lab) for lab in range(buf.n_labels)) == buf.size


def test_ring_wraps_and_label_index_follows_overwrites() -> None:
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(OBS, ACT, capacity=10, n_labels=4, seed=0)
    labels = rng.integers(0, 4, 37)
    for k, lab in enumerate(labels):
        add(buf, k, int(lab))
        check_label_index(buf)
    assert len(buf) == 10 and buf.pos == 37 % 10
    # slot i holds the newest transition k with k % 10 == i
    newest = {k % 10: k for k in range(37)}
    for i, k in newest.items():
        assert buf.reward[i].item() == k
        assert buf.obs[i].tolist() == [k] * OBS
        assert buf.next_obs[i].tolist() == [k + 0.5] * OBS
        assert buf.action[i].tolist() == [-k] * ACT
        assert buf.terminated[i].item() == float(k % 7 == 0)
        assert buf.label[i].item() == labels[k]


def test_label_that_vanishes_on_overwrite() -> None:
    buf = ReplayBuffer(OBS, ACT, capacity=4, n_labels=4)
    add(buf, 0, 3)
    for k in range(1, 4):
        add(buf, k, 0)
    assert buf.count(3) == 1
    add(buf, 4, 1)  # overwrites the only label-3 experience
    assert buf.count(3) == 0 and buf.count(1) == 1 and buf.count(0) == 3
    check_label_index(buf)


def test_label_batches_hold_only_that_label() -> None:
    rng = np.random.default_rng(1)
    buf = ReplayBuffer(OBS, ACT, capacity=500, n_labels=4)
    for k in range(1300):
        add(buf, k, int(rng.choice(4, p=[0.7, 0.2, 0.09, 0.01])))
    for lab in range(4):
        batch = buf.sample_label(lab, 256)
        assert batch.obs.shape == (256, OBS)
        assert torch.all(batch.label == lab)
        assert torch.equal(buf.label[batch.index], batch.label)
        assert torch.equal(batch.reward, buf.reward[batch.index])
    # a rare label's every experience is reachable
    rare = set(buf.label_slots[3, : buf.count(3)].tolist())
    assert 0 < len(rare) < 20
    assert set(buf.sample_label_indices(3, 4000).tolist()) == rare


def test_missing_label_falls_back_to_uniform() -> None:
    buf = ReplayBuffer(OBS, ACT, capacity=100, n_labels=4)
    for k in range(50):
        add(buf, k, k % 2)
    batch = buf.sample_label(3, 400)
    assert batch.obs.shape == (400, OBS)
    assert set(batch.label.tolist()) == {0, 1}
    assert int(batch.index.max()) < 50


def test_uniform_sampling_covers_filled_part_only() -> None:
    buf = ReplayBuffer(OBS, ACT, capacity=100, n_labels=4)
    for k in range(30):
        add(buf, k, 0)
    idx = buf.sample_indices(5000)
    assert int(idx.min()) == 0 and int(idx.max()) == 29
    assert buf.sample(128).reward.dtype == torch.float32


def test_bad_label_and_empty_buffer_raise() -> None:
    buf = ReplayBuffer(OBS, ACT, capacity=10, n_labels=4)
    with pytest.raises(ValueError):
        buf.sample(4)
    with pytest.raises(ValueError):
        add(buf, 0, 4)


def test_save_load_resumes_identically() -> None:
    rng = np.random.default_rng(2)
    a = ReplayBuffer(OBS, ACT, capacity=64, n_labels=4, seed=5)
    for k in range(100):
        add(a, k, int(rng.integers(4)))
    a.sample(8)
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    b = ReplayBuffer(OBS, ACT, capacity=64, n_labels=4, seed=99)
    b.load_state_dict(torch.load(blob, weights_only=False))
    for k in range(100, 140):
        lab = int(rng.integers(4))
        add(a, k, lab)
        add(b, k, lab)
        for lab2 in range(4):
            assert torch.equal(a.sample_label(lab2, 16).index, b.sample_label(lab2, 16).index)
        assert torch.equal(a.sample(16).obs, b.sample(16).obs)
    check_label_index(b)
    for key in ("obs", "next_obs", "action", "reward", "terminated", "label"):
        assert torch.equal(getattr(a, key), getattr(b, key))


def test_load_rejects_other_shapes() -> None:
    a = ReplayBuffer(OBS, ACT, capacity=8)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(OBS, ACT, capacity=16).load_state_dict(a.state_dict())
