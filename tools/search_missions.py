"""Whole search missions against the approach alone, paired by world seed, as JSON.

    python tools/search_missions.py --episodes 100 --out results/search/missions.json

For each search mission (s1, s2, s3) it flies ``--episodes`` missions in one process
(survey, detection, hand-over, approach; the survivor hidden) and the same policy on the
matching test world (e1, e2, e3) told the survivor's position, on the same world seeds:
the two share cylinders, start, survivor and battery, so each seed is a pair. It reports
the share found, time to detection, mission time, success with Wilson's 95 % interval
for both, the paired table (both, only the approach, only the mission, neither) and
McNemar's exact p-value on the discordant pairs. Each mission's estimate is compared with
the survivor's true position, read from the in-process simulator after the mission (the
agent never sees it). ``--resume`` keeps the episodes a previous run wrote to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

from agents.learn.evaluate import evaluate, torch_threads
from agents.learn.failure_analysis import mcnemar_exact
from agents.learn.policy_io import load_policy
from agents.search.flight import SearchResult
from agents.search.report import summarise, wilson
from agents.search.runner import SearchRunner
from sar_common.provenance import machine_info


def run_search(mission: str, policy: str, seeds: list[int], done: dict, save) -> list[dict]:
    runner = SearchRunner(mission, policy, say=lambda s: None)
    sim = runner.port.vehicle.sim

    def truth():
        x, y = sim.survivor.position
        return y, x

    rows = done.setdefault(mission, [])
    have = {r["seed"] for r in rows}
    try:
        with torch_threads(1):
            for seed in seeds:
                if seed in have:
                    continue
                t0 = time.perf_counter()
                r = runner.episode(seed, truth=truth)
                row = r.as_dict()
                row["wall_s"] = round(time.perf_counter() - t0, 2)
                rows.append(row)
                save()
    finally:
        runner.close()
    return [r for r in rows if r["seed"] in set(seeds)]


def _result(row: dict) -> SearchResult:
    keep = {k: v for k, v in row.items() if k in SearchResult.__dataclass_fields__}
    keep["estimate_ne"] = tuple(keep.get("estimate_ne", (math.nan, math.nan)))
    return SearchResult(**keep)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="agents/policies/ahp_td3.pt")
    ap.add_argument("--missions", default="s1,s2,s3")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed-base", type=int, default=1_000_000)
    ap.add_argument("--out", default="out/search/missions.json")
    ap.add_argument("--resume", action="store_true", help="keep the episodes already in --out")
    ap.add_argument(
        "--approach",
        default=None,
        help="the approach alone from a file of uav-sar-agent evaluate --per-episode --json "
        "on the same seeds, instead of evaluating here",
    )
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = json.loads(out.read_text()) if args.resume and out.exists() else {}
    done = doc.setdefault("search_episodes", {})
    doc.update(
        policy=args.policy,
        seed_base=args.seed_base,
        cpu=machine_info()["cpu"],
        load_average_at_start=[round(x, 2) for x in os.getloadavg()],
    )

    def save() -> None:
        out.write_text(json.dumps(doc, indent=1))

    seeds = list(range(args.seed_base, args.seed_base + args.episodes))
    agent, _ = load_policy(args.policy)
    report = doc.setdefault("report", {})
    for mission in [m.strip() for m in args.missions.split(",") if m.strip()]:
        rows = run_search(mission, args.policy, seeds, done, save)
        approach = "e" + mission.lstrip("s")
        if args.approach:
            alone = json.loads(Path(args.approach).read_text())["results"]
        else:
            alone = evaluate(agent, [approach], len(seeds), args.seed_base, per_episode=True)
        alone_ok = {r["seed"]: bool(r["success"]) for r in alone[approach]["episodes"]}
        missing = [r["seed"] for r in rows if r["seed"] not in alone_ok]
        if missing:
            raise SystemExit(f"{args.approach or approach}: no episode of seed {missing[0]}")
        pairs = {"both": 0, "only_approach": 0, "only_mission": 0, "neither": 0}
        for r in rows:
            a, m = alone_ok[r["seed"]], bool(r["success"])
            pairs[
                {(1, 1): "both", (1, 0): "only_approach", (0, 1): "only_mission"}.get(
                    (a, m), "neither"
                )
            ] += 1
        n_ok = sum(alone_ok[r["seed"]] for r in rows)
        report[mission] = {
            "mission": summarise([_result(r) for r in rows]),
            "approach_alone": {
                "mission": approach,
                "episodes": len(rows),
                "success": n_ok / len(rows),
                "success_ci95": wilson(n_ok, len(rows)),
            },
            "paired": pairs,
            "mcnemar_p": mcnemar_exact(pairs["only_approach"], pairs["only_mission"]),
            "wall_s_per_mission_median": sorted(r["wall_s"] for r in rows)[len(rows) // 2],
        }
        save()
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
