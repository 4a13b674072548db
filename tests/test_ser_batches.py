"""tools/ser_batches.py on a short real run: SER batches match the context, larger errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from conftest import ROOT, load_tool, train_config

from agents.learn.train import train

SCRIPT = ROOT / "tools" / "ser_batches.py"
sb = load_tool("ser_batches")


def test_ser_batches_on_a_short_run(tmp_path: Path) -> None:
    cfg = train_config(tmp_path, 1500, seed=5, checkpoint_every=500)
    train(cfg)
    agent, buffer, ck = sb.load_run(tmp_path / "checkpoint.pt")
    assert len(buffer) == ck["counters"]["step"] >= 1500
    m = sb.measure(agent, buffer, updates=30)
    assert 0.0 < m["similar_chosen_fraction"] < 1.0
    # E_s always shares the context's label, so the chosen batch matches more than uniform
    assert m["label_match_chosen"] > m["label_match_uniform"]
    # each row is the larger of two |TD| errors, so on average above a uniform batch's
    assert m["td_error_ratio"] > 1.0
    assert abs(sum(m["label_share"]) - 1.0) < 1e-2

    proc = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path / "missing.pt")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "no checkpoint at" in proc.stderr
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path / "checkpoint.pt"), "--updates", "3"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["algo"] == "ahp_td3"
