"""Shared helpers: missions tweaked in memory, tools loaded as modules, short training configs."""

from __future__ import annotations

import dataclasses
import importlib.util
import re
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import pytest

from uav_sar_sim.mission import Mission, load_mission
from uav_sar_sim.survivor import HumanProfile, load_profiles

if TYPE_CHECKING:
    from agents.learn.train import TrainConfig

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
    from agents.learn.train import TrainConfig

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


def untrained_agent(mission: str = "e1", hidden: tuple[int, ...] = (8, 8)) -> Any:
    """A small untrained TD3 agent for ``mission``'s spaces (agent side imported when called)."""
    from agents.env.sar_env import SarEnv
    from agents.learn.algorithm_config import load_algorithm_config
    from agents.learn.td3 import TD3Agent

    env = SarEnv(mission, ahp=False)
    try:
        cfg = dataclasses.replace(load_algorithm_config("td3"), hidden_sizes=hidden)
        return TD3Agent.from_spaces(env.observation_space, env.action_space, cfg)
    finally:
        env.close()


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


# -- the slow marker, by rule ------------------------------------------------------------
#: A test is slow, and ``pytest -m "not slow"`` leaves it out, when it starts a process,
#: trains (ours, SB3's, on Pendulum), flies MAVSDK or Ray, flies a vehicle in real time
#: or encodes a video. The rule reads the test's
#: code, its fixtures' and that of the suite's own helpers they call (to a few levels), for
#: these names; ``_the_slow_rule_holds`` checks at run time that no unmarked test started a
#: process or a training run, so a helper the rule does not know is caught, not missed.
SLOW_RULE = re.compile(
    r"SimProcess|vehicle_process|start_simulator|simulator_command|subprocess|Popen"
    r"|multiprocessing|\btrain\(|train_config\(|reproduce\(|mavsdk|Mavsdk|\bray\b|Ray"
    r"|run_grid|lockstep=False|check_mavproxy|demo_main|run_demo|workers=[2-9]"
    r'|\.learn\(|\[\s*"train"|Pendulum|EpisodeRecorder|video_episodes'
)
_HELPER_DEPTH = 3


_SLOW_CODE: dict[int, bool] = {}


def _slow_code(obj: Any, depth: int = _HELPER_DEPTH) -> bool:
    """Whether ``obj``'s source, or that of a tests/ function it names, matches ``SLOW_RULE``."""
    import inspect

    key = id(obj)
    if key in _SLOW_CODE:
        return _SLOW_CODE[key]
    _SLOW_CODE[key] = False  # a helper that names itself, or one being read, is not slow yet
    try:
        source = inspect.getsource(obj)
        code = obj.__code__
    except (OSError, TypeError, AttributeError):
        return False
    slow = SLOW_RULE.search(source) is not None
    if not slow and depth > 0:
        names = set(code.co_names)
        for const in code.co_consts:
            names |= set(getattr(const, "co_names", ()))
        for name in names:
            target = obj.__globals__.get(name)
            target = getattr(target, "__wrapped__", target)  # through contextmanager and the like
            filename = getattr(getattr(target, "__code__", None), "co_filename", "")
            if callable(target) and filename.startswith(_TESTS) and _slow_code(target, depth - 1):
                slow = True
                break
    _SLOW_CODE[key] = slow
    return slow


_TESTS = str(ROOT / "tests")


def rule_says_slow(item: pytest.Item) -> bool:
    """Whether ``SLOW_RULE`` finds a process, training, MAVSDK, Ray or real time in the test."""
    if _slow_code(getattr(item, "function", None)):
        return True
    info = getattr(item, "_fixtureinfo", None)
    for defs in info.name2fixturedefs.values() if info else ():
        for fixturedef in defs:
            func = fixturedef.func
            if getattr(func, "__name__", "") != "_the_slow_rule_holds" and _slow_code(func):
                return True
    return False


#: Test files whose runs train several cells at once on every core (Ray or local worker
#: processes): under pytest-xdist they share one worker, so two of them never run side by
#: side and starve each other past the timeout. Every other file is a group of its own, so
#: a file's tests (and its module fixtures) stay on one worker.
ALL_CORES_GROUP = frozenset({"test_cluster", "test_reproduce", "test_learning"})


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if rule_says_slow(item):
            item.add_marker(pytest.mark.slow)
        module = item.path.stem
        group = "all_cores" if module in ALL_CORES_GROUP else module
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(autouse=True)
def _the_slow_rule_holds(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch):
    """Fail a test the rule left unmarked that starts a process or a training run."""
    if request.node.get_closest_marker("slow") is not None:
        yield
        return
    import multiprocessing.process
    import subprocess
    import sys

    started: list[str] = []
    popen_init = subprocess.Popen.__init__
    process_start = multiprocessing.process.BaseProcess.start

    def popen(self, *args: Any, **kwargs: Any) -> None:
        command = args[0] if args else kwargs.get("args")
        if not (isinstance(command, list | tuple) and command and command[0] == "git"):
            started.append(f"a process ({command!r})")  # a git query for a commit is not one
        popen_init(self, *args, **kwargs)

    def start(self) -> None:
        started.append("a multiprocessing worker")
        process_start(self)

    monkeypatch.setattr(subprocess.Popen, "__init__", popen)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", start)
    train = sys.modules.get("agents.learn.train")
    if train is not None:
        inner = train._train

        def training(*args: Any, **kwargs: Any) -> Any:
            started.append("a training run")
            return inner(*args, **kwargs)

        monkeypatch.setattr(train, "_train", training)
    yield
    if started:
        pytest.fail(
            f"{request.node.nodeid} started {started[0]} but tests/conftest.py's SLOW_RULE "
            "did not mark it slow: name the helper that does it in SLOW_RULE",
            pytrace=False,
        )
