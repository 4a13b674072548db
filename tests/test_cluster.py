"""reproduce.py run on Ray and on local processes: a killed worker changes no cell's result."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from reproduction import cli
from reproduction.progress import cell_line, grid_eta, read_cell
from reproduction.store import read_json
from sar_common.provenance import cpu_kind, machine_info

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "reproduce.py"
STEPS = 1500
GRID = [
    "--only", "td3:0", "--only", "ahp_td3:0", "--steps", str(STEPS), "--episodes", "1",
    "--checkpoint-every", "500", "--eval-episodes", "1", "--threads", "1", "--cpus", "2",
]  # fmt: skip
WALL = {"wall_s", "train_wall_s", "train_session_wall_s", "eval_wall_s", "finished", "cost"}


def _env() -> dict[str, str]:
    paths = [str(ROOT), str(ROOT / "tools"), os.environ.get("PYTHONPATH", "")]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}


def _cells(out: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / "cells").glob("*.json"))}


def _same_result(a: dict, b: dict) -> None:
    """Equal records but for wall times, paths and provenance."""
    assert a["results"] == b["results"]
    card_a = {k: v for k, v in a["card"].items() if k not in WALL}
    assert card_a == {k: v for k, v in b["card"].items() if k not in WALL}
    for key in ("algo", "seed", "steps", "episodes", "seed_base", "missions", "threads"):
        assert a[key] == b[key], key


def _actor(path: Path) -> list[torch.Tensor]:
    return list(torch.load(path, weights_only=True)["actor"].values())


def _episodes(folder: Path) -> list[str]:
    rows = (folder / "episodes.csv").read_text().splitlines()
    return [row.rsplit(",", 1)[0] for row in rows]  # the last column is wall time


def _kill_after_first_checkpoint(folder: Path, proc: subprocess.Popen) -> int:
    """SIGKILL the worker training ``folder`` once it has a checkpoint and is still training."""
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        info = read_json(folder / "progress.json") or {}
        if (folder / "checkpoint.pt").exists() and info.get("phase") == "training":
            os.kill(int(info["pid"]), signal.SIGKILL)
            return int(info["pid"])
        time.sleep(0.05)
    raise AssertionError(f"{folder} never reached its first checkpoint while training")


def _run_killing(backend: str, root: Path, victim: str) -> str:
    """The tiny grid through ``reproduce.py run`` with ``victim``'s worker killed once."""
    proc = subprocess.Popen(
        [sys.executable, str(SCRIPT), "run", *GRID, "--backend", backend,
         "--progress-every", "5", "--runs", str(root / "runs"), "--out", str(root / "out")],
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        killed = _kill_after_first_checkpoint(root / "runs" / victim, proc)
        output, _ = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    for name in ("td3_s0", "ahp_td3_s0"):
        progress = json.loads((root / "runs" / name / "progress.json").read_text())
        assert progress["starts"] == (2 if name == victim else 1), (name, progress)
        assert name != victim or progress["pid"] != killed
    assert "resuming" in (root / "runs" / victim / "cell.log").read_text()
    return output


def test_killed_workers_resume_and_ray_and_local_processes_agree(tmp_path: Path) -> None:
    """Each cell once killed after its first checkpoint (on one backend) and once not."""
    pytest.importorskip("ray")
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    output = _run_killing("local", local, "td3_s0")
    assert "cells run on local worker processes" in output
    output = _run_killing("ray", on_ray, "ahp_td3_s0")
    assert "cells run on a local Ray instance" in output

    ref, got = _cells(local / "out"), _cells(on_ray / "out")
    assert set(ref) == set(got) == {"td3_s0", "ahp_td3_s0"}
    for name in ref:
        _same_result(ref[name], got[name])
        assert got[name]["node"] and len(got[name]["git"]["commit"]) == 40
        assert got[name]["cost"]["peak_rss_mb"] > 100
        assert got[name]["card"]["steps"] >= STEPS
        a, b = local / "runs" / name, on_ray / "runs" / name
        assert _episodes(a) == _episodes(b)
        for x, y in zip(_actor(a / "policy.pt"), _actor(b / "policy.pt"), strict=True):
            assert torch.equal(x, y)


def test_sigterm_to_the_run_saves_says_how_to_resume_and_leaves_nothing(tmp_path: Path) -> None:
    """SIGTERM to the driver's process group, as a shell's stop or a scheduler sends it.

    Every process stops, the worker saves its checkpoint, the driver says how to go on and
    leaves no semaphore behind (a worker's exit must not leak one), and the same command
    resumes the cell from that checkpoint to a complete record.
    """
    command = [
        sys.executable, str(SCRIPT), "run", "--only", "td3:0", "--steps", str(STEPS),
        "--episodes", "1", "--checkpoint-every", "500", "--eval-episodes", "1",
        "--threads", "1", "--cpus", "1", "--backend", "local", "--no-progress",
        "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
    ]  # fmt: skip
    folder = tmp_path / "runs" / "td3_s0"
    proc = subprocess.Popen(
        command, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 600
        while not (folder / "checkpoint.pt").exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        worker = int(read_json(folder / "progress.json")["pid"])
        os.killpg(proc.pid, signal.SIGTERM)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert "stopped by SIGTERM; run the same command to resume" in stderr
    assert "leaked" not in stderr and "Traceback" not in stderr, stderr
    with pytest.raises(ProcessLookupError):
        os.kill(worker, 0)
    log = (folder / "cell.log").read_text()
    assert "stopped by SIGTERM; the checkpoint is saved" in log
    assert not (tmp_path / "out" / "cells" / "td3_s0.json").exists()

    again = subprocess.run(command, env=_env(), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert "leaked" not in again.stderr
    resumed = [ln for ln in (folder / "cell.log").read_text().splitlines() if " resuming " in ln]
    assert len(resumed) == 1 and f"({cpu_kind(machine_info())}, " in resumed[0], resumed
    record = _cells(tmp_path / "out")["td3_s0"]
    assert record["card"]["steps"] >= STEPS
    assert json.loads((folder / "progress.json").read_text())["starts"] == 2


def test_bad_address_is_one_line(tmp_path: Path, capsys) -> None:
    code = cli.main(["run", "--only", "td3:0", "--address", "no such head", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--address 'no such head'" in err


def test_progress_line_from_a_run_folder(tmp_path: Path) -> None:
    folder = tmp_path / "td3_s0"
    folder.mkdir()
    assert read_cell(folder, "td3_s0", 1000, 0.0).phase == "queued"
    (folder / "progress.json").write_text(
        json.dumps({"phase": "training", "node": "n1", "starts": 2, "started": 10.0})
    )
    (folder / "episodes.csv").write_text("episode,step,success,wall_s\n1,200,0,2.0\n2,400,1,4.0\n")
    cell = read_cell(folder, "td3_s0", 1000, 5.0)
    assert (cell.steps, cell.success, cell.rate, cell.eta_s) == (400, 0.5, 100.0, 6.0)
    line = cell_line(cell)
    assert "td3_s0" in line and "n1" in line and "400/1000" in line and "50 %" in line
    assert "ETA 0m06s" in line and "(start 2)" in line
    assert read_cell(folder, "td3_s0", 1000, 20.0).phase == "queued"  # an older session's
    queued = read_cell(tmp_path / "ddpg_s0", "ddpg_s0", 1000, 0.0)
    assert grid_eta([cell, queued], slots=2) == pytest.approx(1600 / 200)


def test_eta_counts_to_the_episode_cap_when_it_comes_before_the_step_budget(
    tmp_path: Path,
) -> None:
    folder = tmp_path / "td3_s0"
    folder.mkdir()
    (folder / "progress.json").write_text(json.dumps({"phase": "training", "started": 10.0}))
    rows = "".join(f"{k},{50 * k},50,1,{0.5 * k}\n" for k in range(1, 5))
    (folder / "episodes.csv").write_text("episode,step,length,success,wall_s\n" + rows)
    cell = read_cell(folder, "td3_s0", 100_000, 5.0, max_episodes=10)
    assert (cell.steps, cell.episodes, cell.episode_steps, cell.rate) == (200, 4, 50.0, 100.0)
    assert cell.projected_steps() == 500  # 6 more episodes of 50 steps, not 100k steps
    assert cell.eta_s == pytest.approx(3.0) and "4/10 episodes" in cell_line(cell)
    queued = read_cell(tmp_path / "ddpg_s0", "ddpg_s0", 100_000, 0.0, max_episodes=10)
    assert queued.projected_steps(50.0) == 500  # episodes as long as the running cell's
    assert grid_eta([cell, queued], slots=2) == pytest.approx((300 + 500) / 200)
    no_cap = read_cell(folder, "td3_s0", 1000, 5.0)
    assert no_cap.projected_steps() == 1000 and no_cap.eta_s == pytest.approx(8.0)
