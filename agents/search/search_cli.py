"""``uav-sar-agent search``: the whole search-and-rescue mission, survey to approach."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from agents.link.mavlink_errors import MavlinkError
from sar_common.cli_help import HelpFormatter


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The ``search`` subcommand of ``uav-sar-agent``."""
    s = sub.add_parser(
        "search",
        help="find the survivor with the camera, then fly the approach policy to it",
        description="Survey a search mission's area (s1, s2, s3) with the vehicle's camera, "
        "detect and geolocate the survivor, then hand over to the trained approach policy. "
        "Without --endpoint the simulator runs in this process (frames through memory); "
        "with one, a simulator process in lockstep (uav-sar-sim --mission s2 --lockstep), "
        "the frames on the UDP port its VIDEO_STREAM_INFORMATION names.",
        formatter_class=HelpFormatter,
    )
    s.add_argument("policy", help="the approach policy (agents/policies/ahp_td3.pt)")
    s.add_argument("--mission", default="s2", help="a search mission: s1, s2, s3 or a TOML path")
    s.add_argument("--endpoint", default=None, help="udpin:127.0.0.1:14540 (default: in-process)")
    s.add_argument("--episodes", type=int, default=1, help="missions to fly")
    s.add_argument(
        "--seed-base", type=int, default=1_000_000, help="world seed of the first mission (+1 each)"
    )
    s.add_argument("--json", default=None, help="write each mission and the summary here")
    s.set_defaults(func=run_from_args)


def run_from_args(args: argparse.Namespace) -> int:
    """Fly ``--episodes`` missions, one line each, then the summary; 1 on a MAVLink error."""
    from .report import summarise
    from .runner import SearchRunner

    say = lambda line: print(line, flush=True)  # noqa: E731
    try:
        runner = SearchRunner(args.mission, args.policy, args.endpoint, say=say)
    except MavlinkError as exc:
        print(f"uav-sar-agent search: {exc}", file=sys.stderr)
        return 1
    results = []
    try:
        if runner.world is None:
            say("search: no world control on the vehicle: one mission from the ground")
            r = runner.fly_vehicle()
            results.append(r)
            say(f"search: {r.outcome}; found {r.found}; mission {r.mission_time_s:.1f} s")
        for k in range(args.episodes if runner.world is not None else 0):
            seed = args.seed_base + k
            r = runner.episode(seed)
            results.append(r)
            found = (
                f"found after {r.detection_time_s:.1f} s ({r.fixes} fixes, sigma {r.sigma_m:.2f} m)"
                if r.found
                else "not found"
            )
            say(f"search: seed {seed}: {r.outcome}; {found}; mission {r.mission_time_s:.1f} s")
    except MavlinkError as exc:
        print(f"uav-sar-agent search: {exc}", file=sys.stderr)
        return 1
    finally:
        runner.close()
    summary = summarise(results)
    say(json.dumps(summary))
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        doc = {"mission": args.mission, "policy": str(args.policy), "summary": summary}
        doc["episodes"] = [r.as_dict() for r in results]
        out.write_text(json.dumps(doc, indent=1))
    return 0
