"""Copy a trained run's policy into the package (``agents/policies/``) with its card.

The card (``NAME.json`` beside ``NAME.pt``) says how the policy was trained and how it
scored: the training command and settings from the run's ``config.json``, the
training card inside ``policy.pt``, and, given ``--cell``, the evaluation that
``tools/reproduce.py`` wrote for that run, with its torch thread count. Prints the card
as JSON.

    python tools/ship_policy.py runs/reproduce/ahp_td3_s0 \\
        --cell results/reproduce/cells/ahp_td3_s0.json --name ahp_td3

The card names the run folder (``run``) but not where it lay on the training machine.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from agents.learn.policy_io import load_policy
from sar_common.cli_help import HelpFormatter

REPO = Path(__file__).resolve().parent.parent
POLICIES = REPO / "agents" / "policies"
SUMMARY_KEYS = ("success_rate", "collision_rate", "human_failure_rate", "mean_reward")


def train_command(train: dict[str, Any]) -> str:
    """The ``uav-sar-agent train`` command of a run's settings, with its stopping rule
    (episode budget, plateau) when it had one."""
    words = [
        f"uav-sar-agent train --algo {train['algo']} --mission {train['mission']}",
        f"--seed {train['seed']} --steps {train['steps']} --threads {train['threads']}",
    ]
    if train.get("max_episodes"):
        words.append(f"--max-episodes {train['max_episodes']}")
    if train.get("plateau_window_steps"):
        words.append(
            f"--plateau-window {train['plateau_window_steps']} "
            f"--plateau-min-gain {train['plateau_min_gain']:g} "
            f"--plateau-min-steps {train['plateau_min_steps']}"
        )
    return " ".join(words)


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip()


def build_card(run: Path, cell: Path | None) -> dict[str, Any]:
    """Everything known about how the run's policy came to be and how it did."""
    from agents.learn.policy_io import load_policy

    _, train_card = load_policy(run / "policy.pt")
    config = json.loads((run / "config.json").read_text())
    # The run folder is a path on the machine that trained; the card keeps its name only.
    train = {k: v for k, v in config["train"].items() if k != "out"}
    card: dict[str, Any] = {
        "policy": (
            f"{config['algorithm']['name']} actor "
            f"({'-'.join(str(h) for h in config['algorithm']['hidden_sizes'])} "
            f"{config['algorithm']['activation']}, {config['algorithm']['output_activation']}), "
            "uav-sar-sim policy format 1"
        ),
        "command": train_command(train),
        "training": train_card,
        "run": run.resolve().name,
        "train_config": train,
        "algorithm": config["algorithm"],
        "shipped_from_commit": _commit(),
    }
    if cell is not None:
        data = json.loads(cell.read_text())
        card["evaluation"] = {
            "episodes_per_world": data["episodes"],
            "seed_base": data["seed_base"],
            "threads": data.get("threads"),
            "commit": data["git"],
            "results": {
                m: {k: data["results"][m][k] for k in SUMMARY_KEYS} for m in data["results"]
            },
        }
    return card


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("run", type=Path, help="a training run folder (config.json, policy.pt)")
    ap.add_argument("--cell", type=Path, default=None, help="its reproduce cell JSON")
    ap.add_argument("--name", default="ahp_td3", help="file name in agents/policies/")
    args = ap.parse_args(argv)
    for need in (args.run / "policy.pt", args.run / "config.json", args.cell):
        if need is not None and not need.exists():
            print(f"ship_policy: {need} does not exist", file=sys.stderr)
            return 2
    try:
        load_policy(args.run / "policy.pt")  # only tensors and plain data: loads weights-only
    except ValueError as exc:
        print(f"ship_policy: {exc}", file=sys.stderr)
        return 2
    card = build_card(args.run, args.cell)
    POLICIES.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(args.run / "policy.pt", POLICIES / f"{args.name}.pt")
    (POLICIES / f"{args.name}.json").write_text(json.dumps(card, indent=2) + "\n")
    print(json.dumps(card, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
