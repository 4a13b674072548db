"""Reference check of our TD3 against Stable-Baselines3's TD3 on gymnasium's Pendulum-v1.

Both train with Table II's hyperparameters (missions/algorithms.toml [td3]: [400, 300] ReLU
networks, actor/critic lr 1e-4/1e-3, batch 128, gamma 0.99, tau 0.005, policy noise 0.2
clipped at 0.5, exploration noise 0.1, policy delay 2, 1000 random steps first, one
gradient step per environment step) on the same seeds. Every `--eval-every` steps the
deterministic policy is evaluated over 10 episodes on fixed evaluation seeds. Writes
curves.csv, curves.png and summary.json to --out (default out/pendulum; the shipped
results/pendulum/ only with --write-results) and prints the summary as JSON.
Wall times are training only (evaluation time subtracted).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.rollout import Episode, Transition, fly_episodes
from agents.learn.td3 import TD3Agent
from agents.learn.td3_gym import evaluate_gym, train_gym
from reproduction.store import check_out
from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "Pendulum-v1"
EVAL_SEED = 10_000


def evaluate_policy(env: gym.Env, policy: Any, episodes: int) -> float:
    """Mean return of `policy(obs) -> action` over `episodes` episodes on fixed seeds."""
    total = 0.0

    def on_step(ep: Episode, t: Transition) -> None:
        nonlocal total
        total += float(t.reward)

    fly_episodes(env, policy, range(EVAL_SEED, EVAL_SEED + episodes), on_step)
    return total / episodes


def run_ours(seed: int, steps: int, eval_every: int, episodes: int) -> list[dict]:
    """Train our TD3; return the evaluation rows."""
    cfg = load_algorithm_config("td3")
    env, eval_env = gym.make(ENV_ID), gym.make(ENV_ID)
    env.action_space.seed(seed)
    agent = TD3Agent.from_spaces(env.observation_space, env.action_space, cfg, seed=seed)
    buffer = agent.make_buffer(seed=seed)
    rows: list[dict] = []
    eval_time = 0.0
    t0 = time.perf_counter()

    def record(step: int) -> None:
        nonlocal eval_time
        if step % eval_every:
            return
        te = time.perf_counter()
        ret = evaluate_gym(eval_env, agent, episodes, EVAL_SEED)
        eval_time += time.perf_counter() - te
        wall = time.perf_counter() - t0 - eval_time
        rows.append(
            {"algo": "ours", "seed": seed, "step": step, "mean_return": ret, "wall_s": wall}
        )

    record(0)
    train_gym(env, agent, buffer, steps, seed=seed, callback=record)
    return rows


def run_sb3(seed: int, steps: int, eval_every: int, episodes: int) -> list[dict]:
    """Train SB3's TD3 with the same hyperparameters; return the evaluation rows."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    cfg = load_algorithm_config("td3")

    class TD3TwoRates(TD3):
        """SB3 uses one learning rate for actor and critic; Table II has two."""

        def _update_learning_rate(self, optimizers: Any) -> None:
            for opt, lr in zip(optimizers, (cfg.actor_lr, cfg.critic_lr), strict=True):
                for group in opt.param_groups:
                    group["lr"] = lr

    env, eval_env = gym.make(ENV_ID), gym.make(ENV_ID)
    n_act = env.action_space.shape[0]
    model = TD3TwoRates(
        "MlpPolicy",
        env,
        learning_rate=cfg.critic_lr,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        train_freq=1,
        gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(n_act), cfg.exploration_noise * np.ones(n_act)),
        policy_delay=cfg.policy_update_frequency,
        target_policy_noise=cfg.policy_noise,
        target_noise_clip=cfg.noise_clip,
        policy_kwargs={"net_arch": list(cfg.hidden_sizes)},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    rows: list[dict] = []
    clock = {"eval": 0.0, "t0": time.perf_counter()}

    def record(step: int) -> None:
        te = time.perf_counter()
        ret = evaluate_policy(eval_env, lambda o: model.predict(o, deterministic=True)[0], episodes)
        clock["eval"] += time.perf_counter() - te
        wall = time.perf_counter() - clock["t0"] - clock["eval"]
        rows.append({"algo": "sb3", "seed": seed, "step": step, "mean_return": ret, "wall_s": wall})

    class Every(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                record(self.num_timesteps)
            return True

    record(0)
    model.learn(total_timesteps=steps, callback=Every())
    return rows


def random_return(episodes: int) -> float:
    """Mean return of uniform random actions, the floor to beat."""
    env = gym.make(ENV_ID)
    env.action_space.seed(0)
    return evaluate_policy(env, lambda _o: env.action_space.sample(), episodes)


def plot(rows: list[dict], path: Path) -> None:
    """Mean evaluation return against steps, one line per implementation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for algo, label in (("ours", "ours (agents.learn.td3)"), ("sb3", "Stable-Baselines3 TD3")):
        steps = sorted({r["step"] for r in rows if r["algo"] == algo})
        means = [
            statistics.mean(r["mean_return"] for r in rows if r["algo"] == algo and r["step"] == s)
            for s in steps
        ]
        ax.plot(steps, means, marker="o", label=label)
    ax.axhline(-200, color="grey", ls="--", lw=1, label="-200")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean return, 10 evaluation episodes")
    ax.set_title(f"TD3 on {ENV_ID}, Table II hyperparameters")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    """Run both implementations on every seed, write the files, print the summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds")
    ap.add_argument("--steps", type=int, default=20_000, help="training steps per seed")
    ap.add_argument("--eval-every", type=int, default=2_000, help="steps between evaluations")
    ap.add_argument("--episodes", type=int, default=10, help="episodes per evaluation")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for both")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "pendulum", help="output folder")
    ap.add_argument(
        "--write-results", action="store_true", help="allow --out inside results/ (shipped)"
    )
    args = ap.parse_args()
    try:
        check_out(args.out, args.write_results)
    except ValueError as exc:
        ap.exit(2, f"check_pendulum.py: {exc}\n")
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)

    rows: list[dict] = []
    for seed in args.seeds:
        rows += run_ours(seed, args.steps, args.eval_every, args.episodes)
        rows += run_sb3(seed, args.steps, args.eval_every, args.episodes)

    with open(args.out / "curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["algo", "seed", "step", "mean_return", "wall_s"])
        w.writeheader()
        w.writerows(
            {**r, "mean_return": round(r["mean_return"], 2), "wall_s": round(r["wall_s"], 2)}
            for r in rows
        )
    plot(rows, args.out / "curves.png")

    summary: dict[str, Any] = {
        "env": ENV_ID,
        "steps": args.steps,
        "seeds": args.seeds,
        "eval_episodes": args.episodes,
        "threads": args.threads,
        "random_policy_return": round(random_return(args.episodes), 1),
    }
    for algo in ("ours", "sb3"):
        final = [r for r in rows if r["algo"] == algo and r["step"] == args.steps]
        summary[algo] = {
            "final_mean_return": round(statistics.mean(r["mean_return"] for r in final), 1),
            "final_per_seed": [round(r["mean_return"], 1) for r in final],
            "train_wall_s": round(statistics.mean(r["wall_s"] for r in final), 1),
            "steps_per_s": round(args.steps / statistics.mean(r["wall_s"] for r in final), 1),
        }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    summary["machine"] = machine_info()
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
