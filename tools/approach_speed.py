"""How fast a policy comes near the survivor: its peak speed within a range, per episode (JSON).

Within 20 m the survivor runs with a likelihood that grows with the UAV's speed (the
survey-based profiles; the paper's printed profile only from 15 m/s), so this says how
hard a policy presses the human model.

    python tools/approach_speed.py agents/policies/ahp_td3.pt --mission e2 --episodes 200
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from agents.env.sar_env import SarEnv
from agents.learn.eval_seeds import EVAL_SEED_BASE
from agents.learn.policy_io import card_periods, load_policy
from agents.learn.rollout import Episode, Transition, fly_episodes, greedy
from sar_common.cli_help import HelpFormatter


def peak_speeds(policy: str, mission: str, episodes: int, range_m: float) -> np.ndarray:
    """Each episode's highest horizontal speed (m/s) while within ``range_m`` of the survivor."""
    agent, card = load_policy(policy)
    env = SarEnv(mission, ahp=False, periods_per_step=card_periods(card))
    vmax = env.info.max_speed_mps
    peaks: list[float] = []

    def on_step(ep: Episode, t: Transition) -> None:
        if ep.length == 1:
            peaks.append(0.0)
        if t.info["survivor_distance_m"] < range_m:
            peaks[-1] = max(peaks[-1], float(np.hypot(t.next_obs[2], t.next_obs[3])) * vmax)

    try:
        fly_episodes(env, greedy(agent), range(EVAL_SEED_BASE, EVAL_SEED_BASE + episodes), on_step)
    finally:
        env.close()
    return np.array(peaks)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("policy", help="policy.pt or checkpoint.pt")
    ap.add_argument("--mission", default="e2", help="mission (name or TOML path)")
    ap.add_argument("--episodes", type=int, default=200, help="episodes on seeds from 1,000,000")
    ap.add_argument(
        "--range-m", type=float, default=20.0, help="survivor distance within which speed counts, m"
    )
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.range_m <= 0.0:
        ap.error("--episodes must be at least 1 and --range-m positive")
    p = peak_speeds(args.policy, args.mission, args.episodes, args.range_m)
    print(
        json.dumps(
            {
                "policy": args.policy,
                "mission": args.mission,
                "episodes": args.episodes,
                "range_m": args.range_m,
                "median_peak_mps": round(float(np.median(p)), 2),
                "p95_peak_mps": round(float(np.percentile(p, 95)), 2),
                "max_peak_mps": round(float(p.max()), 2),
                "share_above_14_mps": float(np.mean(p > 14.0)),
                "share_above_15_mps": float(np.mean(p > 15.0)),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
