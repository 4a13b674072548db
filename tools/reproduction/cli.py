"""The command line of ``tools/reproduce.py``: ``run``, ``collect``, ``report``, ``profiles``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from agents.cli import ALGORITHMS
from agents.interrupt import Interrupted, signals_raise
from agents.learn.eval_seeds import EVAL_CHUNK
from sar_common.cli_help import HelpFormatter

from .collect import cmd_collect
from .runner import cmd_profiles, cmd_report, cmd_run
from .store import DEFAULT_OUT, DEFAULT_RUNS, MISSIONS, PROFILES

DESCRIPTION = (
    "Reproduce the paper's Table III, Fig. 7 and Fig. 8 and the drone-design study in this "
    "simulator. Everything is written to --out (default out/reproduce, not committed); "
    "writing into results/ takes --write-results, and --force to drop anything it holds."
)


def _names(choices: Sequence[str]) -> Any:
    def parse(text: str) -> tuple[str, ...]:
        items = tuple(x.strip() for x in text.split(",") if x.strip())
        bad = [x for x in items if x not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(f"choose from {', '.join(choices)}; got {text!r}")
        return items

    return parse


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"seeds are integers separated by commas: {text!r}"
        ) from exc
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"seeds are non-negative integers: {text!r}")
    return seeds


def _cell(text: str) -> tuple[str, int]:
    algo, _, seed = text.partition(":")
    if algo not in ALGORITHMS or not seed.isdigit():
        raise argparse.ArgumentTypeError(
            f"expected ALGO:SEED with ALGO in {ALGORITHMS}, got {text!r}"
        )
    return algo, int(seed)


def _world_seed(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        seed = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"a world seed is an integer or auto: {text!r}") from exc
    if seed < 0:
        raise argparse.ArgumentTypeError(f"a world seed is non-negative: {text!r}")
    return seed


def _positive(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="reproduce.py", description=DESCRIPTION, formatter_class=HelpFormatter
    )
    sub = ap.add_subparsers(dest="command", required=True)

    def common(p: argparse.ArgumentParser, writes: str) -> None:
        p.add_argument(
            "--runs",
            "--runs-dir",
            dest="runs",
            default=None,
            help=f"training run folders; for a cluster a path every node reaches "
            f"(default: {DEFAULT_RUNS})",
        )
        p.add_argument(
            "--out", default=None, help=f"where to write {writes} (default: {DEFAULT_OUT})"
        )
        p.add_argument(
            "--write-results",
            action="store_true",
            help="allow --out inside results/ (the shipped results)",
        )
        p.add_argument(
            "--force",
            action="store_true",
            help="with --write-results: write even if it drops cells, sections or profiles "
            "the folder holds",
        )
        p.add_argument(
            "--threads", type=_positive, default=1, help="torch threads (per cell: its CPUs)"
        )

    r = sub.add_parser(
        "run",
        help="train and evaluate the (algorithm, seed) cells",
        description="Train and evaluate each cell (about an hour each here), as many at once "
        "as the CPUs allow: as Ray tasks when ray is installed (a local instance, or a "
        "cluster with --address), else in local worker processes. A cell already written "
        "is skipped, an interrupted one resumes from its checkpoint, and one whose worker "
        "died is started again (--retries). See docs/CLUSTER.md.",
        formatter_class=HelpFormatter,
    )
    common(r, "OUT/cells/ALGO_sSEED.json")
    r.add_argument(
        "--algos", type=_names(ALGORITHMS), default=ALGORITHMS, help="comma-separated algorithms"
    )
    r.add_argument("--seeds", type=_seeds, default=(0, 1, 2), help="comma-separated seeds")
    r.add_argument(
        "--only",
        type=_cell,
        action="append",
        help="ALGO:SEED, repeatable; replaces --algos/--seeds",
    )
    r.add_argument("--steps", type=_positive, default=300_000, help="training steps per cell")
    r.add_argument(
        "--until-plateau",
        action="store_true",
        help="train each cell until its training success gains under 2 points over 100k "
        "steps (checked from 300k steps on), or 5000 episodes (the paper's budget), with "
        "--steps as the cap",
    )
    r.add_argument("--episodes", type=_positive, default=200, help="evaluation episodes per world")
    r.add_argument(
        "--checkpoint-every", type=_positive, default=10_000, help="training steps per checkpoint"
    )
    r.add_argument(
        "--eval-every", type=_positive, default=25_000, help="steps between E2 evaluations"
    )
    r.add_argument(
        "--eval-episodes", type=_positive, default=20, help="episodes per periodic evaluation"
    )
    r.add_argument(
        "--eval-workers",
        type=_positive,
        default=1,
        help=f"processes evaluating a cell at once, in pieces of {EVAL_CHUNK} seeds of a "
        "world (cores beyond the cells'; the same episodes for every N)",
    )
    r.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    r.add_argument(
        "--backend",
        choices=("auto", "ray", "local"),
        default="auto",
        help="where cells run: Ray tasks, local worker processes, or Ray when installed",
    )
    r.add_argument(
        "--address",
        default=None,
        help="join a Ray cluster: auto, HOST:PORT or ray://HOST:10001 (default: start a "
        "local Ray instance)",
    )
    r.add_argument(
        "--cpus",
        type=_positive,
        default=None,
        help="CPUs of the local Ray instance or process pool (default: the machine's); "
        "cells at a time = CPUS / --threads",
    )
    r.add_argument(
        "--retries",
        type=int,
        default=3,
        help="times a cell is started again after its worker or node died",
    )
    r.add_argument(
        "--progress-every",
        type=float,
        default=30.0,
        help="seconds between progress lines when stderr is not a terminal",
    )
    r.set_defaults(func=cmd_run)

    c = sub.add_parser(
        "collect",
        help="copy finished cells and the logs of training ones into the shipped results",
        description="Copy each finished cell (OUT/cells/ALGO_sSEED.json, and from its run "
        "folder episodes.csv, eval.csv and policy.pt) into --cells, trace its policy's "
        "failure modes beside it (tools/failure_modes.py, once per policy), copy the logs "
        "of the cells still training into --in-training, and rewrite the tables of both "
        "folders' README.md between their markers. Files that differ from what --cells "
        "holds are kept unless --force.",
        formatter_class=HelpFormatter,
    )
    c.add_argument(
        "--runs",
        "--runs-dir",
        dest="runs",
        default=str(DEFAULT_RUNS),
        help="the run folders (run's --runs)",
    )
    c.add_argument(
        "--records",
        default=str(DEFAULT_OUT / "cells"),
        help="the cell records run wrote (run's OUT/cells)",
    )
    c.add_argument("--cells", default="results/reproduce/cells", help="where the finished cells go")
    c.add_argument(
        "--in-training",
        default=None,
        help="where the training cells' logs go (default: in_training/ beside --cells)",
    )
    c.add_argument(
        "--failure-episodes", type=_positive, default=200, help="failure-mode episodes per world"
    )
    c.add_argument("--threads", type=_positive, default=1, help="torch threads for the traces")
    c.add_argument("--write-results", action="store_true", help="allow --cells inside results/")
    c.add_argument("--force", action="store_true", help="replace files that differ")
    c.set_defaults(func=cmd_collect)

    p = sub.add_parser(
        "report",
        help="table3.md/.json, fig7_curves.png, fig8_paths_e2.png",
        formatter_class=HelpFormatter,
    )
    common(p, "table3.md/.json and the figures")
    p.add_argument(
        "--cells",
        default=None,
        help="folder of the cell JSON files to aggregate (default: results/reproduce/cells)",
    )
    p.add_argument("--algos", type=_names(ALGORITHMS), default=ALGORITHMS, help="expected cells")
    p.add_argument("--seeds", type=_seeds, default=(0, 1, 2), help="expected cells")
    p.add_argument("--steps", type=int, default=None, help="only cells of this many steps")
    p.add_argument("--episodes", type=int, default=None, help="only cells of this many episodes")
    p.add_argument("--window", type=_positive, default=50, help="Fig. 7 moving-average episodes")
    p.add_argument(
        "--fig8-seed",
        type=_world_seed,
        default="auto",
        help="E2 world seed, or auto: the first evaluation world where the survivor fled from "
        "AHP-TD3 and it still arrived",
    )
    p.add_argument("--fig8-policy-seed", type=int, default=0, help="training seed of the policies")
    p.set_defaults(func=cmd_report)

    d = sub.add_parser(
        "profiles",
        help="one policy under each drone-design profile",
        formatter_class=HelpFormatter,
    )
    common(d, "drone_profiles.md/.json")
    d.add_argument(
        "--policy",
        default="best",
        help="a policy file, or best: the AHP-TD3 cell of --cells with the highest success "
        "over E1-E3 (its policy from RUNS, else from beside its record)",
    )
    d.add_argument(
        "--cells",
        default=None,
        help="cell records for --policy best (default: results/reproduce/cells)",
    )
    d.add_argument(
        "--missions",
        type=_names(MISSIONS + ("train",)),
        default=("e2",),
        help="comma-separated missions",
    )
    d.add_argument(
        "--profiles",
        type=lambda s: tuple(x for x in s.split(",") if x),
        default=PROFILES,
        help="comma-separated survivor profiles",
    )
    d.add_argument("--episodes", type=_positive, default=200, help="episodes per mission")
    d.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    d.set_defaults(func=cmd_profiles)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with signals_raise():
            return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"reproduce.py: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        saved = getattr(exc, "checkpoint", None)
        where = f"; saved {saved}" if saved else ""
        print(
            f"reproduce.py: stopped by {exc.name}{where}; run the same command to resume",
            file=sys.stderr,
        )
        return exc.exit_code
