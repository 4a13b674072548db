"""Reproduce the paper's Table III, Fig. 7 and Fig. 8 and the drone-design study in this simulator.

    python tools/reproduce.py run [--algos ddpg,td3,...] [--seeds 0,1,2] [--steps 300000]
    python tools/reproduce.py run --only ahp_td3:1 --only td3:2
    python tools/reproduce.py report
    python tools/reproduce.py profiles [--policy runs/reproduce/ahp_td3_s0/policy.pt]

``run`` trains every (algorithm, seed) cell on the training world into
``<runs>/ALGO_sSEED`` (resuming from its checkpoint) and evaluates its ``policy.pt`` on
E1, E2, E3 with fixed world seeds from 1,000,000, writing ``<results>/cells/ALGO_sSEED.json``;
a cell whose JSON already holds the same steps and episodes is skipped. ``report``
aggregates the cells that exist into ``table3.md`` / ``table3.json`` (mean and 95 %
Student-t confidence half-width over seeds), ``fig7_curves.png`` (training curves) and
``fig8_paths_e2.png`` (the seed-0 policies flown on one E2 world). ``profiles`` evaluates
one policy under each survivor drone-design profile into ``drone_profiles.md`` / ``.json``.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.cli import ALGORITHMS  # noqa: E402
from agents.evaluate import EVAL_SEED_BASE, METRICS  # noqa: E402
from agents.interrupt import Interrupted, signals_raise  # noqa: E402
from sar_common.cli_help import HelpFormatter  # noqa: E402

MISSIONS = ("e1", "e2", "e3")
PROFILES = ("survey", "A", "B", "C", "D1", "D2", "paper")
DEFAULT_RUNS = ROOT / "runs" / "reproduce"
DEFAULT_RESULTS = ROOT / "results" / "reproduce"
NAMES = {
    "ddpg": "DDPG",
    "td3": "TD3",
    "ahp_td3": "AHP-TD3",
    "td3_ahp": "TD3 + AHP reward",
    "td3_ser": "TD3 + SER",
}
TABLE_METRICS = (
    ("success_rate", "success %", 100.0),
    ("collision_rate", "collision %", 100.0),
    ("mean_reward", "reward", 1.0),
)
# The paper's Table III (../paper/tables.json "table3_results"): success and collision
# rates and the average reward, whose scale is the paper's reward and not comparable.
PAPER_TABLE3: dict[str, dict[str, dict[str, float]]] = {
    "ddpg": {
        "success_rate": {"e1": 0.793, "e2": 0.682, "e3": 0.546},
        "collision_rate": {"e1": 0.147, "e2": 0.226, "e3": 0.335},
        "mean_reward": {"e1": 2.96, "e2": 2.64, "e3": 2.01},
    },
    "td3": {
        "success_rate": {"e1": 0.884, "e2": 0.825, "e3": 0.769},
        "collision_rate": {"e1": 0.073, "e2": 0.115, "e3": 0.158},
        "mean_reward": {"e1": 3.56, "e2": 3.36, "e3": 2.82},
    },
    "ahp_td3": {
        "success_rate": {"e1": 0.927, "e2": 0.891, "e3": 0.853},
        "collision_rate": {"e1": 0.039, "e2": 0.063, "e3": 0.081},
        "mean_reward": {"e1": 3.98, "e2": 3.69, "e3": 3.42},
    },
}
# Two-sided 95 % Student t quantiles t(0.975, df) for df = 1 .. 30.
T975 = (
    12.7062047362, 4.3026527297, 3.1824463053, 2.7764451052, 2.5705818356,
    2.4469118511, 2.3646242516, 2.3060041352, 2.2621571628, 2.2281388520,
    2.2009851601, 2.1788128297, 2.1603686565, 2.1447866879, 2.1314495456,
    2.1199052992, 2.1098155778, 2.1009220402, 2.0930240544, 2.0859634473,
    2.0796138447, 2.0738730679, 2.0686576104, 2.0638985616, 2.0595385528,
    2.0555294386, 2.0518305165, 2.0484071418, 2.0452296421, 2.0422724563,
)  # fmt: skip
Z975 = 1.959963984540054
# Training success ratios whose first crossing the learning-speed table reports.
SPEED_THRESHOLDS = (0.5, 0.8)


# -- statistics ---------------------------------------------------------------------------------
def t_quantile_975(df: int) -> float:
    """t(0.975, df): tabulated up to 30, Cornish-Fisher expansion beyond (error < 1e-5)."""
    if df < 1:
        raise ValueError(f"degrees of freedom must be at least 1, got {df}")
    if df <= len(T975):
        return T975[df - 1]
    z = Z975
    g1 = (z**3 + z) / 4.0
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96.0
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384.0
    return z + g1 / df + g2 / df**2 + g3 / df**3


def mean_ci(values: Iterable[float | None]) -> tuple[float, float, int]:
    """Mean, 95 % confidence half-width (Student t) and n of the finite values.

    The half-width is NaN for fewer than two values; the mean is NaN for none.
    """
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = len(x)
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(x[0]), math.nan, 1
    half = t_quantile_975(n - 1) * float(np.std(x, ddof=1)) / math.sqrt(n)
    return float(x.mean()), half, n


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` values (fewer at the start)."""
    x = np.asarray(x, dtype=float)
    c = np.concatenate(([0.0], np.cumsum(x)))
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


# -- files and provenance -------------------------------------------------------------------------
def cell_name(algo: str, seed: int) -> str:
    return f"{algo}_s{seed}"


def git_info() -> dict[str, Any]:
    """HEAD commit, whether tracked files differ from it, which do, and a hash of the diff."""

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True, timeout=30
        ).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        diff = git("diff", "HEAD")
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    info: dict[str, Any] = {"commit": commit, "dirty": bool(diff)}
    if diff:
        info["diff_sha256"] = hashlib.sha256(diff.encode()).hexdigest()
        info["changed"] = git("diff", "HEAD", "--name-only").split()
    return info


def _plain(x: Any) -> Any:
    """JSON-safe copy: non-finite floats become null, numpy scalars Python numbers."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(path: Path, data: Any) -> None:
    """Write atomically (a temporary file, then a rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(_plain(data), indent=2) + "\n")
    os.replace(tmp, path)


def read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def _display_path(path: Path) -> str:
    """A path relative to the repository when it lies inside it (results stay portable)."""
    full = path.resolve()
    try:
        return str(full.relative_to(ROOT))
    except ValueError:
        return str(full)


# -- run ------------------------------------------------------------------------------------------
def train_cell(algo: str, seed: int, run_dir: Path, args: argparse.Namespace) -> dict[str, Any]:
    """Train, resume, or (when its checkpoint is at --steps already) just reload one run.

    ``agents.train.train`` ends a run with its last episode, so a finished run holds
    a little over ``--steps`` steps and training it again with the same steps is a no-op.
    """
    from agents.train import TrainConfig, train

    verb = "resuming" if (run_dir / "checkpoint.pt").exists() else "training"
    print(f"  {verb} {run_dir} to {args.steps} steps", flush=True)
    cfg = TrainConfig(
        algo=algo,
        mission="train",
        seed=seed,
        steps=args.steps,
        out=str(run_dir),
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
        raise ValueError(f"{run_dir}: training stopped at {card['steps']} of {args.steps} steps")
    return {"card": card, "session_wall_s": time.perf_counter() - t0}


def run_cell(algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Train and evaluate one cell; writes and returns its JSON record."""
    from agents.evaluate import evaluate
    from agents.policy_io import load_policy

    run_dir = Path(args.runs) / cell_name(algo, seed)
    trained = train_cell(algo, seed, run_dir, args)
    print(f"  evaluating on {','.join(MISSIONS)}, {args.episodes} episodes each", flush=True)
    agent, card = load_policy(run_dir / "policy.pt")
    t0 = time.perf_counter()
    results = evaluate(
        agent, list(MISSIONS), args.episodes, EVAL_SEED_BASE, progress=not args.no_progress
    )
    eval_wall = time.perf_counter() - t0
    cell = {
        "algo": algo,
        "seed": seed,
        "steps": args.steps,
        "episodes": args.episodes,
        "seed_base": EVAL_SEED_BASE,
        "missions": list(MISSIONS),
        "run_dir": str(run_dir.resolve()),
        "card": card,
        "git": git_info(),
        "threads": args.threads,
        "train_wall_s": trained["card"].get("wall_s"),
        "train_session_wall_s": round(trained["session_wall_s"], 2),
        "eval_wall_s": round(eval_wall, 2),
        "finished": now(),
        "results": results,
    }
    write_json(Path(args.results) / "cells" / f"{cell_name(algo, seed)}.json", cell)
    return cell


def cell_is_done(path: Path, steps: int, episodes: int) -> bool:
    cell = read_json(path)
    return (
        cell is not None
        and cell.get("steps") == steps
        and cell.get("episodes") == episodes
        and cell.get("seed_base") == EVAL_SEED_BASE
        and set(cell.get("results", {})) >= set(MISSIONS)
    )


def cmd_run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(args.threads)
    cells = args.only or [(a, s) for a in args.algos for s in args.seeds]
    for k, (algo, seed) in enumerate(cells, 1):
        name = cell_name(algo, seed)
        path = Path(args.results) / "cells" / f"{name}.json"
        if cell_is_done(path, args.steps, args.episodes):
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


# -- report ---------------------------------------------------------------------------------------
def load_cells(results: Path) -> dict[tuple[str, int], dict[str, Any]]:
    cells = {}
    for path in sorted((results / "cells").glob("*.json")):
        cell = read_json(path)
        if cell is None or "algo" not in cell or "results" not in cell:
            print(f"report: ignoring unreadable {path}", file=sys.stderr)
            continue
        cells[(cell["algo"], int(cell["seed"]))] = cell
    return cells


def _algo_order(algos: Iterable[str]) -> list[str]:
    known = [a for a in ALGORITHMS if a in algos]
    return known + sorted(set(algos) - set(ALGORITHMS))


def aggregate(cells: dict[tuple[str, int], dict[str, Any]]) -> dict[str, Any]:
    """Per algorithm, mission and metric: mean, half-width, n and the per-seed values."""
    out: dict[str, Any] = {}
    for algo in _algo_order({a for a, _ in cells}):
        mine = sorted((s, c) for (a, s), c in cells.items() if a == algo)
        out[algo] = {"seeds": [s for s, _ in mine], "missions": {}}
        for mission in MISSIONS:
            per = {}
            for metric in METRICS:
                values = [_num(c["results"].get(mission, {}).get(metric)) for _, c in mine]
                mean, half, n = mean_ci(values)
                per[metric] = {"mean": mean, "half_width": half, "n": n, "values": values}
            out[algo]["missions"][mission] = per
        out[algo]["steps"] = sorted({c["steps"] for _, c in mine})
        out[algo]["episodes"] = sorted({c["episodes"] for _, c in mine})
    return out


def targets(
    agg: dict[str, Any], algo: str = "ahp_td3", rivals: Sequence[str] = ("td3", "ddpg")
) -> list[dict[str, Any]]:
    """Per world, ``algo``'s success rate against each rival's and the paper's.

    ``ahead`` compares means; ``separated`` holds when ``algo``'s 95 % interval lies
    wholly above the rival's, and is None (undecided) while either has fewer than two
    seeds. ``at_or_above_paper`` compares the mean with the paper's Table III value.
    """

    def interval(name: str, mission: str) -> dict[str, float] | None:
        v = agg.get(name, {}).get("missions", {}).get(mission, {}).get("success_rate")
        if v is None or not math.isfinite(v["mean"]):
            return None
        half = v["half_width"]
        lo, hi = (v["mean"] - half, v["mean"] + half) if math.isfinite(half) else (math.nan,) * 2
        return {"mean": v["mean"], "low": lo, "high": hi, "n": v["n"]}

    out = []
    for mission in MISSIONS:
        mine = interval(algo, mission)
        paper = PAPER_TABLE3.get(algo, {}).get("success_rate", {}).get(mission)
        row: dict[str, Any] = {"mission": mission, "algo": algo, "success": mine, "paper": paper}
        row["at_or_above_paper"] = None if mine is None or paper is None else mine["mean"] >= paper
        row["rivals"] = {}
        for rival in rivals:
            theirs = interval(rival, mission)
            verdict: dict[str, Any] = {"success": theirs, "ahead": None, "separated": None}
            if mine is not None and theirs is not None:
                verdict["ahead"] = mine["mean"] > theirs["mean"]
                if min(mine["n"], theirs["n"]) >= 2:
                    verdict["separated"] = mine["low"] > theirs["high"]
            row["rivals"][rival] = verdict
        out.append(row)
    return out


def _interval_text(v: dict[str, float] | None) -> str:
    if v is None:
        return "–"
    if not math.isfinite(v["low"]):
        return f"{100 * v['mean']:.1f} (n = {v['n']})"
    return f"{100 * v['mean']:.1f} [{100 * v['low']:.1f}, {100 * v['high']:.1f}] (n = {v['n']})"


def _verdict_text(verdict: dict[str, Any]) -> str:
    if verdict["ahead"] is None:
        return "–"
    word = "ahead" if verdict["ahead"] else "behind"
    if verdict["separated"] is None:
        return f"{word}; intervals undecided (fewer than 2 seeds)"
    return f"{word}; intervals {'apart' if verdict['separated'] else 'overlap'}"


def targets_markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The issue's targets as a table: who leads, whether the 95 % intervals separate."""
    if not rows:
        return []
    algo = rows[0]["algo"]
    rivals = list(rows[0]["rivals"])
    head = ["World", f"{NAMES.get(algo, algo)} success % [95 % CI]"]
    head += [f"{NAMES.get(r, r)} success %" for r in rivals]
    head += [f"vs {NAMES.get(r, r)}" for r in rivals] + ["paper", "at or above paper"]
    lines = [
        "## Against the targets",
        "",
        f"{NAMES.get(algo, algo)}'s success rate should lead every rival's with 95 % intervals",
        "that do not overlap, and reach the paper's. Intervals are over training seeds; from",
        "few seeds they are wide (t = 12.7 for two, 4.3 for three) and are not clipped to",
        "0-100 %.",
        "",
        "| " + " | ".join(head) + " |",
        "|---|" + "---|" * (len(head) - 1),
    ]
    for row in rows:
        cells = [row["mission"].upper(), _interval_text(row["success"])]
        cells += [_interval_text(row["rivals"][r]["success"]) for r in rivals]
        cells += [_verdict_text(row["rivals"][r]) for r in rivals]
        paper, above = row["paper"], row["at_or_above_paper"]
        cells.append("–" if paper is None else f"{100 * paper:.1f}")
        cells.append("–" if above is None else ("yes" if above else "no"))
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def _fmt(mean: float, half: float, scale: float) -> str:
    if not math.isfinite(mean):
        return "–"
    digits = 1
    if not math.isfinite(half):
        return f"{scale * mean:.{digits}f}"
    return f"{scale * mean:.{digits}f} ± {scale * half:.{digits}f}"


def table3_markdown(
    agg: dict[str, Any],
    cells: dict[tuple[str, int], dict[str, Any]],
    missing: list[str],
    figures: dict[str, str | None],
    speed: dict[str, Any] | None = None,
) -> str:
    """The Markdown report: aggregated table, paper numbers, targets, learning speed, cells."""
    head = ["Algorithm", "n"] + [
        f"{m.upper()} {label}" for m in MISSIONS for _, label, _ in TABLE_METRICS
    ]
    lines = [
        "# Table III reproduction",
        "",
        f"Written by `python tools/reproduce.py report` at {now()}.",
        "Each entry: mean ± 95 % confidence half-width over training seeds (Student t, n − 1",
        "degrees of freedom; no half-width for n = 1). Rates in %; reward is the mean evaluation",
        "return (equal objective weights for every algorithm). Evaluation worlds use fixed seeds",
        f"from {EVAL_SEED_BASE:,}.",
        "",
        "| " + " | ".join(head) + " |",
        "|---|---:|" + "---:|" * (len(head) - 2),
    ]
    for algo, a in agg.items():
        row = [f"{NAMES.get(algo, algo)} (`{algo}`)", str(len(a["seeds"]))]
        for mission in MISSIONS:
            for metric, _, scale in TABLE_METRICS:
                v = a["missions"][mission][metric]
                row.append(_fmt(v["mean"], v["half_width"], scale))
        lines.append("| " + " | ".join(row) + " |")
    for algo, numbers in PAPER_TABLE3.items():
        row = [f"{NAMES.get(algo, algo)} (paper)", "–"]
        for mission in MISSIONS:
            for metric, _, scale in TABLE_METRICS:
                v = numbers.get(metric, {}).get(mission)
                row.append("–" if v is None else f"{scale * v:.1f}")
        lines.append("| " + " | ".join(row) + " |")
    mixed = [a for a, v in agg.items() if len(v["steps"]) > 1 or len(v["episodes"]) > 1]
    lines += ["", "Training steps per cell: " + _set_text(c["steps"] for c in cells.values())]
    lines += ["Evaluation episodes per world: " + _set_text(c["episodes"] for c in cells.values())]
    if mixed:
        lines += ["", f"**Warning**: cells of {', '.join(mixed)} differ in steps or episodes."]
    lines += ["", *targets_markdown(targets(agg))]
    lines += learning_speed_markdown(speed) if speed else []
    lines += ["## Cells", ""]
    head = ["cell", "steps", "episodes"]
    head += [f"{m.upper()} {label}" for m in MISSIONS for _, label, _ in TABLE_METRICS]
    head += ["train s", "eval s", "commit"]
    lines += ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 2) + "---|"]
    for (algo, seed), c in sorted(
        cells.items(), key=lambda kv: (_algo_order(agg).index(kv[0][0]), kv[0][1])
    ):
        row = [cell_name(algo, seed), str(c["steps"]), str(c["episodes"])]
        for mission in MISSIONS:
            for metric, _, scale in TABLE_METRICS:
                row.append(_fmt(_num(c["results"].get(mission, {}).get(metric)), math.nan, scale))
        g = c.get("git", {})
        commit = (g.get("commit") or "?")[:10] + (" (dirty)" if g.get("dirty") else "")
        row += [str(c.get("train_wall_s")), str(c.get("eval_wall_s")), commit]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Missing cells", ""]
    lines += [f"- {m}" for m in missing] or ["none"]
    lines += ["", "## Figures", ""]
    for name, note in figures.items():
        lines.append(f"- `{name}`" + (f": {note}" if note else ""))
    return "\n".join(lines) + "\n"


def _set_text(values: Iterable[Any]) -> str:
    s = sorted(set(values))
    return ", ".join(f"{v:,}" for v in s) if s else "–"


def read_episodes(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns, success flags and the training step at each episode's end (``episodes.csv``)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return (
        np.array([float(r["return"]) for r in rows]),
        np.array([float(r["success"]) for r in rows]),
        np.array([int(r["step"]) for r in rows]),
    )


def _run_dir(cell: dict[str, Any], runs: Path) -> Path:
    recorded = Path(cell.get("run_dir", ""))
    if recorded.is_dir():
        return recorded
    return runs / cell_name(cell["algo"], int(cell["seed"]))


def fig7_curves(
    cells: dict[tuple[str, int], dict[str, Any]], runs: Path, out: Path, window: int
) -> dict[str, Any] | None:
    """Fig. 7: normalised smoothed training return and success ratio per episode.

    Returns are smoothed by a trailing ``window``-episode mean and min-max normalised over
    all runs together; the line is the mean over seeds, the band their min-max, both up to
    the shortest run of the algorithm. None when no run has an episode log.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for (algo, _), cell in sorted(cells.items()):
        path = _run_dir(cell, runs) / "episodes.csv"
        if not path.exists():
            continue
        ret, ok, _ = read_episodes(path)
        if len(ret):
            curves.setdefault(algo, []).append(
                (moving_average(ret, window), moving_average(ok, window))
            )
    if not curves:
        return None
    every = np.concatenate([r for runs_ in curves.values() for r, _ in runs_])
    lo, hi = float(every.min()), float(every.max())
    span = hi - lo if hi > lo else 1.0
    fig, (ax_r, ax_s) = plt.subplots(1, 2, figsize=(12, 4.5))
    summary: dict[str, Any] = {"window": window, "return_min": lo, "return_max": hi, "algos": {}}
    for k, algo in enumerate(_algo_order(curves)):
        length = min(len(r) for r, _ in curves[algo])
        x = np.arange(1, length + 1)
        colour = f"C{k}"
        for ax, idx in ((ax_r, 0), (ax_s, 1)):
            y = np.stack([c[idx][:length] for c in curves[algo]])
            if idx == 0:
                y = (y - lo) / span
            ax.plot(x, y.mean(axis=0), color=colour, lw=1.5, label=NAMES.get(algo, algo))
            ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=colour, alpha=0.2, lw=0)
        summary["algos"][algo] = {"runs": len(curves[algo]), "episodes_plotted": length}
    ax_r.set(xlabel="episode", ylabel="normalised average reward", ylim=(-0.02, 1.02))
    ax_s.set(xlabel="episode", ylabel=f"success ratio ({window}-episode mean)", ylim=(-0.02, 1.02))
    ax_r.set_title("(a) training reward")
    ax_s.set_title("(b) success ratio")
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle("Training curves: mean over seeds, band min-max")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return summary


def run_speed(ok: np.ndarray, steps: np.ndarray, window: int) -> dict[str, Any]:
    """One run's learning speed from its episode success flags.

    The success ratio is the trailing ``window``-episode mean, counted only once a full
    window exists. ``steps_to`` is the training step at which it first reaches each of
    ``SPEED_THRESHOLDS`` (None if never); ``largest_fall`` is its deepest drop below an
    earlier peak after first reaching the lowest threshold (how steady learning is).
    """
    ratio = moving_average(ok, window)[window - 1 :]
    at = steps[window - 1 :]
    out: dict[str, Any] = {"episodes": len(ok), "steps_to": {}, "largest_fall": None}
    out["final_success"] = float(ok[-window:].mean()) if len(ok) else None
    for th in SPEED_THRESHOLDS:
        hit = np.flatnonzero(ratio >= th)
        out["steps_to"][f"{th:g}"] = int(at[hit[0]]) if len(hit) else None
    first = np.flatnonzero(ratio >= SPEED_THRESHOLDS[0])
    if len(first):
        tail = ratio[first[0] :]
        out["largest_fall"] = float(np.max(np.maximum.accumulate(tail) - tail))
    return out


def learning_speed(
    cells: dict[tuple[str, int], dict[str, Any]], runs: Path, window: int
) -> dict[str, Any]:
    """Fig. 7's "faster and steadier" as numbers: ``run_speed`` per run, mean and CI per algo."""
    per: dict[str, dict[int, dict[str, Any]]] = {}
    for (algo, seed), cell in sorted(cells.items()):
        path = _run_dir(cell, runs) / "episodes.csv"
        if path.exists():
            _, ok, steps = read_episodes(path)
            if len(ok) >= window:
                per.setdefault(algo, {})[seed] = run_speed(ok, steps, window)
    out: dict[str, Any] = {"window": window, "algos": {}}
    for algo in _algo_order(per):
        runs_ = per[algo]
        agg: dict[str, Any] = {"runs": {str(s): r for s, r in runs_.items()}}
        for th in (f"{t:g}" for t in SPEED_THRESHOLDS):
            values = [r["steps_to"][th] for r in runs_.values()]
            mean, half, n = mean_ci(values)
            agg[f"steps_to_{th}"] = {"mean": mean, "half_width": half, "reached": n}
        for key in ("final_success", "largest_fall"):
            mean, half, n = mean_ci(r[key] for r in runs_.values())
            agg[key] = {"mean": mean, "half_width": half, "n": n}
        out["algos"][algo] = agg
    return out


def learning_speed_markdown(speed: dict[str, Any]) -> list[str]:
    """The learning-speed table; steps in thousands, rates in %."""
    if not speed["algos"]:
        return []
    w = speed["window"]
    ths = [f"{t:g}" for t in SPEED_THRESHOLDS]
    head = ["Algorithm", "runs"]
    head += [f"k steps to {100 * float(t):.0f} % success" for t in ths]
    head += [f"final success % (last {w})", "largest fall after 50 % (points)"]
    lines = [
        "## Learning speed (Fig. 7)",
        "",
        f"Success ratio over the last {w} training episodes (full windows only). Steps to a",
        "ratio: mean ± 95 % half-width over the runs that reached it, with how many did.",
        "",
        "| " + " | ".join(head) + " |",
        "|---|---:|" + "---:|" * (len(head) - 2),
    ]
    for algo, a in speed["algos"].items():
        n = len(a["runs"])
        row = [f"{NAMES.get(algo, algo)} (`{algo}`)", str(n)]
        for t in ths:
            v = a[f"steps_to_{t}"]
            row.append(f"{_fmt(v['mean'], v['half_width'], 1e-3)} ({v['reached']} of {n})")
        for key, scale in (("final_success", 100.0), ("largest_fall", 100.0)):
            v = a[key]
            row.append(_fmt(v["mean"], v["half_width"], scale))
        lines.append("| " + " | ".join(row) + " |")
    return lines + [""]


def fig8_paths(
    cells: dict[tuple[str, int], dict[str, Any]],
    runs: Path,
    out: Path,
    world_seed: int,
    policy_seed: int,
    mission: str = "e2",
) -> dict[str, Any] | None:
    """Fig. 8: each algorithm's ``policy_seed`` policy flown once on one world, paths overlaid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from agents.env import WORLD_SEEDS, SarEnv
    from agents.evaluate import run_episodes
    from agents.policy_io import load_policy
    from uav_sar_sim.layout import generate_layout
    from uav_sar_sim.mission import load_mission

    flown: dict[str, dict[str, Any]] = {}
    mission_path = None
    for algo in _algo_order({a for a, s in cells if s == policy_seed}):
        policy = _run_dir(cells[(algo, policy_seed)], runs) / "policy.pt"
        if not policy.exists():
            print(f"report: fig. 8 skips {algo}: no {policy}", file=sys.stderr)
            continue
        agent, _ = load_policy(policy)
        env = SarEnv(mission, ahp=False)
        try:
            res = run_episodes(env, agent, 1, seed_base=world_seed, record_paths=True)
            mission_path = env.info.path
            dt_s = 1.0 / env.info.control_hz
        finally:
            env.close()
        row = res["episodes"][0]
        flown[algo] = {
            "policy": str(policy),
            "outcome": row["outcome"],
            "reward": row["reward"],
            "path_length_m": row["path_length_m"],
            "steps": len(res["paths"][0]),
            "flight_time_s": len(res["paths"][0]) * dt_s,
            "_path": res["paths"][0],
        }
    if mission_path is None:
        return None
    layout = generate_layout(load_mission(mission_path), world_seed % WORLD_SEEDS)
    fig, ax = plt.subplots(figsize=(8, 8.4))
    xmin, xmax, ymin, ymax = layout.area
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, ec="0.4"))
    for x, y, r in layout.cylinders:
        ax.add_patch(Circle((x, y), r, color="0.6"))
    sx, sy = layout.survivor
    for ring in (2.0, 3.5, 20.0):
        ax.add_patch(Circle((sx, sy), ring, fill=False, ec="tab:blue", ls=":", lw=0.8))
    ax.plot(sx, sy, "o", color="tab:blue", ms=8, label="survivor (rings 2 / 3.5 / 20 m)")
    ax.plot(*layout.start, "s", color="red", ms=8, label="UAV start")
    ax.arrow(
        *layout.start, 6 * math.cos(layout.start_yaw), 6 * math.sin(layout.start_yaw),
        color="red", width=0.4,
    )  # fmt: skip
    for k, algo in enumerate(_algo_order(flown)):
        f = flown[algo]
        # NED (north, east) -> world ENU (x east, y north)
        uav = np.array([layout.start] + [(p[1], p[0]) for p, _ in f["_path"]])
        hum = np.array([(s[1], s[0]) for _, s in f["_path"] if all(map(math.isfinite, s[:2]))])
        colour = f"C{k}"
        label = (
            f"{NAMES.get(algo, algo)}: {f['outcome']}, {f['path_length_m']:.0f} m, "
            f"{f['flight_time_s']:.0f} s"
        )
        ax.plot(uav[:, 0], uav[:, 1], color=colour, lw=2, label=label)
        ax.plot(uav[-1, 0], uav[-1, 1], "o", color=colour, ms=5)
        if len(hum) > 1:
            ax.plot(hum[:, 0], hum[:, 1], color=colour, lw=1, ls="--", alpha=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(xmin - 5, xmax + 5)
    ax.set_ylim(ymin - 5, ymax + 5)
    ax.set(xlabel="east, m", ylabel="north, m")
    ax.set_title(
        f"{mission.upper()} world seed {world_seed}: seed-{policy_seed} policies (dashed: survivor)"
    )
    ax.legend(loc="upper left", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return {
        "mission": mission,
        "world_seed": world_seed,
        "policy_seed": policy_seed,
        "algos": {a: {k: v for k, v in f.items() if k != "_path"} for a, f in flown.items()},
    }


def cmd_report(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(args.threads)
    results, runs = Path(args.results), Path(args.runs)
    cells = load_cells(results)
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
    figures: dict[str, str | None] = {}
    fig7 = fig7_curves(cells, runs, results / "fig7_curves.png", args.window)
    figures["fig7_curves.png"] = (
        "training returns, min-max normalised over all runs; the AHP algorithms train on "
        "their AHP-weighted reward, the others on equal weights, so levels are not comparable"
        if fig7
        else "not drawn: no training logs found"
    )
    fig8 = fig8_paths(
        cells, runs, results / "fig8_paths_e2.png", args.fig8_seed, args.fig8_policy_seed
    )
    figures["fig8_paths_e2.png"] = (
        f"E2 world seed {args.fig8_seed}, seed-{args.fig8_policy_seed} policies"
        if fig8
        else f"not drawn: no seed-{args.fig8_policy_seed} policies"
    )
    results.mkdir(parents=True, exist_ok=True)
    speed = learning_speed(cells, runs, args.window)
    (results / "table3.md").write_text(table3_markdown(agg, cells, missing, figures, speed))
    write_json(
        results / "table3.json",
        {
            "meta": {
                "written": now(),
                "git": git_info(),
                "missions": list(MISSIONS),
                "seed_base": EVAL_SEED_BASE,
                "confidence": 0.95,
                "interval": "Student t half-width over seeds",
            },
            "aggregate": agg,
            "targets": targets(agg),
            "learning_speed": speed,
            "paper": PAPER_TABLE3,
            "cells": {cell_name(a, s): c for (a, s), c in sorted(cells.items())},
            "missing": missing,
            "fig7": fig7,
            "fig8": fig8,
        },
    )
    drawn = [name for name, ok in (("fig7_curves.png", fig7), ("fig8_paths_e2.png", fig8)) if ok]
    for name in ("table3.md", "table3.json", *drawn):
        print(f"wrote {results / name}")
    return 0


# -- profiles -------------------------------------------------------------------------------------
def cmd_profiles(args: argparse.Namespace) -> int:
    import torch

    from agents.config import missions_dir
    from agents.evaluate import evaluate
    from agents.policy_io import load_policy
    from uav_sar_sim.survivor import load_profiles

    torch.set_num_threads(args.threads)
    known = load_profiles(missions_dir() / "humans.toml")
    unknown = [p for p in args.profiles if p not in known]
    if unknown:
        raise ValueError(f"unknown profile(s) {', '.join(unknown)}; known: {', '.join(known)}")
    policy = Path(args.policy) if args.policy else Path(args.runs) / "ahp_td3_s0" / "policy.pt"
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
        )
        line = "  ".join(
            f"{m.upper()} success {100 * r['success_rate']:.1f} % "
            f"human failure {100 * r['human_failure_rate']:.1f} % "
            f"fled {100 * r['flee_rate']:.1f} %"
            for m, r in results[profile].items()
        )
        print(f"profile {profile}: {line} ({time.perf_counter() - t0:.1f} s)", flush=True)
    out = Path(args.results)
    meta = {
        "written": now(),
        "git": git_info(),
        "policy": _display_path(policy),
        "card": card,
        "episodes": args.episodes,
        "seed_base": EVAL_SEED_BASE,
        "missions": args.missions,
    }
    write_json(out / "drone_profiles.json", {"meta": meta, "results": results})
    (out / "drone_profiles.md").write_text(profiles_markdown(results, meta))
    print(f"wrote {out / 'drone_profiles.md'} and {out / 'drone_profiles.json'}")
    return 0


def profiles_markdown(results: dict[str, Any], meta: dict[str, Any]) -> str:
    """One row per profile: success, human-failure and collision rate, discomfort events."""
    missions = meta["missions"]
    cols = (
        ("success_rate", "success %", 100.0),
        ("human_failure_rate", "human failure %", 100.0),
        ("flee_rate", "fled %", 100.0),
        ("collision_rate", "collision %", 100.0),
        ("discomfort_events", "discomfort / episode", 1.0),
    )
    head = ["profile"] + [f"{m.upper()} {label}" for m in missions for _, label, _ in cols]
    card = meta["card"]
    lines = [
        "# Drone-design profiles",
        "",
        f"Policy `{meta['policy']}` ({card.get('algorithm', '?')} seed {card.get('seed', '?')}, "
        f"{card.get('steps', '?')} steps), {meta['episodes']} episodes per world on fixed seeds "
        f"from {meta['seed_base']:,}; written {meta['written']}. `survey` is the missions' default "
        "(the mean of the designs); A, B, C, D1, D2 are estimates from the survey's prose "
        "(`missions/humans.toml`); `paper` is the paper's printed 15 m/s threshold. "
        "Fled: episodes in which the survivor ran at least once.",
        "",
        "| " + " | ".join(head) + " |",
        "|---|" + "---:|" * (len(head) - 1),
    ]
    for profile, per in results.items():
        row = [profile]
        for m in missions:
            for key, _, scale in cols:
                row.append(f"{scale * per[m][key]:.{2 if scale == 1.0 else 1}f}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


# -- command line ---------------------------------------------------------------------------------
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


def _positive(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="reproduce.py",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = ap.add_subparsers(dest="command", required=True)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--runs", default=str(DEFAULT_RUNS), help="training run folders")
        p.add_argument("--results", default=str(DEFAULT_RESULTS), help="cells, tables, figures")
        p.add_argument("--threads", type=_positive, default=1, help="torch threads")

    r = sub.add_parser(
        "run",
        help="train and evaluate the (algorithm, seed) cells",
        description="Train and evaluate each cell (about an hour each here); a cell already "
        "written is skipped and an interrupted one resumes.",
        formatter_class=HelpFormatter,
    )
    common(r)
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
    r.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    r.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "report",
        help="table3.md/.json, fig7_curves.png, fig8_paths_e2.png",
        formatter_class=HelpFormatter,
    )
    common(p)
    p.add_argument("--algos", type=_names(ALGORITHMS), default=ALGORITHMS, help="expected cells")
    p.add_argument("--seeds", type=_seeds, default=(0, 1, 2), help="expected cells")
    p.add_argument("--steps", type=int, default=None, help="only cells of this many steps")
    p.add_argument("--episodes", type=int, default=None, help="only cells of this many episodes")
    p.add_argument("--window", type=_positive, default=50, help="Fig. 7 moving-average episodes")
    p.add_argument("--fig8-seed", type=int, default=EVAL_SEED_BASE, help="E2 world seed")
    p.add_argument("--fig8-policy-seed", type=int, default=0, help="training seed of the policies")
    p.set_defaults(func=cmd_report)

    d = sub.add_parser(
        "profiles",
        help="one policy under each drone-design profile",
        formatter_class=HelpFormatter,
    )
    common(d)
    d.add_argument("--policy", default=None, help="default: RUNS/ahp_td3_s0/policy.pt")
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


if __name__ == "__main__":
    raise SystemExit(main())
