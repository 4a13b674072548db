"""SIGINT and SIGTERM lose nothing and leave nothing running.

Training interrupted mid-episode saves a checkpoint at once and, run again with the
same command, ends bit-identical to a run never interrupted; the demo stopped by
SIGTERM leaves no simulator behind.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from conftest import train_config

from agents.learn.torch_files import load_dict
from agents.learn.train import train

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
STEPS = 2000


def _wait_for(condition: Callable[[], bool], proc: subprocess.Popen, timeout_s: float) -> None:
    """Poll ``condition`` until it holds; fail if ``proc`` exits first or time runs out."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.05)


def _read_progress_until(proc: subprocess.Popen, step: int) -> str:
    """Read the training's progress bar on stderr until it shows ``step``; what was read."""
    seen = ""
    while True:
        chunk = proc.stderr.read1(4096).decode()
        assert chunk, f"training ended before step {step}: {seen}"
        seen += chunk
        counts = re.findall(rf"(\d+)/{STEPS}", seen[-400:])
        if counts and int(counts[-1]) >= step:
            return seen


def _same(a: Any, b: Any, where: str = "") -> None:
    """Recursive equality; tensors must be bit-identical."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype, where
        assert torch.equal(a, b), where
    elif isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{k}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _comparable(ck: dict[str, Any]) -> dict[str, Any]:
    ck = dict(ck)
    ck["counters"] = {k: v for k, v in ck["counters"].items() if k != "wall_s"}
    ck["train_config"] = {
        k: v for k, v in ck["train_config"].items() if k not in ("out", "progress")
    }
    return ck


def _train_command(out: Path) -> list[str]:
    cfg = train_config(out, STEPS)
    return [
        sys.executable,
        "-m",
        "agents.cli",
        "train",
        *("--algo", cfg.algo, "--mission", cfg.mission, "--seed", str(cfg.seed)),
        *("--steps", str(STEPS), "--out", str(out), "--threads", "1"),
        *("--checkpoint-every", str(cfg.checkpoint_every), "--eval-every", str(cfg.eval_every)),
        *("--eval-episodes", str(cfg.eval_episodes)),
    ]


def test_sigint_mid_episode_then_the_same_command_ends_bit_identical(tmp_path: Path) -> None:
    whole = tmp_path / "whole"
    train(train_config(whole, STEPS))
    out = tmp_path / "interrupted"
    cmd = _train_command(out)
    interrupts = 0
    at = 1150  # past learning_starts: networks, optimisers and SER are all in play
    while True:
        proc = subprocess.Popen(cmd, env=ENV, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
        seen = _read_progress_until(proc, at)  # the bar counts steps, not episodes
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=120)
        stderr = seen + rest.decode()
        said = [line for line in re.split(r"[\r\n]", stderr) if line.startswith("uav-sar-agent")]
        assert proc.returncode == 130, stderr
        assert "Traceback" not in stderr and len(said) == 1, stderr
        assert "SIGINT at step" in said[0] and str(out / "checkpoint.pt") in said[0]
        assert "to resume, run the same command: uav-sar-agent train" in said[0]
        ck = load_dict(out / "checkpoint.pt", "checkpoint")
        interrupts += 1
        assert at <= ck["counters"]["step"] < STEPS
        if len(ck["episode"]["actions"]) > 0 or interrupts == 3:
            break  # an interrupt between two episodes is retried: this test wants one mid-way
        at = ck["counters"]["step"] + 100
    assert len(ck["episode"]["actions"]) > 0, "no interrupt landed mid-episode"
    done = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    _same(
        _comparable(load_dict(whole / "checkpoint.pt", "checkpoint")),
        _comparable(load_dict(out / "checkpoint.pt", "checkpoint")),
    )
    policy_whole = load_dict(whole / "policy.pt", "policy")["actor"]
    _same(policy_whole, load_dict(out / "policy.pt", "policy")["actor"])
    strip = [r.rsplit(",", 1)[0] for r in (whole / "episodes.csv").read_text().splitlines()]
    assert strip == [r.rsplit(",", 1)[0] for r in (out / "episodes.csv").read_text().splitlines()]


def _processes_mentioning(text: str) -> list[int]:
    """Process ids whose command line contains ``text``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmdline:
            found.append(int(entry.name))
    return found


def test_sigterm_to_the_demo_stops_its_simulator(tmp_path: Path) -> None:
    out = tmp_path / "demo_out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "agents.demo", "--episodes", "50", "--out", str(out)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = proc.stdout.readline()  # printed once the simulator process exists
        assert "simulator (pid " in first, first + proc.stderr.read()
        sim_pid = int(first.split("(pid ")[1].split(")")[0])
        _wait_for(lambda: sim_pid in _processes_mentioning(str(out)), proc, 60)  # past its exec
        _wait_for(lambda: (out / "episode_000.png").exists(), proc, 300)  # flying by now
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = stderr.strip().splitlines()
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert lines == ["uav-sar-demo: stopped by SIGTERM; the simulator is stopped"], lines
    assert _processes_mentioning(str(out)) == []
    try:
        os.kill(sim_pid, 0)
    except ProcessLookupError:
        pass
    else:
        raise AssertionError(f"simulator {sim_pid} still exists")


def test_a_signal_during_a_periodic_evaluation_is_resumed_exactly(
    tmp_path: Path, monkeypatch
) -> None:
    import agents.learn.train as train_module
    from agents.interrupt import Interrupted
    from agents.learn.train import TrainingInterrupted

    steps, every = 1300, 1100
    whole = tmp_path / "whole"
    train(train_config(whole, steps, eval_every=every, eval_episodes=1))
    real = train_module.run_episodes
    calls = []

    def interrupted_once(*args: Any, **kw: Any) -> dict[str, Any]:
        calls.append(1)
        if len(calls) == 1:
            raise Interrupted(signal.SIGTERM)  # what the handler raises mid-evaluation
        return real(*args, **kw)

    monkeypatch.setattr(train_module, "run_episodes", interrupted_once)
    part = tmp_path / "part"
    cfg = train_config(part, steps, eval_every=every, eval_episodes=1)
    try:
        train(cfg)
    except TrainingInterrupted as exc:
        assert exc.exit_code == 143 and every <= exc.step < steps
    else:
        raise AssertionError("training was not interrupted")
    ck = load_dict(part / "checkpoint.pt", "checkpoint")
    assert ck["schedule"]["pending_eval"] and len(ck["episode"]["actions"]) == 0
    train(cfg)
    _same(
        _comparable(load_dict(whole / "checkpoint.pt", "checkpoint")),
        _comparable(load_dict(part / "checkpoint.pt", "checkpoint")),
    )
    rows = [r.rsplit(",", 1)[0] for r in (whole / "eval.csv").read_text().splitlines()]
    assert rows == [r.rsplit(",", 1)[0] for r in (part / "eval.csv").read_text().splitlines()]
