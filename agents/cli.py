"""``uav-sar-agent``: train, evaluate, fly a policy on a vehicle, print the AHP weight table."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from . import ahp as ahp_module
from . import fly as fly_module

ALGORITHMS = ("ddpg", "td3", "ahp_td3", "td3_ahp", "td3_ser")


def _train(args: argparse.Namespace) -> int:
    from .train import TrainConfig, train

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
    )
    card = train(cfg)
    print(json.dumps(card, indent=2))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from .evaluate import evaluate, format_table, write_results
    from .policy_io import load_policy

    agent, card = load_policy(args.policy)
    missions = [m.strip() for m in args.missions.split(",") if m.strip()]
    results = evaluate(
        agent, missions, args.episodes, args.seed_base, args.drone_profile, args.endpoint
    )
    print(format_table(results))
    meta = {
        "policy": str(args.policy),
        "card": card,
        "episodes": args.episodes,
        "seed_base": args.seed_base,
        "drone_profile": args.drone_profile,
    }
    if args.json:
        write_results(results, Path(args.json), meta)
        print(f"wrote {args.json}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="uav-sar-agent", description=__doc__)
    ap.add_argument("--log-level", default="WARNING")
    sub = ap.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a policy (resumes from OUT/checkpoint.pt)")
    t.add_argument("--algo", choices=ALGORITHMS, default="ahp_td3")
    t.add_argument("--mission", default="train")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", type=int, default=300_000, help="environment steps in total")
    t.add_argument("--out", default=None, help="run folder (default runs/ALGO_MISSION_sSEED)")
    t.add_argument("--checkpoint-every", type=int, default=10_000)
    t.add_argument("--eval-every", type=int, default=25_000)
    t.add_argument("--eval-episodes", type=int, default=20)
    t.add_argument("--eval-mission", default="e2")
    t.add_argument("--threads", type=int, default=2)
    t.add_argument(
        "--l4",
        choices=("table1", "consistent"),
        default="table1",
        help="AHP l4 matrix: the paper's Table I or the consistent variant",
    )
    t.add_argument("--no-progress", action="store_true")
    t.set_defaults(func=_train)

    e = sub.add_parser("evaluate", help="evaluate a policy on E1, E2, E3")
    e.add_argument("policy", help="policy.pt or checkpoint.pt")
    e.add_argument("--missions", default="e1,e2,e3")
    e.add_argument("--episodes", type=int, default=200)
    e.add_argument("--seed-base", type=int, default=1_000_000)
    e.add_argument("--drone-profile", default=None, help="survivor profile: A, B, C, D1, D2")
    e.add_argument("--endpoint", default=None, help="fly a simulator process (lockstep UDP)")
    e.add_argument("--json", default=None, help="write all numbers to this JSON file")
    e.set_defaults(func=_evaluate)

    fly_module.add_parser(sub)

    sub.add_parser(
        "ahp",
        help="print the AHP weight table with each matrix's CR (--help for its options)",
        add_help=False,
    )
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["ahp"]:
        return ahp_module.main(argv[1:])
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s %(message)s")
    for name in ("steps", "episodes", "checkpoint_every", "eval_every", "eval_episodes"):
        if getattr(args, name, 1) is not None and getattr(args, name, 1) < 1:
            ap.error(f"--{name.replace('_', '-')} must be at least 1")
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"uav-sar-agent: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
