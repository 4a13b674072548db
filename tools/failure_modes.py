"""How a policy fails on E1, E2, E3: per-episode traces, a summary per world, E2 against E1.

For each episode on the fixed evaluation seeds: the outcome, the steps in each AHP
category, the closest approach to the survivor, the distance when the step limit came,
the mean speed, action sign flips per 100 steps and the survivor's drift; per world the
shares and medians; and E2 against E1 paired by episode seed (exact McNemar test).

    python tools/failure_modes.py agents/policies/ahp_td3.pt --episodes 200 --out out/failure_modes
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from agents.learn.torch_files import FileError
from reproduction.failures import trace_worlds
from reproduction.store import portable_path
from sar_common.config import ConfigError
from sar_common.provenance import machine_info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("policy", help="a policy file (policy.pt)")
    ap.add_argument("--missions", default="e1,e2,e3", help="comma-separated worlds")
    ap.add_argument("--episodes", type=int, default=200, help="episodes per world")
    ap.add_argument("--out", type=Path, default=Path("out/failure_modes"), help="output folder")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    missions = [m for m in args.missions.split(",") if m]
    try:
        result = trace_worlds(args.policy, missions, args.episodes)
    except (FileError, ConfigError, ValueError) as exc:
        print(f"failure_modes.py: {exc}", file=sys.stderr)
        return 2
    given = list(sys.argv[1:] if argv is None else argv)
    given[given.index(args.policy)] = portable_path(args.policy)
    if "--out" in given:
        given[given.index("--out") + 1] = portable_path(args.out)
    result["command"] = "python tools/failure_modes.py " + " ".join(given)
    result["machine"] = machine_info()
    args.out.mkdir(parents=True, exist_ok=True)
    name = Path(args.policy).parent.name or Path(args.policy).stem
    path = args.out / f"{name}_{Path(args.policy).stem}.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    brief = {m: w["summary"] for m, w in result["worlds"].items()}
    print(json.dumps({"written": str(path), "summary": brief, "e2_vs_e1": result.get("e2_vs_e1")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
