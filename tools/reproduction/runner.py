"""The commands: ``run`` (train and evaluate cells), ``report`` (Table III and the figures),
``profiles`` (one policy under each survivor profile)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from agents.learn.eval_seeds import EVAL_SEED_BASE

from .cell import CellSpec, episode_columns
from .failures import failure_modes
from .figures import fig7_curves, fig8_paths, fig8_world
from .paired import bootstrap_meta
from .progress import Board
from .ray_backend import check_address
from .scheduler import make_backend, other_commit, run_grid, summary
from .speed import learning_speed
from .store import (
    DEFAULT_OUT,
    DEFAULT_RUNS,
    MISSIONS,
    ROOT,
    SHIPPED,
    RunFiles,
    cell_name,
    check_out,
    display_path,
    dropped,
    dropped_sections,
    git_info,
    now,
    plain,
    portable_path,
    read_json,
    refuse_losses,
    write_json,
    write_text,
)
from .tables import (
    PAPER_TABLE3,
    WRITTEN_BY,
    aggregate,
    best_cell,
    load_cells,
    profiles_markdown,
    table3_markdown,
    table3_tests,
)

# What of a shipped table3.json a report must not drop: section -> how deep to compare.
TABLE3_DEPTH = {
    "cells": 1,
    "aggregate": 1,
    "learning_speed": 2,
    "failure_modes": 1,
    "fig7": 2,
    "fig8": 2,
}


def _folder(given: str | None, default: Path) -> Path:
    """A folder the user named (relative to the working directory), or the default."""
    return Path(given) if given else ROOT / default


def cell_is_done(
    path: Path, steps: int, episodes: int, stop_rule: dict[str, Any] | None = None
) -> bool:
    """Whether the cell JSON at ``path`` holds an evaluation of these steps, stopping rule
    and episodes (a cell written before stopping rules had none: steps alone)."""
    cell = read_json(path)
    none = {
        "max_episodes": 0,
        "plateau_window_steps": 0,
        "plateau_min_gain": 0.02,
        "plateau_min_steps": 0,
    }
    return (
        cell is not None
        and cell.get("steps") == steps
        and cell.get("stop_rule", none) == (stop_rule or none)
        and cell.get("episodes") == episodes
        and cell.get("seed_base") == EVAL_SEED_BASE
        and set(cell.get("results", {})) >= set(MISSIONS)
    )


def stop_rule(args: argparse.Namespace) -> dict[str, Any]:
    """``--until-plateau``: a 2-point gain over 100k steps from 300k on, or 5000 episodes."""
    if args.until_plateau:
        return {
            "max_episodes": 5000,
            "plateau_window_steps": 100_000,
            "plateau_min_gain": 0.02,
            "plateau_min_steps": 300_000,
        }
    return {
        "max_episodes": 0,
        "plateau_window_steps": 0,
        "plateau_min_gain": 0.02,
        "plateau_min_steps": 0,
    }


def cmd_run(args: argparse.Namespace) -> int:
    """Train and evaluate every requested cell that is not written yet, in parallel."""
    if args.address is not None:
        check_address(args.address)
    out = _folder(args.out, DEFAULT_OUT)
    check_out(out, args.write_results)
    runs = _folder(args.runs, DEFAULT_RUNS).resolve()
    cells = args.only or [(a, s) for a in args.algos for s in args.seeds]
    todo = []
    for k, (algo, seed) in enumerate(cells, 1):
        name = cell_name(algo, seed)
        path = out / "cells" / f"{name}.json"
        rule = stop_rule(args)
        if cell_is_done(path, args.steps, args.episodes, rule):
            print(f"[{k}/{len(cells)}] {name}: skip, {path} is complete", flush=True)
            continue
        if path.exists():
            refuse_losses(path, [f"cell {name} as written"], args.force)
        todo.append(CellSpec(
            algo, seed, args.steps, args.episodes, str(runs), args.checkpoint_every,
            args.eval_every, args.eval_episodes, args.threads,
            eval_workers=args.eval_workers, **rule,
        ))  # fmt: skip
    if not todo:
        return 0
    backend = make_backend(args)
    board = Board(sys.stderr, args.progress_every, on=not args.no_progress)
    order = {cell_name(a, s): k for k, (a, s) in enumerate(cells, 1)}
    written: list[dict[str, Any]] = []

    def done(spec: CellSpec, cell: dict[str, Any]) -> None:
        path = out / "cells" / f"{spec.name}.json"
        write_json(path, cell)
        written.append(cell)
        elsewhere = other_commit(cell)
        if elsewhere:
            print(f"{spec.name}: warning: its node ran commit {elsewhere}", flush=True)
        results = "  ".join(
            f"{m.upper()} success {100 * r['success_rate']:.1f} % "
            f"collision {100 * r['collision_rate']:.1f} % reward {r['mean_reward']:.1f}"
            for m, r in cell["results"].items()
        )
        print(
            f"[{order[spec.name]}/{len(cells)}] {spec.name}: done on {cell['node']} (train "
            f"{cell['train_wall_s']} s, eval {cell['eval_wall_s']} s) {results}; wrote {path}",
            flush=True,
        )

    print(f"{len(todo)} cell(s) to run, {args.threads} thread(s) each; runs in {runs}", flush=True)
    t0 = time.perf_counter()
    try:
        failed = run_grid(todo, backend, board, done)
    finally:
        backend.close()
    for line in summary(written, time.perf_counter() - t0, out / "cells"):
        print(line, flush=True)
    for spec, exc in failed:
        print(f"reproduce.py: {spec.name} failed: {exc}", file=sys.stderr)
    return 1 if failed else 0


def cmd_report(args: argparse.Namespace) -> int:
    """Aggregate the cells into table3.md/.json and draw Fig. 7 and Fig. 8 into --out."""
    import torch

    torch.set_num_threads(args.threads)
    out, runs = _folder(args.out, DEFAULT_OUT), _folder(args.runs, DEFAULT_RUNS)
    check_out(out, args.write_results)
    cells_dir = _folder(args.cells, SHIPPED / "cells")
    cells = load_cells(cells_dir)
    files = RunFiles(runs, cells_dir)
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
    failures = failure_modes(cells, cells_dir)
    tests = table3_tests(cells, agg, failures)
    speed = learning_speed(cells, files, args.window)
    shipped = {
        cell_name(a, s): {k: v for k, v in c.items() if k != "eval_episodes"}
        for (a, s), c in sorted(cells.items())
    }
    table = {
        "aggregate": agg,
        **tests,
        "learning_speed": speed,
        "failure_modes": failures,
        "paper": PAPER_TABLE3,
        "cells": shipped,
        "missing": missing,
    }
    world, rule = _fig8_choice(cells, args.fig8_seed, args.fig8_policy_seed)
    drawn = {
        "fig7": fig7_curves(cells, files, out / "fig7_curves.tmp.png", args.window),
        "fig8": fig8_paths(
            cells, files, out / "fig8_paths_e2.tmp.png", world, args.fig8_policy_seed, why=rule
        ),
    }
    if drawn["fig8"]:
        drawn["fig8"]["world_rule"] = rule
    table.update(drawn)
    figures = {
        "fig7_curves.png": "training returns, min-max normalised over all runs; the AHP "
        "algorithms train on their AHP-weighted reward, the others on equal weights, so "
        "levels are not comparable"
        if drawn["fig7"]
        else "not drawn: no training logs found",
        "fig8_paths_e2.png": f"E2 world seed {world} ({rule}), seed-{args.fig8_policy_seed} "
        "policies"
        if drawn["fig8"]
        else f"not drawn: no seed-{args.fig8_policy_seed} policies",
    }
    markdown = table3_markdown(agg, cells, missing, figures, speed, tests, failures)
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
        "interval": "two-stage bootstrap over seeds and episodes (meta.bootstrap); "
        "aggregate's half_width: Student t over seeds",
        "bootstrap": bootstrap_meta(),
        "cells_from": display_path(cells_dir),
    }
    written = []
    if kept := _unchanged(out, markdown, {"meta": meta, **table}):
        print(f"table3.md, table3.json: the same report as written at {kept}; left as they are")
    else:
        write_text(out / "table3.md", markdown)
        write_json(out / "table3.json", {"meta": meta, **table})
        written += ["table3.md", "table3.json"]
    for key, name in (("fig7", "fig7_curves"), ("fig8", "fig8_paths_e2")):
        if drawn[key]:
            (out / f"{name}.tmp.png").replace(out / f"{name}.png")
            written.append(f"{name}.png")
    for name in written:
        print(f"wrote {display_path(out / name)}")
    return 0


def _unchanged(out: Path, markdown: str, table: dict[str, Any]) -> str | None:
    """When ``out`` already holds this report but for the time and commit that wrote it,
    that time (else None). A rerun that reproduces the numbers then leaves the files and
    their provenance as they were, so a report on a fresh clone leaves ``git status``
    clean exactly when it reproduces the shipped one."""
    old = read_json(out / "table3.json")
    try:
        old_md = (out / "table3.md").read_text()
    except OSError:
        return None
    if old is None or not isinstance(old.get("meta"), dict):
        return None

    def lines(text: str) -> list[str]:
        return [x for x in text.splitlines() if not x.startswith(WRITTEN_BY)]

    def timeless(data: dict[str, Any]) -> dict[str, Any]:
        meta = {k: v for k, v in data["meta"].items() if k not in ("written", "git")}
        return {**data, "meta": meta}

    if lines(old_md) != lines(markdown) or timeless(old) != plain(timeless(table)):
        return None
    return str(old["meta"].get("written", "an unknown time"))


def _fig8_choice(
    cells: dict[tuple[str, int], dict[str, Any]], asked: int | str, policy_seed: int
) -> tuple[int, str]:
    """Fig. 8's world seed and the rule that chose it: the one asked for, or with ``auto``
    the rule of ``fig8_world``, else the first evaluation world."""
    if asked != "auto":
        return int(asked), "the world given by --fig8-seed"
    return fig8_world(cells, policy_seed) or (
        EVAL_SEED_BASE,
        f"the first E2 evaluation world: no seed-{policy_seed} AHP-TD3 arrival recorded",
    )


def cmd_profiles(args: argparse.Namespace) -> int:
    """Evaluate one policy under each survivor profile into drone_profiles.md/.json, each
    profile paired with ``survey`` on the same worlds."""
    from agents.learn.algorithm_config import missions_dir
    from agents.learn.evaluate import evaluate
    from agents.learn.failure_analysis import paired_success
    from agents.learn.policy_io import load_policy
    from uav_sar_sim.survivor import load_profiles

    out = _folder(args.out, DEFAULT_OUT)
    check_out(out, args.write_results)
    known = load_profiles(missions_dir() / "humans.toml")
    unknown = [p for p in args.profiles if p not in known]
    if unknown:
        raise ValueError(f"unknown profile(s) {', '.join(unknown)}; known: {', '.join(known)}")
    chosen: dict[str, Any] = {}
    if args.policy == "best":
        cells_dir = _folder(args.cells, SHIPPED / "cells")
        cells = load_cells(cells_dir)
        pick = best_cell(cells)
        if pick is None:
            raise ValueError(f"--policy best: no AHP-TD3 cell in {display_path(cells_dir)}")
        chosen = pick
        files = RunFiles(_folder(args.runs, DEFAULT_RUNS), cells_dir)
        policy = files.path(cells[(pick["algo"], pick["seed"])], "policy.pt")
        if not policy.exists():
            raise ValueError(
                f"--policy best: {pick['cell']} has no policy.pt in its run folder or "
                f"{display_path(cells_dir)}; give --policy PATH"
            )
    else:
        policy = Path(args.policy)
    old = read_json(out / "drone_profiles.json") or {}
    wanted = {p: dict.fromkeys(args.missions, True) for p in args.profiles}
    refuse_losses(
        out / "drone_profiles.json",
        [f"profile {x}" for x in dropped(old.get("results"), wanted, 1)],
        args.force,
    )
    agent, card = load_policy(policy)
    results: dict[str, Any] = {}
    rows: dict[str, dict[str, list[dict[str, Any]]]] = {}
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
            per_episode=True,
        )
        rows[profile] = {m: r.pop("episodes") for m, r in results[profile].items()}
        line = "  ".join(
            f"{m.upper()} success {100 * r['success_rate']:.1f} % "
            f"human failure {100 * r['human_failure_rate']:.1f} % "
            f"fled {100 * r['flee_rate']:.1f} %"
            for m, r in results[profile].items()
        )
        print(f"profile {profile}: {line} ({time.perf_counter() - t0:.1f} s)", flush=True)
    paired = (
        {
            p: {m: paired_success(rows[p][m], rows["survey"][m]) for m in args.missions}
            for p in args.profiles
            if p != "survey"
        }
        if "survey" in rows
        else {}
    )
    meta = {
        "written": now(),
        "git": git_info(),
        "policy": portable_path(policy),
        "chosen": chosen or None,
        "card": card,
        "episodes": args.episodes,
        "seed_base": EVAL_SEED_BASE,
        "missions": list(args.missions),
        "threads": args.threads,
    }
    write_json(
        out / "drone_profiles.json",
        {
            "meta": meta,
            "results": results,
            "paired_with_survey": paired,
            "episodes": {p: {m: episode_columns(r) for m, r in v.items()} for p, v in rows.items()},
        },
    )
    write_text(out / "drone_profiles.md", profiles_markdown(results, meta, paired))
    print(f"wrote {display_path(out / 'drone_profiles.md')} and drone_profiles.json")
    return 0
