"""Shared helpers: missions tweaked in memory, tools loaded as modules, short training configs."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import pytest

from uav_sar_sim.mission import Mission, load_mission
from uav_sar_sim.survivor import HumanProfile, load_profiles

if TYPE_CHECKING:
    from agents.train import TrainConfig

ROOT = Path(__file__).resolve().parents[1]


def open_field(name: str = "e1", **world: object) -> Mission:
    """A mission without cylinders (or with the given world fields changed)."""
    m = load_mission(name)
    world = {"cylinders": 0, **world}
    return dataclasses.replace(m, world=dataclasses.replace(m.world, **world))


def load_tool(name: str) -> ModuleType:
    """Import ``tools/NAME.py`` (tools are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def train_config(out: Path, steps: int, **kw: Any) -> TrainConfig:
    """A short, quiet, single-thread training run into ``out``; ``kw`` overrides fields.

    Imports the agent side only when called, so simulator-only test runs never load torch.
    """
    from agents.train import TrainConfig

    base: dict[str, Any] = dict(
        algo="ahp_td3",
        mission="train",
        seed=3,
        steps=steps,
        out=str(out),
        checkpoint_every=200,
        eval_every=10**9,
        eval_episodes=2,
        threads=1,
        progress=False,
    )
    base.update(kw)
    return TrainConfig(**base)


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


@pytest.fixture(scope="module")
def profiles() -> dict[str, HumanProfile]:
    """The survivor profiles of missions/humans.toml."""
    return load_profiles()
