"""The agent side meets the simulator only on MAVLink: no imports, agreed missions."""

from __future__ import annotations

import ast
import json
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from agents.env.sar_env import SarEnv
from agents.sim.sim_process import SimProcess
from agents.sim.sim_world import WorldMismatch

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _imports(tree: ast.AST) -> list[str]:
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.append(node.module)
        elif isinstance(node, ast.Call) and getattr(
            node.func, "attr", getattr(node.func, "id", "")
        ) in (
            "import_module",
            "__import__",
        ):
            names += [a.value for a in node.args if isinstance(a, ast.Constant)]
    return names


def test_agents_import_nothing_of_the_simulator() -> None:
    found = {}
    for path in sorted((ROOT / "agents").rglob("*.py")):
        bad = [
            n
            for n in _imports(ast.parse(path.read_text()))
            if n.split(".")[0]
            in (
                "uav_sar_sim",
                "pybullet",
            )
        ]
        if bad:
            found[str(path.relative_to(ROOT))] = bad
    assert not found, found


def _episode(env: SarEnv, seed: int, steps: int = 60) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 2))
        out.append(np.append(obs, r))
        if term or trunc:
            break
    return np.concatenate(out)


AGENT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    import agents
    from agents.env.sar_env import SarEnv
    env = SarEnv(sys.argv[1], endpoint=sys.argv[2], ahp=False)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(4)
    rows = [obs.tolist()]
    for _ in range(40):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
        rows.append(obs.tolist() + [r])
        if term or trunc:
            break
    env.close()
    leaked = sorted(m for m in sys.modules if m.split(".")[0] in ("uav_sar_sim", "pybullet"))
    print(json.dumps({"leaked": leaked, "rows": rows, "running": list(env.running)}))
    """
)


def test_a_udp_episode_without_the_simulator_in_the_agent_process() -> None:
    port = _free_port()
    with SimProcess(port, mission="e2", seed=0, lockstep=True, airborne=True) as sim:
        proc = subprocess.run(
            [sys.executable, "-c", AGENT, "e3", sim.client_endpoint],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        assert sim.running()
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert got["leaked"] == []
    assert got["running"] == ["e3", "survey"]
    # the simulator was started on E2 and now flies E3: the same episode as E3 in memory
    local = SarEnv("e3", ahp=False)
    rows = [local.reset(seed=4)[0].tolist()]
    rng = np.random.default_rng(4)
    for _ in range(len(got["rows"]) - 1):
        obs, r, term, trunc, _ = local.step(rng.uniform(-1, 1, 2))
        rows.append(obs.tolist() + [r])
    local.close()
    assert got["rows"] == rows


def test_mission_and_profile_agree_with_a_simulator_started_on_another(tmp_path: Path) -> None:
    port = _free_port()
    with SimProcess(port, mission="e2", seed=0, lockstep=True, airborne=True):
        endpoint = f"udpin:127.0.0.1:{port}"
        remote = SarEnv("e3", endpoint=endpoint, ahp=False)
        assert remote.running == ("e3", "survey")
        e3_remote = _episode(remote, 9)
        remote.close()
        remote = SarEnv("e2", endpoint=endpoint, ahp=False, drone_profile="D1")
        assert remote.running == ("e2", "D1")
        e2_d1_remote = _episode(remote, 9)
        remote.close()
        ours = tmp_path / "elsewhere.toml"
        ours.write_text((ROOT / "missions" / "e3.toml").read_text().replace('"e3"', '"elsewhere"'))
        with pytest.raises(
            WorldMismatch, match="runs mission 'e2' and cannot switch to 'elsewhere'"
        ):
            SarEnv(ours, endpoint=endpoint, ahp=False)
        with pytest.raises(WorldMismatch, match="cannot switch to 'Z9'"):
            SarEnv("e2", endpoint=endpoint, ahp=False, drone_profile="Z9")
    local = SarEnv("e3", ahp=False)
    assert np.array_equal(_episode(local, 9), e3_remote)
    local.close()
    local = SarEnv("e2", ahp=False, drone_profile="D1")
    assert np.array_equal(_episode(local, 9), e2_d1_remote)
    local.close()


def test_evaluate_over_udp_flies_each_mission_it_names() -> None:
    from agents.learn.evaluate import evaluate
    from agents.learn.policy_io import load_policy

    agent, _ = load_policy(ROOT / "agents" / "policies" / "ahp_td3.pt")
    missions = ["e1", "e2", "e3"]
    port = _free_port()
    with SimProcess(port, mission="e2", seed=0, lockstep=True, airborne=True):
        remote = evaluate(agent, missions, 1, endpoint=f"udpin:127.0.0.1:{port}")
    local = evaluate(agent, missions, 1)
    assert json.dumps(remote, sort_keys=True) == json.dumps(local, sort_keys=True)


def test_a_simulator_without_world_control_is_refused_by_name() -> None:
    port = _free_port()
    with SimProcess(port, mission="e2", airborne=True, extra_args=("--no-world-control",)):
        with pytest.raises(WorldMismatch, match="does not say which mission.*'e3'"):
            SarEnv("e3", endpoint=f"udpin:127.0.0.1:{port}", ahp=False)
