"""Bad input is one line on stderr and exit status 2, never a traceback.

The simulator and tools/fly_mission.py run as subprocesses, as a user runs them;
``uav-sar-agent`` cases call its ``main`` in this process (what the console script
calls), and two of them run it as a subprocess too.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

import numpy as np
import pytest
import torch

from agents.cli import main as agent_main
from agents.learn.torch_files import FileError, load_dict

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
POLICY = ROOT / "agents" / "policies" / "ahp_td3.pt"
AGENT = [sys.executable, "-m", "agents.cli"]
SIM = [sys.executable, "-m", "uav_sar_sim"]
FLY = [sys.executable, str(ROOT / "tools" / "fly_mission.py")]


def one_line_error(cmd: list[str]) -> str:
    """Run ``cmd``; assert exit status 2 and a single stderr line; return that line."""
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=500)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def agent_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """``uav-sar-agent ARGV`` in this process: exit status 2 and one stderr line, returned."""
    capsys.readouterr()
    code = agent_main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    return lines[0]


def _bad_policies(tmp: Path) -> Iterator[tuple[Path, str]]:
    """(file, what the message must say) for files that are not a loadable policy."""
    garbage = tmp / "garbage.pt"
    garbage.write_bytes(np.random.default_rng(0).bytes(3000))
    yield garbage, "not a policy file (not a torch file)"
    truncated = tmp / "truncated.pt"
    truncated.write_bytes(POLICY.read_bytes()[: POLICY.stat().st_size // 2])
    yield truncated, "not a policy file (truncated or corrupt)"
    empty = tmp / "empty.pt"
    empty.write_bytes(b"")
    yield empty, "not a policy file (empty)"
    a_list = tmp / "list.pt"
    torch.save([1, 2, 3], a_list)
    yield a_list, "not a uav-sar-sim"
    other = tmp / "other_dict.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    yield other, "not a policy file (neither a uav-sar-sim policy nor a checkpoint)"
    code = tmp / "objects.pt"
    torch.save({"format": "uav-sar-sim policy 1", "path": PurePosixPath("/x")}, code)
    yield code, "could run code"
    damaged = tmp / "damaged.pt"
    data = torch.load(POLICY, weights_only=True)
    data["actor"] = {k: v[..., :1] for k, v in data["actor"].items()}
    torch.save(data, damaged)
    yield damaged, "not a policy file (damaged: its weights do not fit its network)"
    yield tmp, "not a file"


def test_junk_files_are_not_policy_files_without_warnings(tmp_path: Path) -> None:
    """Random bytes make torch's unpickler fail in many ways ("pop from empty list", "list
    index out of range", a UnicodeDecodeError, a bare number) and warn of odd pickle
    protocols; every one must say the file is not a policy file, in the file's terms."""
    rng = np.random.default_rng(1)
    junk = tmp_path / "junk.pt"
    said = set()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(400):
            junk.write_bytes(rng.bytes(int(rng.integers(1, 4000))))
            with pytest.raises(FileError) as caught:
                load_dict(junk, "policy")
            said.add(str(caught.value).removeprefix(f"{junk}: "))
    assert said == {
        "not a policy file (not a torch file)",
        "not a policy file (truncated or corrupt)",
    }


def test_evaluate_names_each_bad_policy_file(tmp_path: Path, capsys) -> None:
    for path, what in _bad_policies(tmp_path):
        line = agent_error(["evaluate", str(path), "--episodes", "1"], capsys)
        assert str(path) in line and what in line, line
    line = one_line_error([*AGENT, "evaluate", str(tmp_path / "garbage.pt")])
    assert "garbage.pt: not a policy file (not a torch file)" in line


def test_the_shipped_policy_loads_without_running_code() -> None:
    data = torch.load(POLICY, weights_only=True)
    assert data["format"] == "uav-sar-sim policy 1"


def _fake_run(out: Path, **train_config: object) -> Path:
    """A run folder whose checkpoint says it trains ``train_config`` (nothing else needed)."""
    cfg = {"algo": "ahp_td3", "mission": "train", "seed": 0, "l4_variant": "table1"}
    cfg.update(train_config)
    out.mkdir(parents=True)
    path = out / "checkpoint.pt"
    torch.save({"train_config": cfg, "agent": {}, "buffer": {}, "counters": {}}, path)
    return path


def test_train_refuses_another_mission_algorithm_or_seed_in_a_run_folder(
    tmp_path: Path, capsys
) -> None:
    run = tmp_path / "run"
    ckpt = _fake_run(run)
    before = ckpt.read_bytes()
    for change, said in (
        (["--mission", "e3"], "mission train, not mission e3"),
        (["--algo", "td3"], "algo ahp_td3, not algo td3"),
        (["--seed", "4"], "seed 0, not seed 4"),
    ):
        line = agent_error(["train", "--out", str(run), *change], capsys)
        assert said in line and "--force" in line and str(ckpt) in line, line
    assert ckpt.read_bytes() == before
    only_config = tmp_path / "only_config"
    only_config.mkdir()
    (only_config / "config.json").write_text(json.dumps({"train": {"mission": "train"}}))
    line = agent_error(["train", "--out", str(only_config), "--mission", "e3"], capsys)
    assert "mission train, not mission e3" in line


def test_train_force_starts_the_run_afresh(tmp_path: Path) -> None:
    run = tmp_path / "run"
    _fake_run(run, mission="e3")
    (run / "episodes.csv").write_text("stale\n")
    argv = ["train", "--out", str(run), "--steps", "1", "--threads", "1", "--no-progress"]
    assert agent_main([*argv, "--eval-episodes", "1", "--force"]) == 0
    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    assert ck["train_config"]["mission"] == "train" and ck["counters"]["episode"] == 1
    assert "stale" not in (run / "episodes.csv").read_text()


@pytest.mark.parametrize("kind", ["garbage", "truncated", "policy"])
def test_train_names_an_unreadable_or_wrong_checkpoint(tmp_path: Path, kind: str, capsys) -> None:
    run = tmp_path / "run"
    run.mkdir()
    ckpt = run / "checkpoint.pt"
    if kind == "garbage":
        ckpt.write_bytes(os.urandom(5000))
    elif kind == "truncated":
        ckpt.write_bytes(POLICY.read_bytes()[:1000])
    else:
        ckpt.write_bytes(POLICY.read_bytes())
    line = agent_error(["train", "--out", str(run), "--steps", "1"], capsys)
    assert str(ckpt) in line and "--force" in line, line
    if kind == "policy":
        assert "not a training checkpoint" in line


def test_train_bad_settings_are_one_line_and_leave_no_folder(tmp_path: Path, capsys) -> None:
    line = one_line_error([*AGENT, "train", "--threads", "0", "--out", str(tmp_path / "a")])
    assert "--threads must be at least 1" in line
    new = tmp_path / "new_run"
    line = agent_error(["train", "--mission", "e22", "--out", str(new)], capsys)
    assert "e22" in line
    assert not new.exists() and not (tmp_path / "a").exists()


def _busy_udp_port() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("0.0.0.0", 0))
    return s


def test_fly_mission_bad_input_is_one_line(tmp_path: Path) -> None:
    line = one_line_error([*FLY, "--mission", "e22"])
    assert "e22" in line and "HEARTBEAT" not in line, line
    with _busy_udp_port() as busy:
        port = busy.getsockname()[1]
        line = one_line_error([*FLY, "--port", str(port)])
    assert f"127.0.0.1:{port} is already in use" in line and "--port" in line, line


def test_the_simulator_names_the_port_it_could_not_bind() -> None:
    with _busy_udp_port() as busy:
        port = busy.getsockname()[1]
        line = one_line_error(
            [*SIM, "--mavlink", "udpout:127.0.0.1:14999", "--local-port", str(port)]
        )
        assert f":{port} is already in use" in line and "--local-port" in line, line
        assert "14999" not in line
        line = one_line_error([*SIM, "--mavlink", f"udpin:0.0.0.0:{port}"])
        assert f":{port} is already in use" in line, line


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again: nothing accepts there


@pytest.mark.parametrize("command", ["fly", "evaluate"])
def test_a_busy_or_refused_endpoint_is_named_with_the_fix(command: str, capsys) -> None:
    argv = [command, str(POLICY), "--endpoint"]
    with _busy_udp_port() as busy:
        port = busy.getsockname()[1]
        line = agent_error([*argv, f"udpin:127.0.0.1:{port}"], capsys)
    assert f"endpoint udpin:127.0.0.1:{port}: UDP port 127.0.0.1:{port} is already in use" in line
    assert "choose another port" in line and "Errno" not in line, line
    port = _free_tcp_port()
    line = agent_error([*argv, f"tcp:127.0.0.1:{port}"], capsys)
    assert f"nothing accepts TCP connections on 127.0.0.1:{port}" in line, line
    assert "start the vehicle first" in line and "Errno" not in line, line


@pytest.mark.slow
def test_fly_with_nothing_listening_exits_2_on_stderr() -> None:
    """As evaluate does: the endpoint opens, but no HEARTBEAT comes."""
    with _busy_udp_port() as s:
        port = s.getsockname()[1]
    cmd = [*AGENT, "fly", str(POLICY), "--endpoint", f"udpin:127.0.0.1:{port}"]
    line = one_line_error([*cmd, "--connect-timeout", "1"])
    assert line.startswith(f"uav-sar-agent: no autopilot HEARTBEAT on udpin:127.0.0.1:{port}")


def test_an_unknown_mission_lists_the_known_ones(tmp_path: Path, capsys) -> None:
    known = "e1, e2, e3, near, open, s1, s2, s3, train"
    for argv in (
        ["evaluate", str(POLICY), "--missions", "e9", "--episodes", "1"],
        ["fly", str(POLICY), "--endpoint", "udpin:127.0.0.1:0", "--mission", "e9"],
        ["train", "--mission", "e9", "--out", str(tmp_path / "run")],
    ):
        line = agent_error(argv, capsys)
        assert f"no mission 'e9' (the missions in {ROOT / 'missions'}: {known})" in line, line


@pytest.mark.slow
def test_the_simulator_lists_the_known_missions() -> None:
    line = one_line_error([*SIM, "--mission", "e9"])
    assert "no mission 'e9'" in line and "e1, e2, e3, near, open, s1, s2, s3, train" in line, line


def _missions_copy(tmp_path: Path, file: str, good: str, bad: str) -> Path:
    """The missions folder, copied, with ``good`` replaced by ``bad`` in ``file``."""
    import shutil

    folder = tmp_path / "missions"
    shutil.copytree(ROOT / "missions", folder)
    text = (folder / file).read_text()
    assert good in text
    (folder / file).write_text(text.replace(good, bad))
    return folder


@pytest.mark.parametrize(
    "file,good,bad,said",
    [
        (
            "reward.toml",
            "arrival_bonus = 50.0",
            "arival_bonus = 50.0",
            "reward.toml: missing key 'arrival_bonus' (did you mean 'arival_bonus'?)",
        ),
        (
            "e2.toml",
            "max_steps = 300",
            "max_step = 300",
            "e2.toml: [episode] max_steps: missing (did you mean 'max_step'?)",
        ),
        (
            "algorithms.toml",
            "policy_noise",
            "policy_nosie",
            "missing key 'policy_noise' (did you mean 'policy_nosie'?)",
        ),
    ],
)
def test_a_misspelt_required_key_is_named_with_its_misspelling(
    tmp_path: Path, monkeypatch, capsys, file: str, good: str, bad: str, said: str
) -> None:
    monkeypatch.setenv("UAV_SAR_MISSIONS", str(_missions_copy(tmp_path, file, good, bad)))
    argv = ["train", "--mission", "e2", "--steps", "1", "--out", str(tmp_path / "run")]
    line = agent_error(argv, capsys)
    assert said in line, line
