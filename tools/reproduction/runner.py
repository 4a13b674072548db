"""The commands: ``run`` (train and evaluate cells), ``report`` (Table III and the figures),
``profiles`` (one policy under each survivor profile)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from agents.evaluate import EVAL_SEED_BASE

from .figures import fig7_curves, fig8_paths
from .speed import learning_speed
from .store import (
    DEFAULT_OUT,
    DEFAULT_RUNS,
    MISSIONS,
    ROOT,
    SHIPPED,
    cell_name,
    check_out,
    display_path,
    dropped,
    dropped_sections,
    git_info,
    now,
    read_json,
    refuse_losses,
    run_dir,
    write_json,
    write_text,
)
from .tables import PAPER_TABLE3, aggregate, load_cells, profiles_markdown, table3_markdown, targets

# What of a shipped table3.json a report must not drop: section -> how deep to compare.
TABLE3_DEPTH = {"cells": 1, "aggregate": 1, "learning_speed": 2, "fig7": 2, "fig8": 2}


def _folder(given: str | None, default: Path) -> Path:
    """A folder the user named (relative to the working directory), or the default."""
    return Path(given) if given else ROOT / default


def train_cell(algo: str, seed: int, folder: Path, args: argparse.Namespace) -> dict[str, Any]:
    """Train, resume, or (when its checkpoint is at --steps already) just reload one run.

    ``agents.train.train`` ends a run with its last episode, so a finished run holds
    a little over ``--steps`` steps and training it again with the same steps is a no-op.
    """
    from agents.train import TrainConfig, train

    verb = "resuming" if (folder / "checkpoint.pt").exists() else "training"
    print(f"  {verb} {folder} to {args.steps} steps", flush=True)
    cfg = TrainConfig(
        algo=algo,
        mission="train",
        seed=seed,
        steps=args.steps,
        out=str(folder),
        checkpoint_every=args.checkpoint_every,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        eval_mission="e2",
        threads=args.threads,
        progress=not args.no_progress,
    )
    t0 = time.perf_counter()
    card = train(cfg)
    if card["steps"] < args.steps:
        raise ValueError(f"{folder}: training stopped at {card['steps']} of {args.steps} steps")
    return {"card": card, "session_wall_s": time.perf_counter() - t0}


def run_cell(algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Train and evaluate one cell; writes and returns its JSON record."""
    from agents.evaluate import evaluate
    from agents.policy_io import load_policy

    folder = _folder(args.runs, DEFAULT_RUNS) / cell_name(algo, seed)
    trained = train_cell(algo, seed, folder, args)
    print(f"  evaluating on {','.join(MISSIONS)}, {args.episodes} episodes each", flush=True)
    agent, card = load_policy(folder / "policy.pt")
    t0 = time.perf_counter()
    results = evaluate(
        agent,
        list(MISSIONS),
        args.episodes,
        EVAL_SEED_BASE,
        progress=not args.no_progress,
        threads=args.threads,
    )
    eval_wall = time.perf_counter() - t0
    cell = {
        "algo": algo,
        "seed": seed,
        "steps": args.steps,
        "episodes": args.episodes,
        "seed_base": EVAL_SEED_BASE,
        "missions": list(MISSIONS),
        "run_dir": display_path(folder),
        "card": card,
        "git": git_info(),
        "threads": args.threads,
        "train_wall_s": trained["card"].get("wall_s"),
        "train_session_wall_s": round(trained["session_wall_s"], 2),
        "eval_wall_s": round(eval_wall, 2),
        "finished": now(),
        "results": results,
    }
    write_json(_folder(args.out, DEFAULT_OUT) / "cells" / f"{cell_name(algo, seed)}.json", cell)
    return cell


def cell_is_done(path: Path, steps: int, episodes: int) -> bool:
    """Whether the cell JSON at ``path`` holds an evaluation of these steps and episodes."""
    cell = read_json(path)
    return (
        cell is not None
        and cell.get("steps") == steps
        and cell.get("episodes") == episodes
        and cell.get("seed_base") == EVAL_SEED_BASE
        and set(cell.get("results", {})) >= set(MISSIONS)
    )


def cmd_run(args: argparse.Namespace) -> int:
    """Train and evaluate every requested cell that is not written yet."""
    import torch

    torch.set_num_threads(args.threads)
    out = _folder(args.out, DEFAULT_OUT)
    check_out(out, args.write_results)
    cells = args.only or [(a, s) for a in args.algos for s in args.seeds]
    todo = []
    for algo, seed in cells:
        path = out / "cells" / f"{cell_name(algo, seed)}.json"
        if not cell_is_done(path, args.steps, args.episodes):
            todo.append((algo, seed))
            if path.exists():
                refuse_losses(path, [f"cell {cell_name(algo, seed)} as written"], args.force)
    for k, (algo, seed) in enumerate(cells, 1):
        name = cell_name(algo, seed)
        path = out / "cells" / f"{name}.json"
        if (algo, seed) not in todo:
            print(f"[{k}/{len(cells)}] {name}: skip, {path} is complete", flush=True)
            continue
        print(f"[{k}/{len(cells)}] {name}", flush=True)
        cell = run_cell(algo, seed, args)
        summary = "  ".join(
            f"{m.upper()} success {100 * r['success_rate']:.1f} % "
            f"collision {100 * r['collision_rate']:.1f} % reward {r['mean_reward']:.1f}"
            for m, r in cell["results"].items()
        )
        print(
            f"[{k}/{len(cells)}] {name}: done (train {cell['train_wall_s']} s, "
            f"eval {cell['eval_wall_s']} s) {summary}; wrote {path}",
            flush=True,
        )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Aggregate the cells into table3.md/.json and draw Fig. 7 and Fig. 8 into --out."""
    import torch

    torch.set_num_threads(args.threads)
    out, runs = _folder(args.out, DEFAULT_OUT), _folder(args.runs, DEFAULT_RUNS)
    check_out(out, args.write_results)
    cells = load_cells(_folder(args.cells, SHIPPED / "cells"))
    if args.steps is not None or args.episodes is not None:
        cells = {
            k: c
            for k, c in cells.items()
            if args.steps in (None, c["steps"]) and args.episodes in (None, c["episodes"])
        }
    expected = [(a, s) for a in args.algos for s in args.seeds]
    missing = [cell_name(a, s) for a, s in expected if (a, s) not in cells]
    print(f"report: {len(cells)} cells, {len(missing)} missing of the {len(expected)} expected")
    agg = aggregate(cells)
    speed = learning_speed(cells, runs, args.window)
    shipped = {
        cell_name(a, s): {**c, "run_dir": display_path(run_dir(c, runs))}
        for (a, s), c in sorted(cells.items())
    }
    table = {
        "aggregate": agg,
        "targets": targets(agg),
        "learning_speed": speed,
        "paper": PAPER_TABLE3,
        "cells": shipped,
        "missing": missing,
    }
    drawn = {
        "fig7": fig7_curves(cells, runs, out / "fig7_curves.tmp.png", args.window),
        "fig8": fig8_paths(
            cells, runs, out / "fig8_paths_e2.tmp.png", args.fig8_seed, args.fig8_policy_seed
        ),
    }
    table.update(drawn)
    figures = {
        "fig7_curves.png": "training returns, min-max normalised over all runs; the AHP "
        "algorithms train on their AHP-weighted reward, the others on equal weights, so "
        "levels are not comparable"
        if drawn["fig7"]
        else "not drawn: no training logs found",
        "fig8_paths_e2.png": f"E2 world seed {args.fig8_seed}, seed-{args.fig8_policy_seed} "
        "policies"
        if drawn["fig8"]
        else f"not drawn: no seed-{args.fig8_policy_seed} policies",
    }
    markdown = table3_markdown(agg, cells, missing, figures, speed)
    old = read_json(out / "table3.json") or {}
    lost = [
        x
        for key, depth in TABLE3_DEPTH.items()
        for x in dropped({key: old.get(key)}, {key: table.get(key)}, depth)
    ]
    lost += dropped_sections(out / "table3.md", markdown)
    try:
        refuse_losses(out / "table3.json", sorted(set(lost)), args.force)
    except ValueError:
        for name in ("fig7_curves", "fig8_paths_e2"):
            (out / f"{name}.tmp.png").unlink(missing_ok=True)
        raise
    meta = {
        "written": now(),
        "git": git_info(),
        "missions": list(MISSIONS),
        "seed_base": EVAL_SEED_BASE,
        "confidence": 0.95,
        "interval": "Student t half-width over seeds",
        "cells_from": display_path(_folder(args.cells, SHIPPED / "cells")),
    }
    write_text(out / "table3.md", markdown)
    write_json(out / "table3.json", {"meta": meta, **table})
    written = ["table3.md", "table3.json"]
    for key, name in (("fig7", "fig7_curves"), ("fig8", "fig8_paths_e2")):
        if drawn[key]:
            (out / f"{name}.tmp.png").replace(out / f"{name}.png")
            written.append(f"{name}.png")
    for name in written:
        print(f"wrote {display_path(out / name)}")
    return 0


def cmd_profiles(args: argparse.Namespace) -> int:
    """Evaluate one policy under each survivor profile into drone_profiles.md/.json."""
    from agents.config import missions_dir
    from agents.evaluate import evaluate
    from agents.policy_io import load_policy
    from uav_sar_sim.survivor import load_profiles

    out = _folder(args.out, DEFAULT_OUT)
    check_out(out, args.write_results)
    known = load_profiles(missions_dir() / "humans.toml")
    unknown = [p for p in args.profiles if p not in known]
    if unknown:
        raise ValueError(f"unknown profile(s) {', '.join(unknown)}; known: {', '.join(known)}")
    policy = (
        Path(args.policy)
        if args.policy
        else _folder(args.runs, DEFAULT_RUNS) / "ahp_td3_s0" / "policy.pt"
    )
    old = read_json(out / "drone_profiles.json") or {}
    wanted = {p: dict.fromkeys(args.missions, True) for p in args.profiles}
    refuse_losses(
        out / "drone_profiles.json",
        [f"profile {x}" for x in dropped(old.get("results"), wanted, 1)],
        args.force,
    )
    agent, card = load_policy(policy)
    results: dict[str, Any] = {}
    for profile in args.profiles:
        t0 = time.perf_counter()
        results[profile] = evaluate(
            agent,
            args.missions,
            args.episodes,
            EVAL_SEED_BASE,
            profile,
            progress=not args.no_progress,
            threads=args.threads,
        )
        line = "  ".join(
            f"{m.upper()} success {100 * r['success_rate']:.1f} % "
            f"human failure {100 * r['human_failure_rate']:.1f} % "
            f"fled {100 * r['flee_rate']:.1f} %"
            for m, r in results[profile].items()
        )
        print(f"profile {profile}: {line} ({time.perf_counter() - t0:.1f} s)", flush=True)
    meta = {
        "written": now(),
        "git": git_info(),
        "policy": display_path(policy),
        "card": card,
        "episodes": args.episodes,
        "seed_base": EVAL_SEED_BASE,
        "missions": list(args.missions),
        "threads": args.threads,
    }
    write_json(out / "drone_profiles.json", {"meta": meta, "results": results})
    write_text(out / "drone_profiles.md", profiles_markdown(results, meta))
    print(f"wrote {display_path(out / 'drone_profiles.md')} and drone_profiles.json")
    return 0
