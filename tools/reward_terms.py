"""How much each reward term, and the AHP re-weighting, weighs in a policy's episodes (JSON).

Flies a policy on a mission under the equal-weight reward and, from the same steps,
recomputes the weighted objectives with the AHP table (each step's category picks its
weights). It says whether AHP weighting can change what the learner sees: if the
difference it makes to an episode's return is small next to how much returns vary
between episodes, the AHP and equal-weight rewards rank behaviours alike.

    python tools/reward_terms.py agents/policies/ahp_td3.pt --mission train --episodes 50
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from agents.env.ahp import load_ahp
from agents.env.reward import EQUAL_WEIGHTS
from agents.env.sar_env import SarEnv
from agents.learn.eval_seeds import EVAL_SEED_BASE
from agents.learn.policy_io import card_periods, load_policy
from agents.learn.rollout import Episode, Transition, fly_episodes, greedy
from sar_common.cli_help import HelpFormatter

OBJECTIVES = ("r_time", "r_energy", "r_obstacle", "r_human")


def episode_terms(policy: str, mission: str, episodes: int) -> dict[str, np.ndarray]:
    """Per episode: the sum of every reward term, and of the objectives under both weightings."""
    agent, card = load_policy(policy)
    table = load_ahp().table
    env = SarEnv(mission, ahp=False, periods_per_step=card_periods(card))
    reward = env.reward_fn
    keys = (*OBJECTIVES, "r_shaping", "r_terminal", "reward", "equal", "ahp", "steps")
    sums = {k: np.zeros(episodes) for k in keys}
    labels = np.zeros(4)

    def on_step(ep: Episode, step: Transition) -> None:
        k = ep.reset_seed - EVAL_SEED_BASE
        t = step.info["terms"]
        r = [t[name] for name in OBJECTIVES]
        for name in (*OBJECTIVES, "r_shaping", "r_terminal", "reward"):
            sums[name][k] += t[name]
        sums["equal"][k] += reward.weighted(EQUAL_WEIGHTS, r)
        sums["ahp"][k] += reward.weighted(table[step.next_label], r)
        sums["steps"][k] += 1
        labels[step.next_label] += 1

    try:
        fly_episodes(env, greedy(agent), range(EVAL_SEED_BASE, EVAL_SEED_BASE + episodes), on_step)
    finally:
        env.close()
    sums["label_share"] = labels / labels.sum()
    return sums


def summary(s: dict[str, np.ndarray]) -> dict[str, object]:
    """Means per episode, the AHP-minus-equal difference and its size next to the return spread."""
    diff = s["ahp"] - s["equal"]
    return_std = float(np.std(s["reward"], ddof=1)) if len(s["reward"]) > 1 else float("nan")
    mean_abs = {k: float(np.mean(np.abs(s[k]))) for k in ("equal", "r_shaping", "r_terminal")}
    total_abs = sum(mean_abs.values())
    return {
        "mean_steps": round(float(s["steps"].mean()), 1),
        "mean_per_episode": {
            k: round(float(s[k].mean()), 3)
            for k in (*OBJECTIVES, "equal", "ahp", "r_shaping", "r_terminal", "reward")
        },
        "share_of_abs_return": {k: round(v / total_abs, 3) for k, v in mean_abs.items()},
        "ahp_minus_equal": {
            "mean": round(float(diff.mean()), 3),
            "std": round(float(np.std(diff, ddof=1)), 3) if len(diff) > 1 else None,
            "max_abs": round(float(np.abs(diff).max()), 3),
        },
        "return_std": round(return_std, 3),
        "ahp_shift_over_return_std": round(float(np.std(diff, ddof=1)) / return_std, 4)
        if len(diff) > 1 and return_std > 0
        else None,
        "label_share": [round(float(x), 3) for x in s["label_share"]],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("policy", help="policy.pt or checkpoint.pt")
    ap.add_argument("--mission", default="train", help="mission (name or TOML path)")
    ap.add_argument("--episodes", type=int, default=50, help="episodes to fly")
    args = ap.parse_args(argv)
    if args.episodes < 2:
        ap.error("--episodes must be at least 2 (the spread of returns needs two)")
    s = episode_terms(args.policy, args.mission, args.episodes)
    out = {"policy": args.policy, "mission": args.mission, "episodes": args.episodes}
    print(json.dumps({**out, **summary(s)}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
