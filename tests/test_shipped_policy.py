"""The policy shipped in the package loads, fits the environment, and flies an E2 mission."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.demo import DEFAULT_POLICY
from agents.env.sar_env import SarEnv
from agents.learn.policy_io import card_periods, load_policy
from agents.learn.rollout import fly_episodes, greedy


def test_shipped_policy_has_a_card_and_flies_e2() -> None:
    card = json.loads(Path(DEFAULT_POLICY).with_suffix(".json").read_text())
    assert card["train_config"]["algo"] == "ahp_td3" and card["training"]["steps"] >= 300_000
    assert set(card["evaluation"]["results"]) == {"e1", "e2", "e3"}
    assert Path(DEFAULT_POLICY).stat().st_size < 4 * 2**20
    agent, inner = load_policy(DEFAULT_POLICY)
    assert inner["steps"] == card["training"]["steps"]
    env = SarEnv("e2", ahp=False, periods_per_step=card_periods(inner))
    try:
        assert agent.obs_dim == env.observation_space.shape[0]
        (ep,) = fly_episodes(env, greedy(agent), [card["evaluation"]["seed_base"]])
    finally:
        env.close()
    assert ep.outcome is not None
    # a trained policy moves: it flies a path, not a hover on the spot
    assert ep.info["path_length_m"] > 30.0 and np.all(np.abs(np.array(ep.actions)) <= 1.0)


def test_evaluation_numbers_do_not_depend_on_the_thread_count(tmp_path: Path) -> None:
    from agents.cli import main as cli_main

    runs = {}
    for n in (1, 2):
        out = tmp_path / f"t{n}.json"
        args = ["evaluate", str(DEFAULT_POLICY), "--missions", "e2", "--episodes", "3"]
        assert cli_main([*args, "--threads", str(n), "--json", str(out), "--no-progress"]) == 0
        runs[n] = json.loads(out.read_text())
    assert runs[1]["meta"].pop("threads") == 1 and runs[2]["meta"].pop("threads") == 2
    assert json.dumps(runs[1]) == json.dumps(runs[2])


def test_evaluation_in_worker_processes_flies_the_same_episodes() -> None:
    from agents.learn.evaluate import evaluate

    agent, _ = load_policy(DEFAULT_POLICY)
    alone = evaluate(agent, ["e1", "e3"], 3, per_episode=True)
    apart = evaluate(agent, ["e1", "e3"], 3, per_episode=True, workers=2, chunk=2)
    assert list(apart) == ["e1", "e3"]
    assert json.dumps(alone) == json.dumps(apart)
    # each world cut into pieces of seeds (2 + 1), each piece in a fresh simulator
    assert [r["seed"] for r in apart["e3"]["episodes"]] == [1_000_000, 1_000_001, 1_000_002]
    assert len({r["steps"] for r in apart["e3"]["episodes"]}) > 1


def test_a_piece_that_fails_in_a_worker_raises_its_error() -> None:
    from agents.learn.evaluate import evaluate
    from sar_common.config import ConfigError

    agent, _ = load_policy(DEFAULT_POLICY)
    with pytest.raises(ConfigError, match="no mission 'nope'"):
        evaluate(agent, ["e1", "nope"], 4, workers=2, chunk=1)


def test_evaluation_workers_are_checked() -> None:
    from agents.learn.evaluate import evaluate

    agent, _ = load_policy(DEFAULT_POLICY)
    with pytest.raises(ValueError, match="workers must be at least 1, got 0"):
        evaluate(agent, ["e1"], 1, workers=0)
    with pytest.raises(ValueError, match="chunk must be at least 1 episode, got 0"):
        evaluate(agent, ["e1"], 1, workers=2, chunk=0)
    with pytest.raises(ValueError, match="needs the in-process simulator"):
        evaluate(agent, ["e1", "e2"], 1, endpoint="udpin:127.0.0.1:14540", workers=2)
