"""tools/ship_policy.py: the card says how the policy was trained and evaluated, threads too."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from conftest import load_tool

from agents.demo import DEFAULT_POLICY

sp = load_tool("ship_policy")


def test_card_records_the_evaluation_thread_count(tmp_path: Path) -> None:
    shipped = json.loads(Path(DEFAULT_POLICY).with_suffix(".json").read_text())
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(DEFAULT_POLICY, run / "policy.pt")
    train = {**shipped["train_config"], "out": str(run)}
    config = {"train": train, "algorithm": shipped["algorithm"]}
    (run / "config.json").write_text(json.dumps(config))
    rates = dict.fromkeys(sp.SUMMARY_KEYS, 0.5)
    cell = {"episodes": 2, "seed_base": 1_000_000, "git": {}, "threads": 1, "results": {}}
    cell["results"] = {"e2": rates}
    (tmp_path / "cell.json").write_text(json.dumps(cell))
    card = sp.build_card(run, tmp_path / "cell.json")
    assert card["evaluation"]["threads"] == 1
    assert card["evaluation"]["results"]["e2"] == rates
    assert card["train_config"]["threads"] == shipped["train_config"]["threads"]
    assert card["run"] == "run" and str(tmp_path) not in json.dumps(card)


def test_the_command_carries_the_stopping_rule() -> None:
    train = {"algo": "td3", "mission": "train", "seed": 1, "steps": 1_500_000, "threads": 1}
    plain = sp.train_command(train)
    assert plain.endswith("--steps 1500000 --threads 1") and "plateau" not in plain
    ruled = sp.train_command(
        {
            **train,
            "max_episodes": 5000,
            "plateau_window_steps": 100_000,
            "plateau_min_gain": 0.02,
            "plateau_min_steps": 300_000,
        }
    )
    assert ruled == (
        f"{plain} --max-episodes 5000 --plateau-window 100000 --plateau-min-gain 0.02 "
        "--plateau-min-steps 300000"
    )
