"""How each survivor profile answers a UAV's approach speed: flee, discomfort, failure (JSON, PNG).

Straight approaches at constant speeds 2, 4, ..., 22 m/s toward the survivor, many
episode seeds each, for the survey-based default, the five drone designs and the
paper's printed single threshold (``uav_sar_sim.approach_probe``). The plot is drawn
like the paper's Fig. 6: the share of survivors who ran, per design, against speed,
with the survey's three speeds (5, 20, 50 km/h) marked. ``--sensitivity`` adds the
human-failure share of the survey profile at 4 and 13 m/s as each estimated parameter
moves (drift gain, flee-speed cap, calm time, range hysteresis); ``--scripted N`` flies
the real quadrotor's fast approach that brakes late (``uav_sar_sim.braking_approach``)
on N open-field E1 and E2 worlds at 15 and 4 m/s, paired by seed.

    python tools/human_response.py --seeds 500 --sensitivity --scripted 100 \\
        --out results/human_aware --write-results
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from agents.learn.failure_analysis import mcnemar_exact
from reproduction.plotting import save_figure
from reproduction.store import check_out
from sar_common.provenance import machine_info
from uav_sar_sim.mission import load_mission
from uav_sar_sim.probes.approach_probe import response_curve
from uav_sar_sim.probes.braking_approach import compare_worlds
from uav_sar_sim.survivor import DESIGN_NAMES, SURVEY_SPEEDS_MPS, HumanProfile, load_profiles

PROFILES = ("survey", *DESIGN_NAMES, "paper")
SPEEDS = [float(v) for v in range(2, 23, 2)]


def measure(seeds: int, start_m: float) -> dict[str, dict[str, list[float]]]:
    """Response curves of every profile over episode seeds 0 .. seeds - 1."""
    profiles = load_profiles()
    return {
        name: response_curve(profiles[name], SPEEDS, range(seeds), start_m=start_m)
        for name in PROFILES
    }


#: Each estimate of the survivor model and the values the sensitivity table tries.
SENSITIVITY: dict[str, list] = {
    "drift_gain": [0.15, 0.225, 0.3],
    "max_flee_speed_mps": [4.0, 5.0, 6.0],
    "calm_time_s": [(2.0, 8.0), (3.0, 12.0), (5.0, 20.0)],
    "flee_range_hysteresis_m": [0.0, 1.0, 3.0],
}
SENSITIVITY_SPEEDS = [4.0, 13.0]


def sensitivity(base: HumanProfile, seeds: int, start_m: float) -> list[dict]:
    """Human-failure share at 4 and 13 m/s as one estimate moves, the others at the survey's."""
    rows = []
    for field, values in SENSITIVITY.items():
        for value in values:
            p = dataclasses.replace(base, name=f"{field}={value}", **{field: value})
            c = response_curve(p, SENSITIVITY_SPEEDS, range(seeds), start_m=start_m)
            rows.append(
                {
                    "parameter": field,
                    "value": list(value) if isinstance(value, tuple) else value,
                    "survey_value": getattr(base, field) == value,
                    **{
                        f"human_failure_at_{v:g}_mps": f
                        for v, f in zip(SENSITIVITY_SPEEDS, c["human_failure"], strict=True)
                    },
                }
            )
    return rows


def scripted(episodes: int) -> dict:
    """The braking approach on open-field E1 and E2 at 15 and 4 m/s: outcome shares by world."""
    out = {}
    worlds = {}
    for name in ("e1", "e2"):
        m = load_mission(name)
        worlds[name] = dataclasses.replace(m, world=dataclasses.replace(m.world, cylinders=0))
    for speed in (15.0, 4.0):
        runs = compare_worlds(worlds, range(episodes), cruise_mps=speed)
        both = zip(runs["e1"], runs["e2"], strict=True)
        out[f"{speed:g}_mps"] = {
            **{
                name: {
                    "arrival": sum(r.outcome == "arrival" for r in res) / episodes,
                    "human_failure": sum(r.outcome == "human failure" for r in res) / episodes,
                    "fled": sum(r.fled for r in res) / episodes,
                    "mean_time_s": sum(r.time_s for r in res) / episodes,
                }
                for name, res in runs.items()
            },
        }
        pairs = [(a.outcome == "arrival", b.outcome == "arrival") for a, b in both]
        e1_only = sum(a and not b for a, b in pairs)
        e2_only = sum(b and not a for a, b in pairs)
        out[f"{speed:g}_mps"].update(
            arrived_in_e1_only=e1_only,
            arrived_in_e2_only=e2_only,
            mcnemar_exact_p=mcnemar_exact(e1_only, e2_only),
        )
    return out


def plot(curves: dict[str, dict[str, list[float]]], path: Path, seeds: int) -> None:
    """Fig. 6 of the paper, redrawn from the model: flee share per design against speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), sharex=True)
    styles = {"survey": ("k", "-", 2.5), "paper": ("0.5", ":", 2.0)}
    for name, c in curves.items():
        colour, line, width = styles.get(name, (None, "-", 1.6))
        label = {"survey": "survey (default)", "paper": "paper (15 m/s threshold)"}.get(
            name, f"drone {name}"
        )
        series = (
            [100 * x for x in c["flee"]],
            c["safe_radius_m"],
            [100 * x for x in c["human_failure"]],
        )
        for ax, ys in zip(axes, series, strict=True):
            ax.plot(c["speed_mps"], ys, line, color=colour, lw=width, marker="o", ms=3, label=label)
    titles = (
        "Survivors who ran (flee)",
        "Preferred distance: the survivor's safe radius",
        "Human-caused mission failure",
    )
    axes[1].axhline(3.5, color="0.5", lw=1, ls="--")
    axes[1].text(0.5, 3.47, "arrival radius 3.5 m", fontsize=8, color="0.4", va="top")
    axes[1].set_ylabel("safe radius at that speed (m)")
    for ax in (axes[0], axes[2]):
        ax.set_ylim(-2, 100)
        ax.set_ylabel(f"share of {seeds} approaches (%)")
    for ax, title in zip(axes, titles, strict=True):
        top = ax.get_ylim()[1]
        for v, tag in zip(SURVEY_SPEEDS_MPS, ("5 km/h", "20 km/h", "50 km/h"), strict=True):
            ax.axvline(v, color="0.85", lw=1, zorder=0)
            ax.text(v, top, tag, ha="center", va="bottom", fontsize=8, color="0.4")
        ax.set_title(title, fontsize=10, pad=14)
        ax.set_xlabel("UAV ground speed on a straight approach (m/s)")
        ax.set_xlim(0, 23)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left")
    fig.suptitle("Survivor response to approach speed, by drone design (model, after Fig. 6)")
    save_figure(fig, path, 110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--seeds", type=int, default=500, help="episode seeds per speed and profile")
    ap.add_argument("--start-m", type=float, default=40.0, help="start distance, m")
    ap.add_argument("--out", type=Path, default=Path("out/human_response"), help="output folder")
    ap.add_argument(
        "--write-results", action="store_true", help="allow --out inside results/ (shipped)"
    )
    ap.add_argument(
        "--sensitivity", action="store_true", help="add the table over the model's estimates"
    )
    ap.add_argument(
        "--scripted", type=int, default=0, help="episodes of the scripted braking approach"
    )
    args = ap.parse_args(argv)
    try:
        check_out(args.out, args.write_results)
    except ValueError as exc:
        ap.exit(2, f"human_response.py: {exc}\n")
    if args.seeds < 1:
        ap.error("--seeds must be at least 1")
    if not args.start_m > 20.0:
        ap.error("--start-m must be beyond the 20 m reaction range")
    curves = measure(args.seeds, args.start_m)
    extra: dict = {}
    if args.sensitivity:
        extra["sensitivity"] = sensitivity(load_profiles()["survey"], args.seeds, args.start_m)
    if args.scripted:
        extra["scripted_braking_approach"] = scripted(args.scripted)
    out = {
        "command": "python tools/human_response.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "machine": machine_info(),
        "seeds": args.seeds,
        "start_m": args.start_m,
        "stop_m": 3.5,
        "profiles": curves,
        **extra,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "human_response.json").write_text(json.dumps(out, indent=1) + "\n")
    plot(curves, args.out / "human_response.png", args.seeds)
    print(
        json.dumps(
            {k: v for k, v in out.items() if k not in ("profiles", "sensitivity")}
            | {name: {"flee": [round(x, 3) for x in c["flee"]]} for name, c in curves.items()}
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
