"""Training and evaluation: resume is exact, the CLI works, a policy flies over UDP."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import train_config

from agents.cli import main as cli_main
from agents.env.sar_env import SarEnv
from agents.learn.evaluate import run_episodes
from agents.learn.policy_io import load_policy
from agents.learn.train import train
from agents.sim.sim_process import SimProcess


def _params(path: Path) -> list[torch.Tensor]:
    agent, _ = load_policy(path)
    return [p.detach().clone() for p in agent.actor.parameters()]


def test_resume_continues_exactly(tmp_path: Path) -> None:
    whole = tmp_path / "whole"
    train(train_config(whole, 2300))
    part = tmp_path / "part"
    card = train(train_config(part, 1900))  # ends with the episode in progress at 1900 steps
    ck = torch.load(part / "checkpoint.pt", weights_only=True)
    assert 1900 <= ck["counters"]["step"] == card["steps"] < 1900 + 300
    assert ck["agent"]["n_updates"] > 0
    assert card["episodes"] == len((part / "episodes.csv").read_text().splitlines()) - 1
    train(train_config(part, 2300))  # resumes from that checkpoint
    for a, b in zip(_params(whole / "policy.pt"), _params(part / "policy.pt"), strict=True):
        assert torch.equal(a, b)
    rows_whole = (whole / "episodes.csv").read_text().splitlines()
    rows_part = (part / "episodes.csv").read_text().splitlines()
    strip = [",".join(r.split(",")[:-1]) for r in rows_whole]  # wall time differs
    assert strip == [",".join(r.split(",")[:-1]) for r in rows_part]
    train(train_config(part, 2300))  # finished: training it again changes nothing
    assert (part / "episodes.csv").read_text().splitlines() == rows_part
    with pytest.raises(ValueError, match="choose another --out"):
        train(train_config(part, 2400, seed=4))


def test_cli_train_then_evaluate_writes_table_and_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert (
        cli_main(
            [
                "train",
                "--algo",
                "td3",
                "--steps",
                "400",
                "--out",
                str(out),
                "--threads",
                "1",
                "--no-progress",
                "--eval-every",
                "300",
                "--eval-episodes",
                "2",
            ]
        )
        == 0
    )
    assert (out / "policy.pt").exists() and (out / "eval.csv").exists()
    assert json.loads((out / "config.json").read_text())["algorithm"]["ser"] is False
    capsys.readouterr()
    res = tmp_path / "eval.json"
    assert (
        cli_main(
            [
                "evaluate",
                str(out / "policy.pt"),
                "--missions",
                "e1,e3",
                "--episodes",
                "3",
                "--json",
                str(res),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "| success_rate |" in text and "e1" in text and "e3" in text
    data = json.loads(res.read_text())
    assert set(data["results"]) == {"e1", "e3"} and data["results"]["e1"]["n"] == 3
    assert cli_main(["evaluate", str(tmp_path / "missing.pt")]) == 2
    assert cli_main(["ahp", "--json"]) == 0


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_trained_policy_flies_over_udp_as_in_memory(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train(train_config(out, 1300, algo="td3"))
    agent, _ = load_policy(out / "policy.pt")
    local = SarEnv("e2", ahp=False)
    expected = run_episodes(local, agent, 2, 77, record_paths=True)
    local.close()
    port = _free_port()
    proc = SimProcess(port, mission="e2", seed=0, lockstep=True, airborne=True).start()
    try:
        remote = SarEnv("e2", endpoint=f"udpin:127.0.0.1:{port}", ahp=False)
        got = run_episodes(remote, agent, 2, 77, record_paths=True)
        remote.close()
    finally:
        assert proc.stop() == 0
    assert got["episodes"] == expected["episodes"]
    np.testing.assert_array_equal(
        np.array(got["paths"][0], dtype=float), np.array(expected["paths"][0], dtype=float)
    )


def test_evaluate_console_script_reports_bad_input() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "agents.cli", "train", "--steps", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "--steps must be at least 1" in proc.stderr
