"""Bring a grid's cells from the machine that trains them into the shipped results.

``run`` leaves each finished cell as ``OUT/cells/ALGO_sSEED.json`` and its training in
``RUNS/ALGO_sSEED/``, both outside the repository. ``collect`` copies what a clone
needs into the cells folder (the record, ``episodes.csv``, ``eval.csv`` and ``policy.pt``
under the cell's name), traces the policy's failure modes beside it
(``tools/failure_modes.py``'s file, once per policy), copies the logs of the cells still
training into ``in_training/`` with a table of where they stand, and rewrites the
tables of the cells folder's ``README.md`` between its markers, leaving the prose
around them as written. Run after each finished cell, and before a machine stops, it
leaves the repository holding everything the grid has produced that is small enough to
commit; the checkpoints (hundreds of MB each, the replay buffer) stay in RUNS.
"""

from __future__ import annotations

import csv
import filecmp
import hashlib
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from agents.learn.failure_analysis import paired_success
from agents.learn.stopping import StopRule
from sar_common.provenance import cpu_kind, machine_info

from .failures import trace_worlds
from .store import (
    MISSIONS,
    algo_order,
    cell_name,
    display_path,
    inside_results,
    md_table,
    read_json,
    run_dir,
    write_json,
    write_text,
)

BEGIN = "<!-- tables: tools/reproduce.py collect writes from here -->"
END = "<!-- tables end -->"
COPIED = (("episodes.csv", "episodes"), ("eval.csv", "eval"), ("policy.pt", "policy"))
WINDOW_STEPS = 100_000

FAILURE_NOTE = (
    "Steps per category is the share of an episode's steps in l1 / l2 / l3 / l4 (near the",
    'survivor or not, near a cylinder or not; docs/ENVIRONMENT.md). "At the limit" is the',
    "median distance to the survivor of the episodes that ran out of steps. The outcomes are",
    "those of each cell's own evaluation, episode for episode (the same seeds and code).",
)

Tracer = Callable[[Path, int], dict[str, Any]]


@dataclass(frozen=True)
class Folders:
    """Where ``collect`` reads (``runs``, ``records``) and writes (``cells``, ``in_training``)."""

    runs: Path
    records: Path
    cells: Path
    in_training: Path


def trace_policy(policy: Path, episodes: int) -> dict[str, Any]:
    """``tools/failure_modes.py``'s record of ``policy`` on E1-E3, with the command that
    writes the same traces."""
    result = trace_worlds(str(policy), list(MISSIONS), episodes)
    result["command"] = (
        f"python tools/failure_modes.py {display_path(policy)} --episodes {episodes}"
    )
    result["machine"] = machine_info()
    return result


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def finished_cells(records: Path) -> dict[str, dict[str, Any]]:
    """The evaluated cell records in ``records`` (``ALGO_sSEED.json`` with results), by name."""
    out = {}
    for path in sorted(records.glob("*_s*.json")):
        cell = read_json(path)
        if cell and cell.get("results") and "algo" in cell and "seed" in cell:
            out[cell_name(cell["algo"], int(cell["seed"]))] = cell
    return out


def _copy(src: Path, dst: Path, force: bool) -> bool:
    """Copy ``src`` to ``dst``; False when ``dst`` holds these bytes already. A different
    file at ``dst`` is kept unless ``force``: a shipped result is never overwritten quietly."""
    if dst.exists():
        if filecmp.cmp(src, dst, shallow=False):
            return False
        if not force:
            raise ValueError(f"{display_path(dst)} differs from {src}; --force replaces it")
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_suffix(dst.suffix + ".tmp")
    shutil.copyfile(src, tmp)
    tmp.replace(dst)
    return True


def collect_cell(
    name: str, cell: dict[str, Any], folders: Folders, trace: Tracer, episodes: int, force: bool
) -> list[str]:
    """Copy one finished cell into ``folders.cells`` and trace its policy; what was written."""
    src = run_dir(cell, folders.runs)
    missing = [f for f, _ in COPIED if not (src / f).exists()]
    if missing:
        raise ValueError(f"cell {name}: {src} lacks {', '.join(missing)}")
    written = []
    if _copy(folders.records / f"{name}.json", folders.cells / f"{name}.json", force):
        written.append(f"{name}.json")
    for filename, prefix in COPIED:
        ext = filename.rpartition(".")[2]
        if _copy(src / filename, folders.cells / f"{prefix}_{name}.{ext}", force):
            written.append(f"{prefix}_{name}.{ext}")
    policy = folders.cells / f"policy_{name}.pt"
    traces = folders.cells / f"failure_modes_{name}.json"
    old = read_json(traces)
    if old is None or old.get("policy_sha256") != _sha256(policy):
        record = trace(policy, episodes)
        record["policy_sha256"] = _sha256(policy)
        write_json(traces, record)
        written.append(traces.name)
    for prefix in ("episodes", "eval"):
        stale = folders.in_training / f"{prefix}_{name}.csv"
        if stale.exists():
            stale.unlink()
            written.append(f"-{display_path(stale)}")
    return written


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def training_state(episodes_csv: Path) -> dict[str, Any]:
    """Steps, episodes, success per 100k-step window (the plateau rule's windows, by
    ``StopRule.rate``) and the last 100 episodes of a log."""
    rows = _rows(episodes_csv)
    if not rows:
        return {"steps": 0, "episodes": 0, "windows": [], "last_100": None}
    rule = StopRule(max_steps=1)
    for r in rows:
        rule.add(int(r["step"]), float(r["success"]) > 0)
    steps = int(rows[-1]["step"])
    windows = (
        rule.rate(k * WINDOW_STEPS, (k + 1) * WINDOW_STEPS)
        for k in range(-(-steps // WINDOW_STEPS))
    )
    last = rows[-100:]
    return {
        "steps": steps,
        "episodes": len(rows),
        "windows": [w for w in windows if w is not None],
        "last_100": {
            "episodes": len(last),
            "success": sum(float(r["success"]) for r in last) / len(last),
            "human_failure": sum(float(r["human_failure"]) for r in last) / len(last),
        },
    }


def collect_training(name: str, run: Path, in_training: Path) -> dict[str, Any]:
    """Copy a training cell's logs into ``in_training`` (they change, so always) and
    return where it stands."""
    for filename, prefix in COPIED[:2]:
        if (run / filename).exists():
            in_training.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(run / filename, in_training / f"{prefix}_{name}.csv")
    return training_state(run / "episodes.csv")


def _pct(x: float | None) -> str:
    if x is None:
        return "–"
    return "0" if x == 0 else f"{100 * x:.1f} %"


def _stopped_by(card: dict[str, Any]) -> str:
    gain = card.get("train_success_gain_last_window")
    points = "" if gain is None else f"{100 * gain:+.2f} points"
    if card.get("stopped_by") == "plateau":
        return f"plateau ({points})" if points else "plateau"
    if card.get("stopped_by") == "episodes":
        still = f" (still {100 * gain:+.1f} points a window)" if gain is not None else ""
        return f"{card.get('episodes')} episodes{still}"
    return str(card.get("stopped_by", "steps"))


def _commit(cell: dict[str, Any]) -> str:
    git = cell.get("git") or {}
    short = f"`{(git.get('commit') or '?')[:7]}`"
    return short + (" (uncommitted changes)" if git.get("dirty") else "")


def _by_name(cells: dict[str, dict[str, Any]]) -> list[tuple[str, dict[str, Any]]]:
    """Cells by seed, then AHP-TD3, TD3, the two ablations and DDPG (others after)."""
    known = ["ahp_td3", "td3", "td3_ahp", "td3_ser", "ddpg"]
    rest = [a for a in algo_order({c["algo"] for c in cells.values()}) if a not in known]
    order = {a: k for k, a in enumerate(known + rest)}
    return sorted(cells.items(), key=lambda kv: (kv[1]["seed"], order[kv[1]["algo"]]))


def cells_tables(cells: dict[str, dict[str, Any]], cells_dir: Path) -> list[str]:
    """The Markdown tables of the cells folder: training, results, E2 against E1 and the
    failure modes of every cell whose traces lie beside it."""
    ordered = _by_name(cells)
    lines = md_table(
        [
            "cell",
            "trained on",
            "finished on",
            "stopped by",
            "steps",
            "episodes",
            "train wall",
            "eval wall",
        ],
        ["---", "---", "---", "---", "---:", "---:", "---:", "---:"],
        [
            [
                name,
                _commit(c),
                cpu_kind(c.get("machine")),
                _stopped_by(c["card"]),
                f"{c['card']['steps']:,}",
                str(c["card"]["episodes"]),
                f"{c['train_wall_s']:,.0f} s",
                f"{c['eval_wall_s']:.0f} s",
            ]
            for name, c in ordered
        ],
    )
    n = ordered[0][1]["episodes"]
    lines += ["", f"## Results, {n} episodes a world", ""]
    res = {n: c["results"] for n, c in ordered}
    lines += md_table(
        ["cell", "E1 success", "E2 success", "E3 success", "step limit E1 / E2 / E3",
         "collision E1 / E2 / E3", "human failure E2 / E3"],
        ["---", "---:", "---:", "---:", "---", "---", "---"],
        [
            [
                n,
                *(f"{100 * r[m]['success_rate']:.1f} %" for m in MISSIONS),
                " / ".join(f"{100 * r[m]['timeout_rate']:g}" for m in MISSIONS) + " %",
                " / ".join(f"{100 * r[m]['collision_rate']:g}" for m in MISSIONS) + " %",
                " / ".join(f"{100 * r[m]['human_failure_rate']:g}" for m in ("e2", "e3")) + " %",
            ]
            for n, r in res.items()
        ],
    )  # fmt: skip
    lines += [
        "",
        "E2 against E1, paired by episode seed (the same cylinders, start and survivor; exact",
        "McNemar over the discordant pairs):",
        "",
    ]
    lines += md_table(
        ["cell", "E1 success", "E2 success", "arrivals lost / gained on E2", "p"],
        ["---", "---:", "---:", "---", "---:"],
        [[name, *_e2_e1(c)] for name, c in ordered],
    )
    lines += [
        "",
        "The tests between algorithms (AHP-TD3 against TD3 and DDPG, the AHP x SER ablation) are",
        "in `../table3.md`.",
    ]
    traces = {name: read_json(cells_dir / f"failure_modes_{name}.json") for name, _ in ordered}
    traced = [(name, t) for name, t in traces.items() if t and "worlds" in t]
    if traced:
        per_world = traced[0][1]["episodes"]
        lines += [
            "",
            f"## Failure modes (`failure_modes_ALGO_sSEED.json`, {per_world} episodes a world)",
            "",
            *FAILURE_NOTE,
            "",
            *_failure_lines(traced),
        ]
    return lines


def _e2_e1(cell: dict[str, Any]) -> list[str]:
    ep = cell.get("eval_episodes") or {}
    if "e1" not in ep or "e2" not in ep:
        return ["–"] * 4

    def rows(m: str) -> list[dict[str, Any]]:
        return [
            {"seed": s, "outcome": o} for s, o in zip(ep[m]["seed"], ep[m]["outcome"], strict=True)
        ]

    t = paired_success(rows("e1"), rows("e2"))
    return [
        f"{100 * t['success_first']:.1f} %",
        f"{100 * t['success_second']:.1f} %",
        f"{t['only_first_succeeded']} / {t['only_second_succeeded']}",
        f"{t['mcnemar_exact_p']:.2g}",
    ]


def _failure_lines(traced: list[tuple[str, dict[str, Any]]]) -> list[str]:
    rows = []
    for name, t in traced:
        for m in MISSIONS:
            s = t["worlds"].get(m, {}).get("summary")
            if not s:
                continue
            share = s["outcome_share"]
            cat = s["step_share_per_category"]
            moved = s.get("survivor_moved_share") or 0
            drift = s.get("median_drift_if_moved_m")
            rows.append([
                name, m.upper(),
                *(_pct(share.get(k, 0.0)) for k in
                  ("arrival", "collision", "human failure", "step limit", "out of area")),
                _metres(s.get("median_closest_m")), _pct(s.get("never_within_20_m_share")),
                _metres(s.get("median_distance_at_step_limit_m"), 0),
                f"{s['mean_speed_mps']:.1f} m/s", f"{s['sign_flips_per_100_steps']:.0f}",
                "0" if not moved else f"{_pct(moved)} ({_metres(drift)})",
                " / ".join(f"{100 * cat[k]:.0f}" for k in ("l1", "l2", "l3", "l4")),
            ])  # fmt: skip
    return md_table(
        ["cell", "world", "arrival", "collision", "human failure", "step limit", "out of area",
         "median closest", "never within 20 m", "at the limit", "mean speed",
         "sign flips / 100 steps", "survivor moved (median drift)", "steps l1 / l2 / l3 / l4 %"],
        ["---", "---", *["---:"] * 10, "---", "---"],
        rows,
    )  # fmt: skip


def _metres(x: float | None, digits: int = 1) -> str:
    return "–" if x is None else f"{x:.{digits}f} m"


def training_table(states: dict[str, dict[str, Any]]) -> list[str]:
    """Where each cell still training stands: steps, episodes, success per window."""
    if not states:
        return ["No cell is training."]
    rows = []
    for name, s in states.items():
        w = s["windows"]
        shown = " / ".join(f"{100 * x:.1f}" for x in w) + " %" if w else "–"
        if w:
            shown += f" (to {s['steps'] // 1000}k)"
        last = s["last_100"]
        tail = (
            f"{100 * last['success']:.0f} % success, "
            f"{100 * last['human_failure']:.0f} % human failures"
            if last
            else "–"
        )
        rows.append([f"`{name}`", f"{s['steps']:,}", str(s["episodes"]), shown, tail])
    return md_table(
        ["cell", "steps", "episodes", "training success per 100k-step window", "last 100 episodes"],
        ["---", "---:", "---:", "---", "---"],
        rows,
    )


def splice(path: Path, tables: list[str]) -> str:
    """``path``'s text with the part between the markers replaced by ``tables``."""
    text = path.read_text()
    if BEGIN not in text or END not in text:
        raise ValueError(
            f"{display_path(path)} lacks the lines {BEGIN!r} and {END!r} between which "
            "collect writes its tables"
        )
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + BEGIN + "\n" + "\n".join(tables) + "\n\n" + END + tail


def collect(
    folders: Folders, episodes: int, force: bool, trace: Tracer = trace_policy
) -> dict[str, Any]:
    """Copy the finished cells and the logs of those in training; rewrite both READMEs'
    tables. Returns what was written and where the training cells stand."""
    finished = finished_cells(folders.records)
    written = {n: collect_cell(n, c, folders, trace, episodes, force) for n, c in finished.items()}
    shipped = finished_cells(folders.cells)
    training = {
        run.name: collect_training(run.name, run, folders.in_training)
        for run in sorted(folders.runs.glob("*_s*"))
        if run.name not in shipped and (run / "episodes.csv").exists()
    }
    readme = folders.cells / "README.md"
    if shipped and readme.exists():
        write_text(readme, splice(readme, cells_tables(shipped, folders.cells)))
    notes = folders.in_training / "README.md"
    if notes.exists():
        write_text(notes, splice(notes, training_table(training)))
    return {"written": written, "training": training}


def cmd_collect(args: Any) -> int:
    """``reproduce.py collect``: see the module's docstring."""
    cells = Path(args.cells)
    folders = Folders(
        runs=Path(args.runs).resolve(),
        records=Path(args.records),
        cells=cells,
        in_training=Path(args.in_training) if args.in_training else cells.parent / "in_training",
    )
    for p in (folders.cells, folders.in_training):
        if inside_results(p) and not args.write_results:
            raise ValueError(
                f"{display_path(p)} is in results/ (the shipped results); pass "
                "--write-results to write there"
            )
    if not folders.records.is_dir() and not folders.runs.is_dir():
        raise ValueError(
            f"neither cell records at {folders.records} (run's OUT/cells) nor run folders "
            f"at {folders.runs} (run's --runs)"
        )
    torch.set_num_threads(args.threads)
    result = collect(folders, args.failure_episodes, args.force)
    for name, files in result["written"].items():
        print(f"{name}: {', '.join(files) if files else 'up to date'}")
    for name, state in result["training"].items():
        print(f"{name}: training, {state['steps']:,} steps, {state['episodes']} episodes")
    if not result["written"] and not result["training"]:
        print("collect: no finished or training cells found", file=sys.stderr)
    return 0
