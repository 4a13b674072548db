"""Shared fixtures: missions tweaked in memory, a free port, the repository root."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from uav_sar_sim.mission import Mission, load_mission

ROOT = Path(__file__).resolve().parents[1]


def open_field(name: str = "e1", **world: object) -> Mission:
    """A mission without cylinders (or with the given world fields changed)."""
    m = load_mission(name)
    world = {"cylinders": 0, **world}
    return dataclasses.replace(m, world=dataclasses.replace(m.world, **world))


@pytest.fixture
def root() -> Path:
    return ROOT


def stop_process(proc, timeout_s: float = 10.0) -> None:
    """SIGTERM a child process, SIGKILL it if it does not exit in time."""
    import signal
    import subprocess

    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
