"""``uav-sar-agent``: train, evaluate, fly a policy on a vehicle, print the AHP weight table."""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
from pathlib import Path

from agents.env import ahp_report
from agents.fly import fly_cli
from agents.interrupt import Interrupted, signals_raise
from agents.learn.eval_seeds import EVAL_CHUNK
from agents.search import search_cli
from sar_common.cli_help import HelpFormatter

ALGORITHMS = ("ddpg", "td3", "ahp_td3", "td3_ahp", "td3_ser")
HELP = HelpFormatter


def _train(args: argparse.Namespace) -> int:
    from agents.learn.train import TrainConfig, TrainingInterrupted, train

    out = args.out or f"runs/{args.algo}_{args.mission}_s{args.seed}"
    cfg = TrainConfig(
        algo=args.algo,
        mission=args.mission,
        seed=args.seed,
        steps=args.steps,
        out=out,
        checkpoint_every=args.checkpoint_every,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        eval_mission=args.eval_mission,
        threads=args.threads,
        l4_variant=args.l4,
        progress=not args.no_progress,
        max_episodes=args.max_episodes,
        plateau_window_steps=args.plateau_window,
        plateau_min_gain=args.plateau_min_gain,
        plateau_min_steps=args.plateau_min_steps,
    )
    try:
        card = train(cfg, force=args.force)
    except TrainingInterrupted as exc:
        again = [a for a in args.argv if a != "--force"]
        print(
            f"uav-sar-agent: {exc.name} at step {exc.step} of {exc.steps}; saved "
            f"{exc.checkpoint}; to resume, run the same command: "
            f"uav-sar-agent {shlex.join(again)}",
            file=sys.stderr,
        )
        return exc.exit_code
    print(json.dumps(card, indent=2))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from agents.link.mavlink_transport import check_endpoint

    if args.endpoint is not None:
        check_endpoint(args.endpoint)  # before torch loads, so a bad endpoint is said at once
    from agents.learn.evaluate import evaluate, format_fault_table, format_table, write_results
    from agents.learn.policy_io import card_periods, load_policy

    agent, card = load_policy(args.policy)
    periods = card_periods(card)
    missions = [m.strip() for m in args.missions.split(",") if m.strip()]

    def run(faults: str | None) -> dict:
        return evaluate(
            agent,
            missions,
            args.episodes,
            args.seed_base,
            args.drone_profile,
            args.endpoint,
            progress=not args.no_progress,
            threads=args.threads,
            per_episode=args.per_episode,
            faults=faults,
            workers=args.workers,
            periods_per_step=periods,
        )

    if args.faults is None:
        results = run(None)
        print(format_table(results))
    else:
        schedules = ["none"] + [k.strip() for k in args.faults.split(",") if k.strip()]
        results = {s: run(s.replace("+", ",")) for s in dict.fromkeys(schedules)}
        print(format_fault_table(results))
    meta = {
        "policy": str(args.policy),
        "card": card,
        "episodes": args.episodes,
        "seed_base": args.seed_base,
        "drone_profile": args.drone_profile,
        "threads": args.threads,
        "faults": args.faults,
    }
    if args.json:
        write_results(results, Path(args.json), meta)
        print(f"wrote {args.json}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``uav-sar-agent`` and its ``train`` and ``evaluate`` subcommands."""
    ap = argparse.ArgumentParser(prog="uav-sar-agent", description=__doc__, formatter_class=HELP)
    ap.add_argument(
        "--log-level",
        default="WARNING",
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="log messages of this level and above to stderr",
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    t = sub.add_parser(
        "train",
        help="train a policy (resumes from OUT/checkpoint.pt)",
        description="Train a policy into a run folder; re-running the same command resumes "
        "it exactly. SIGINT or SIGTERM saves a checkpoint at once and exits with 130 or 143.",
        formatter_class=HELP,
    )
    t.add_argument("--algo", choices=ALGORITHMS, default="ahp_td3", help="algorithm")
    t.add_argument("--mission", default="train", help="training mission (name or TOML path)")
    t.add_argument("--seed", type=int, default=0, help="seed of networks, noise and worlds")
    t.add_argument(
        "--steps",
        type=int,
        default=300_000,
        help="agent steps in total (0.5 s each in the paper's worlds; 100k take about 40 min here)",
    )
    t.add_argument(
        "--max-episodes", type=int, default=0, help="stop after this many episodes (0: no limit)"
    )
    t.add_argument(
        "--plateau-window",
        type=int,
        default=0,
        help="stop once the training success of the last this many steps gained less than "
        "--plateau-min-gain on the window before (checked once a window; 0: off)",
    )
    t.add_argument(
        "--plateau-min-gain", type=float, default=0.02, help="the plateau's gain, a fraction"
    )
    t.add_argument(
        "--plateau-min-steps", type=int, default=0, help="no plateau stop before this many steps"
    )
    t.add_argument("--out", default=None, help="run folder (default: runs/ALGO_MISSION_sSEED)")
    t.add_argument(
        "--checkpoint-every",
        type=int,
        default=10_000,
        help="write OUT/checkpoint.pt at the first episode end after every this many steps "
        "(and at the end, and on SIGINT/SIGTERM)",
    )
    t.add_argument(
        "--eval-every", type=int, default=25_000, help="steps between evaluations on --eval-mission"
    )
    t.add_argument("--eval-episodes", type=int, default=20, help="episodes per periodic evaluation")
    t.add_argument("--eval-mission", default="e2", help="mission of the periodic evaluation")
    t.add_argument("--threads", type=int, default=2, help="torch threads (at least 1)")
    t.add_argument(
        "--l4",
        choices=("table1", "consistent"),
        default="table1",
        help="AHP l4 matrix: the paper's Table I or the consistent variant",
    )
    t.add_argument(
        "--force",
        action="store_true",
        help="start afresh in OUT even if it holds another run (its checkpoint, logs and "
        "policy are deleted)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    t.set_defaults(func=_train)

    e = sub.add_parser(
        "evaluate",
        help="evaluate a policy on E1, E2, E3",
        description="Fly a policy deterministically on fixed world seeds under the common "
        "equal-weight reward and print a table of metrics per mission.",
        formatter_class=HELP,
    )
    e.add_argument("policy", help="policy.pt or checkpoint.pt")
    e.add_argument("--missions", default="e1,e2,e3", help="comma-separated missions")
    e.add_argument("--episodes", type=int, default=200, help="episodes per mission")
    e.add_argument(
        "--seed-base",
        type=int,
        default=1_000_000,
        help="world seed of the first episode (then +1 per episode)",
    )
    e.add_argument(
        "--drone-profile",
        default=None,
        help="survivor profile: A, B, C, D1, D2 (default: the mission's)",
    )
    e.add_argument(
        "--endpoint",
        default=None,
        help="fly a simulator process in lockstep over UDP, e.g. udpin:127.0.0.1:14540 "
        "(default: an in-process simulator)",
    )
    e.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (the policy's per-step inference runs on one, so the numbers "
        "are the same for every N and machine)",
    )
    e.add_argument(
        "--faults",
        default=None,
        metavar="KIND[,KIND]",
        help="evaluate under each of these injected failures in turn, beside none: motor_off, "
        "motor_partial, gps_off, gps_stuck, gps_drift, battery_drop, lidar_off, lidar_stuck, "
        "link_loss; KIND:INSTANCE@SECONDS fixes the motor and the time (default: drawn from "
        "the episode seed in 1..8 s), A+B injects both in one episode (docs/FAULTS.md)",
    )
    e.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes flying the evaluation at once, each taking the next piece of "
        f"{EVAL_CHUNK} seeds of a world when it is free (the same episodes for every N)",
    )
    e.add_argument("--json", default=None, help="write all numbers to this JSON file")
    e.add_argument(
        "--per-episode",
        action="store_true",
        help="keep each episode's seed, steps, return and outcome in --json "
        "(tools/episode_changes.py compares two such files)",
    )
    e.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    e.set_defaults(func=_evaluate)

    fly_cli.add_parser(sub)
    search_cli.add_parser(sub)

    sub.add_parser(
        "ahp",
        help="print the AHP weight table with each matrix's CR (--help for its options)",
        add_help=False,
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand; 2 with a one-line reason for bad input, 128 + N on signal N."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["ahp"]:
        return ahp_report.main(argv[1:])
    ap = build_parser()
    args = ap.parse_args(argv)
    args.argv = argv
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s %(message)s")
    for name in ("steps", "episodes", "checkpoint_every", "eval_every", "eval_episodes", "threads"):
        if getattr(args, name, 1) is not None and getattr(args, name, 1) < 1:
            print(f"uav-sar-agent: --{name.replace('_', '-')} must be at least 1", file=sys.stderr)
            return 2
    for name in ("max_episodes", "plateau_window", "plateau_min_steps"):
        if getattr(args, name, 0) < 0:
            print(f"uav-sar-agent: --{name.replace('_', '-')} must be at least 0", file=sys.stderr)
            return 2
    try:
        with signals_raise():
            return args.func(args)
    except (ValueError, OSError) as exc:
        print(f"uav-sar-agent: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"uav-sar-agent: stopped by {exc.name}", file=sys.stderr)
        return exc.exit_code


if __name__ == "__main__":
    raise SystemExit(main())
