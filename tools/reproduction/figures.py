"""Fig. 7 (training curves) and Fig. 8 (the seed-0 policies' paths on one E2 world)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .plotting import save_figure
from .speed import read_episodes
from .stats import moving_average
from .store import NAMES, RunFiles, algo_order, display_path, portable_path

if TYPE_CHECKING:
    from uav_sar_sim.human_profile import HumanProfile


def fig7_curves(
    cells: dict[tuple[str, int], dict[str, Any]], files: RunFiles, out: Path, window: int
) -> dict[str, Any] | None:
    """Fig. 7: normalised smoothed training return and success ratio per episode.

    Returns are smoothed by a trailing ``window``-episode mean and min-max normalised over
    all runs together; the line is the mean over seeds, the band their min-max, both up to
    the shortest run of the algorithm (runs stop at their plateau, so later episodes have
    fewer seeds); each longer run goes on as a thin dashed line of its own to its last
    episode. None when no run has an episode log.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for (algo, _), cell in sorted(cells.items()):
        path = files.path(cell, "episodes.csv")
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
    for k, algo in enumerate(algo_order(curves)):
        length = min(len(r) for r, _ in curves[algo])
        x = np.arange(1, length + 1)
        colour = f"C{k}"
        for ax, idx in ((ax_r, 0), (ax_s, 1)):
            y = np.stack([c[idx][:length] for c in curves[algo]])
            if idx == 0:
                y = (y - lo) / span
            ax.plot(x, y.mean(axis=0), color=colour, lw=1.5, label=NAMES.get(algo, algo))
            ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=colour, alpha=0.2, lw=0)
            for run in curves[algo]:
                tail = run[idx][length - 1 :]
                if len(tail) > 1:
                    tail = (tail - lo) / span if idx == 0 else tail
                    ax.plot(
                        np.arange(length, length + len(tail)), tail, color=colour, lw=0.8, ls="--"
                    )
        summary["algos"][algo] = {
            "runs": len(curves[algo]),
            "episodes_plotted": length,
            "episodes_per_run": [len(r) for r, _ in curves[algo]],
        }
    ax_r.set(xlabel="episode", ylabel="normalised average reward", ylim=(-0.02, 1.02))
    ax_s.set(xlabel="episode", ylabel=f"success ratio ({window}-episode mean)", ylim=(-0.02, 1.02))
    ax_r.set_title("(a) training reward")
    ax_s.set_title("(b) success ratio")
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(
        "Training curves: mean over seeds, band min-max, to the shortest run; "
        "dashed: a longer run on its own"
    )
    save_figure(fig, out, 120)
    return summary


FIG8_RULE = (
    "the first E2 evaluation world in which the survivor fled from AHP-TD3 and AHP-TD3 still "
    "arrived"
)


def fig8_world(
    cells: dict[tuple[str, int], dict[str, Any]], policy_seed: int, mission: str = "e2"
) -> tuple[int, str] | None:
    """The world Fig. 8 shows by default, and why: the first evaluation world of ``mission``
    where the survivor fled from the ``policy_seed`` AHP-TD3 and it still arrived (the human
    model acted and the human-aware agent coped), else the first where it arrived. Read from
    the cell's evaluation episodes; None without them."""
    episodes = cells.get(("ahp_td3", policy_seed), {}).get("eval_episodes", {}).get(mission)
    if not episodes:
        return None
    fled_column = episodes.get("fled", [False] * len(episodes["seed"]))  # older records lack it
    rows = list(zip(episodes["seed"], episodes["success"], fled_column, strict=True))
    for seed, ok, fled in rows:
        if ok and fled:
            return int(seed), FIG8_RULE
    for seed, ok, _ in rows:
        if ok:
            return int(seed), "the first E2 evaluation world in which AHP-TD3 arrived"
    return None


def fig8_paths(
    cells: dict[tuple[str, int], dict[str, Any]],
    files: RunFiles,
    out: Path,
    world_seed: int,
    policy_seed: int,
    mission: str = "e2",
    why: str = "",
) -> dict[str, Any] | None:
    """Fig. 8: each algorithm's ``policy_seed`` policy flown once on one world, paths overlaid,
    with the survivor's comfort and failure rings (from the mission's survivor profile)
    around where they stood and a mark where each flight left them; ``why`` (how the world
    was chosen) goes under the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from agents.env.sar_env import WORLD_SEEDS, SarEnv
    from agents.learn.evaluate import run_episodes
    from agents.learn.policy_io import card_periods, load_policy
    from uav_sar_sim.layout import generate_layout
    from uav_sar_sim.mission import load_mission
    from uav_sar_sim.sim import mission_profile

    flown: dict[str, dict[str, Any]] = {}
    mission_path = None
    for algo in algo_order({a for a, s in cells if s == policy_seed}):
        policy = files.path(cells[(algo, policy_seed)], "policy.pt")
        if not policy.exists():
            print(f"report: fig. 8 skips {algo}: no {display_path(policy)}", file=sys.stderr)
            continue
        agent, card = load_policy(policy)
        env = SarEnv(mission, ahp=False, periods_per_step=card_periods(card))
        try:
            res = run_episodes(env, agent, 1, seed_base=world_seed, record_paths=True)
            mission_path = env.info.path
        finally:
            env.close()
        row = res["episodes"][0]
        flown[algo] = {
            "policy": portable_path(policy),
            "outcome": row["outcome"],
            "reward": row["reward"],
            "path_length_m": row["path_length_m"],
            "steps": len(res["paths"][0]),
            "flight_time_s": row["flight_time_s"],  # the steps' control periods, not steps
            "_path": res["paths"][0],
        }
    if mission_path is None:
        return None
    world = load_mission(mission_path)
    layout = generate_layout(world, world_seed % WORLD_SEEDS)
    rings = survivor_rings(mission_profile(world))
    fig, ax = plt.subplots(figsize=(8, 8.4))
    xmin, xmax, ymin, ymax = layout.area
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, ec="0.4"))
    for x, y, r in layout.cylinders:
        ax.add_patch(Circle((x, y), r, color="0.6"))
    sx, sy = layout.survivor
    for radius in rings:
        ax.add_patch(Circle((sx, sy), radius, fill=False, ec="tab:blue", ls=":", lw=0.8))
    names = " / ".join(f"{what} {r:g}" for r, what in rings.items())
    ax.plot(sx, sy, "o", color="tab:blue", ms=8, label=f"survivor (rings: {names} m)")
    ax.plot(*layout.start, "s", color="red", ms=8, label="UAV start")
    ax.arrow(
        *layout.start, 6 * math.cos(layout.start_yaw), 6 * math.sin(layout.start_yaw),
        color="red", width=0.4,
    )  # fmt: skip
    for k, algo in enumerate(algo_order(flown)):
        f = flown[algo]
        # NED (north, east) -> world ENU (x east, y north)
        uav = np.array([layout.start] + [(p[1], p[0]) for p, _ in f["_path"]])
        hum = np.array([(s[1], s[0]) for _, s in f["_path"] if all(map(math.isfinite, s[:2]))])
        colour = f"C{k}"
        drift = math.dist(hum[-1], (sx, sy)) if len(hum) else 0.0
        f["survivor_drift_m"] = round(drift, 2)
        label = (
            f"{NAMES.get(algo, algo)}: {f['outcome']}, {f['path_length_m']:.0f} m, "
            f"{f['flight_time_s']:.0f} s, survivor moved {drift:.0f} m"
        )
        ax.plot(uav[:, 0], uav[:, 1], color=colour, lw=2, label=label)
        ax.plot(uav[-1, 0], uav[-1, 1], "o", color=colour, ms=5)
        if len(hum) > 1:
            ax.plot(hum[:, 0], hum[:, 1], color=colour, lw=1, ls="--", alpha=0.8)
        if len(hum):
            ax.plot(*hum[-1], "X", color=colour, mec="k", mew=0.5, ms=8)
            f["survivor_end_m"] = [round(float(v), 2) for v in hum[-1]]
    ax.set_aspect("equal")
    ax.set_xlim(xmin - 5, xmax + 5)
    ax.set_ylim(ymin - 5, ymax + 5)
    ax.set(xlabel="east, m", ylabel="north, m")
    ax.set_title(
        f"{mission.upper()} world seed {world_seed}: seed-{policy_seed} policies "
        "(dashed: survivor, X: where they ended)" + (f"\n{why}" if why else ""),
        fontsize=10,
    )
    ax.legend(loc="upper left", fontsize=8, framealpha=0.85)
    save_figure(fig, out, 110)
    return {
        "mission": mission,
        "world_seed": world_seed,
        "policy_seed": policy_seed,
        "survivor_rings_m": {what: r for r, what in rings.items()},
        "algos": {a: {k: v for k, v in f.items() if k != "_path"} for a, f in flown.items()},
    }


def survivor_rings(profile: HumanProfile) -> dict[float, str]:
    """Fig. 8's rings around the survivor, radius to name: the unsafe and safe proximity
    (nominal: a profile with ``proximity_scale`` widens them with the UAV's speed) and the
    failure rules' ranges (drift, and a fast approach within); one name per radius."""
    rings: dict[float, list[str]] = {}
    for radius, what in (
        (profile.unsafe_proximity_m, "unsafe"),
        (profile.safe_proximity_m, "safe"),
        (profile.failure_drift_m, "drift limit"),
        (profile.failure_range_m, "fast-approach range"),
    ):
        rings.setdefault(radius, []).append(what)
    return {r: ", ".join(names) for r, names in sorted(rings.items())}
