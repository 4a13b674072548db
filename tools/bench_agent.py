"""Agent speed with the simulator in the loop, ours against Stable-Baselines3, as JSON.

- ``env_steps_per_s``: the gymnasium environment alone (in-memory MAVLink link,
  lockstep), random actions.
- ``train_steps_per_s``: whole training steps (act, environment step over MAVLink,
  store, one gradient update) once learning has started, for our TD3, our AHP-TD3
  (TD3 + SER: two batches scored per update) and SB3's TD3 at the same configuration
  (Table II: [400, 300], batch 128, one update per step) on the same environment.

Both trainers run the same number of steps after the same random warm-up; only the
steps after warm-up are timed. Variants alternate round by round so load from other
processes falls on all alike; medians over rounds are reported.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import statistics
import time

import numpy as np
import torch

from agents.env.sar_env import SarEnv
from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.rollout import Episode, StopRollout, Transition, rollout
from agents.learn.td3 import TD3Agent
from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info


def env_rate(env: SarEnv, steps: int) -> float:
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def ours_rate(env: SarEnv, algo: str, warmup: int, steps: int) -> float:
    cfg = load_algorithm_config(algo)
    agent = TD3Agent.from_spaces(env.observation_space, env.action_space, cfg, seed=0)
    buf = agent.make_buffer(seed=1)
    k = 0
    t0 = 0.0

    def act(obs: np.ndarray) -> np.ndarray:
        nonlocal t0
        if k == warmup:
            t0 = time.perf_counter()
        return agent.act(obs, explore=True) if k >= warmup else env.action_space.sample()

    def on_step(ep: Episode, t: Transition) -> None:
        nonlocal k
        buf.add(t.obs, t.action, t.reward, t.next_obs, t.terminated, t.label)
        if k >= warmup:
            agent.update(buf, t.next_label)
        k += 1
        if k >= warmup + steps:
            raise StopRollout

    rollout(env, act, itertools.chain([0], itertools.repeat(None)), on_step=on_step)
    return steps / (time.perf_counter() - t0)


def sb3_rate(env: SarEnv, warmup: int, steps: int) -> float:
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    cfg = load_algorithm_config("td3")

    class Clock(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == warmup:
                self.t0 = time.perf_counter()
            return True

    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=cfg.critic_lr,
        buffer_size=warmup + steps + 10,
        learning_starts=warmup,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        train_freq=1,
        gradient_steps=1,
        policy_delay=cfg.policy_update_frequency,
        target_policy_noise=cfg.policy_noise,
        target_noise_clip=cfg.noise_clip,
        action_noise=NormalActionNoise(np.zeros(2), cfg.exploration_noise * np.ones(2)),
        policy_kwargs={"net_arch": list(cfg.hidden_sizes)},
        seed=0,
        device="cpu",
        verbose=0,
    )
    clock = Clock()
    model.learn(total_timesteps=warmup + steps, callback=clock)
    return steps / (time.perf_counter() - clock.t0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("--rounds", type=int, default=3, help="timed rounds (the median is reported)")
    ap.add_argument("--steps", type=int, default=1500, help="timed training steps per run")
    ap.add_argument("--warmup", type=int, default=1000, help="untimed steps before timing")
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    env = SarEnv("train")
    rates: dict[str, list[float]] = {"env": [], "ours_td3": [], "ours_ahp_td3": [], "sb3_td3": []}
    for _ in range(args.rounds):
        rates["env"].append(env_rate(env, 3000))
        rates["ours_td3"].append(ours_rate(env, "td3", args.warmup, args.steps))
        rates["ours_ahp_td3"].append(ours_rate(env, "ahp_td3", args.warmup, args.steps))
        rates["sb3_td3"].append(sb3_rate(env, args.warmup, args.steps))
    env.close()
    med = {k: statistics.median(v) for k, v in rates.items()}
    out = {
        "threads": args.threads,
        "rounds": args.rounds,
        "timed_steps": args.steps,
        "env_steps_per_s": round(med["env"], 1),
        "train_steps_per_s": {k: round(v, 1) for k, v in med.items() if k != "env"},
        "raw": {k: [round(x, 1) for x in v] for k, v in rates.items()},
        "ours_td3_over_sb3": round(med["ours_td3"] / med["sb3_td3"], 2),
        "ours_ahp_td3_over_sb3": round(med["ours_ahp_td3"] / med["sb3_td3"], 2),
        "load_avg": os.getloadavg()[0],
        "torch": torch.__version__,
        "python": platform.python_version(),
    }
    out["machine"] = machine_info()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
