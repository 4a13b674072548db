"""Where the survivor lands: the share of episodes with it close to a cylinder, per mission (JSON).

Pure geometry from the missions' layout generator (no physics), over world seeds
0 .. N-1 for the training world and the evaluation seeds for E1-E3. The training
world places the survivor anywhere, as the paper does; E3 beside a cylinder.

    python tools/survivor_placement.py --seeds 5000
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from agents.learn.eval_seeds import EVAL_SEED_BASE
from uav_sar_sim.layout import generate_layout
from uav_sar_sim.mission import load_mission

MISSIONS = ("train", "e1", "e2", "e3")
WITHIN_M = (1.0, 2.0, 3.0, 6.0)


def clearances(mission: str, seeds: range) -> np.ndarray:
    """The survivor's distance to the nearest cylinder surface, one value per seed."""
    m = load_mission(mission)
    return np.array([(lay := generate_layout(m, s)).clearance(*lay.survivor) for s in seeds])


def summary(mission: str, seeds: range) -> dict[str, object]:
    c = clearances(mission, seeds)
    return {
        "seeds": f"{seeds.start}..{seeds.stop - 1}",
        "within_m": {f"{w:g}": round(float(np.mean(c < w)), 4) for w in WITHIN_M},
        "median_clearance_m": round(float(np.median(c)), 2),
        "min_clearance_m": round(float(c.min()), 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--seeds", type=int, default=5000, help="world seeds per mission")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error("--seeds must be at least 1")
    out = {}
    for mission in MISSIONS:
        base = 0 if mission == "train" else EVAL_SEED_BASE
        out[mission] = summary(mission, range(base, base + args.seeds))
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
