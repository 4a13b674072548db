"""Gradient updates per second: our TD3 (with and without SER), DDPG, and SB3's TD3, as JSON.

Configuration: missions/algorithms.toml [td3] (Table II: [400, 300] ReLU, batch 128), an
84-dimensional observation and a 2-dimensional action, as in the UAV environment. Each
implementation trains from a buffer pre-filled with random transitions (labels 0..3);
only the gradient updates are timed (`TD3Agent.update` with our buffer; SB3's
`TD3.train(gradient_steps=...)` with its own), after `--warmup` untimed updates. Variants
are interleaved round by round so that load from other processes falls on all of them
alike; the median over rounds is reported, for 1 and 2 torch threads. Rates are given
twice: by wall clock and by the thread's CPU time (on one torch thread all arithmetic runs
on the calling thread, so CPU time leaves out the time other processes held the core).

`ours_td3_ser_two_pass` is SER as it was computed before `TD3Agent.ser_one_pass` (a second
critic pass over the chosen rows and autograd), kept to compare within one run.

`flops` counts one update's floating-point operations from the layer sizes (see
`update_flops`) and divides them by the measured time; `peak` is a square fp32 `torch.mm`
on one thread, the most this core reaches through the same BLAS.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.learn.algorithm_config import load_algorithm_config
from agents.learn.td3 import TD3Agent
from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info

OBS_DIM, ACT_DIM = 84, 2


class _BoxEnv(gym.Env):
    """Placeholder env with the UAV environment's space sizes (SB3 needs one to build)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        super().reset(seed=seed)
        return np.zeros(OBS_DIM, np.float32), {}

    def step(self, action: np.ndarray) -> Any:
        return np.zeros(OBS_DIM, np.float32), 0.0, False, False, {}


def _data(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {
        "obs": rng.normal(size=(n, OBS_DIM)).astype(np.float32),
        "next_obs": rng.normal(size=(n, OBS_DIM)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, ACT_DIM)).astype(np.float32),
        "reward": rng.normal(size=n).astype(np.float32),
        "terminated": (rng.random(n) < 0.01).astype(np.float32),
        "label": rng.integers(0, 4, n),
    }


def ours(
    name: str,
    ser: bool,
    data: dict[str, np.ndarray],
    flush_denormal: bool = True,
    one_pass: bool = True,
) -> Callable[[int], None]:
    """A function doing n of our updates on a filled buffer.

    `flush_denormal=False` calls the update body without the flush-to-zero mode that
    `TD3Agent.update` sets, to show what that mode is worth; `one_pass=False` computes SER
    the two-pass way.
    """
    cfg = dataclasses.replace(load_algorithm_config(name), ser=ser)
    agent = TD3Agent(OBS_DIM, -np.ones(ACT_DIM), np.ones(ACT_DIM), cfg, seed=0)
    agent.ser_one_pass = agent.ser_one_pass and one_pass
    buffer = agent.make_buffer(seed=0)
    for i in range(len(data["reward"])):
        buffer.add(
            data["obs"][i],
            data["action"][i],
            float(data["reward"][i]),
            data["next_obs"][i],
            bool(data["terminated"][i]),
            int(data["label"][i]),
        )

    step = agent.update if flush_denormal else agent._update

    def run(n: int) -> None:
        for _ in range(n):
            step(buffer, 1)

    return run


def sb3(data: dict[str, np.ndarray]) -> Callable[[int], None]:
    """A function doing n of SB3's TD3 gradient steps on a filled buffer."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.logger import configure

    cfg = load_algorithm_config("td3")
    model = TD3(
        "MlpPolicy",
        _BoxEnv(),
        learning_rate=cfg.critic_lr,
        buffer_size=cfg.buffer_size,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        policy_delay=cfg.policy_update_frequency,
        target_policy_noise=cfg.policy_noise,
        target_noise_clip=cfg.noise_clip,
        policy_kwargs={"net_arch": list(cfg.hidden_sizes)},
        seed=0,
        device="cpu",
    )
    model.set_logger(configure(None, []))
    rb, n = model.replay_buffer, len(data["reward"])
    rb.observations[:n, 0] = data["obs"]
    rb.next_observations[:n, 0] = data["next_obs"]
    rb.actions[:n, 0] = data["action"]
    rb.rewards[:n, 0] = data["reward"]
    rb.dones[:n, 0] = data["terminated"]
    rb.pos = n

    def run(k: int) -> None:
        model.train(gradient_steps=k, batch_size=cfg.batch_size)

    return run


def _linear(rows: int, fan_in: int, fan_out: int, relu: bool) -> int:
    """FLOPs of one linear layer's forward pass: the matmul (2 per multiply-add), the bias,
    the activation."""
    return rows * fan_out * (2 * fan_in + 1 + int(relu))


def _mlp_flops(rows: int, sizes: list[int], weights: bool, inputs: bool) -> dict[str, int]:
    """Forward and backward FLOPs of an MLP with ReLU between layers: backward computes
    the weight and bias gradients (`weights`) and the gradient of each layer's input, that
    of the first layer only with `inputs` (the actor's objective needs dQ/da)."""
    fwd = bwd = 0
    for k, (i, o) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        relu = k < len(sizes) - 2
        fwd += _linear(rows, i, o, relu)
        if weights:
            bwd += rows * o * (2 * i + 1)
        if k > 0 or inputs:
            bwd += rows * o * 2 * i + (rows * i if k > 0 else 0)  # + ReLU's mask below it
    return {"forward": fwd, "backward": bwd}


def update_flops(
    obs_dim: int,
    action_dim: int,
    hidden: list[int],
    batch: int,
    n_critics: int,
    policy_delay: int,
    ser: bool,
    two_pass: bool = False,
) -> dict[str, float]:
    """FLOPs of one gradient update, averaged over `policy_delay` updates, by part.

    Matmuls count 2 FLOPs per multiply-add; bias, ReLU and its backward mask 1 per
    element; Adam 13 per parameter (two moments, bias corrections, sqrt, divide, step);
    the Polyak step 3 per parameter. Small elementwise work (the loss, the target's noise
    and clip, the batch gathers) is left out: below 0.1 % of the total.
    """
    actor_sizes = [obs_dim, *hidden, action_dim]
    critic_sizes = [obs_dim + action_dim, *hidden, 1]
    n_actor = sum(i * o + o for i, o in zip(actor_sizes[:-1], actor_sizes[1:], strict=True))
    n_critic = n_critics * sum(
        i * o + o for i, o in zip(critic_sizes[:-1], critic_sizes[1:], strict=True)
    )
    scored = 2 * batch if ser else batch  # rows whose TD target (and, with SER, Q) is computed
    target = (
        _mlp_flops(scored, actor_sizes, False, False)["forward"]
        + n_critics * _mlp_flops(scored, critic_sizes, False, False)["forward"]
    )
    critic_fb = _mlp_flops(batch, critic_sizes, True, False)
    critic = n_critics * (critic_fb["forward"] + critic_fb["backward"])
    if ser:
        # scoring E_s and E_r: the critics' forward over both; the chosen rows' regression
        # reuses it (one pass) or runs it again (two passes)
        critic += n_critics * _mlp_flops(scored, critic_sizes, False, False)["forward"]
        if not two_pass:
            critic -= n_critics * critic_fb["forward"]
    actor_fb = _mlp_flops(batch, actor_sizes, True, False)
    q1 = _mlp_flops(batch, critic_sizes, False, True)
    actor = sum(actor_fb.values()) + sum(q1.values())
    adam = 13 * (n_critic + n_actor / policy_delay)
    polyak = 3 * (n_critic + n_actor) / policy_delay
    parts = {
        "td_target": float(target),
        "critics": float(critic),
        "actor": actor / policy_delay,
        "adam": adam,
        "polyak": polyak,
    }
    parts["total"] = sum(parts.values())
    return parts


def peak_flops(size: int, rounds: int) -> dict[str, float]:
    """FLOP/s of a (size x size) fp32 `torch.mm` on the current thread count, by wall
    clock and by thread CPU time (medians over rounds)."""
    a, b = torch.rand(size, size), torch.rand(size, size)
    out = torch.empty(size, size)
    torch.mm(a, b, out=out)
    wall, cpu = [], []
    for _ in range(rounds):
        t0, c0 = time.perf_counter(), time.thread_time()
        torch.mm(a, b, out=out)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    flops = 2.0 * size**3
    return {
        "size": size,
        "wall_flop_per_s": flops / statistics.median(wall),
        "cpu_flop_per_s": flops / statistics.median(cpu),
    }


def timed_rate(run: Callable[[int], None], n: int, max_seconds: float) -> tuple[float, float]:
    """Updates per second of n updates by wall clock and by thread CPU time, in chunks of
    10, stopping early after max_seconds (with both cores busy elsewhere a multi-threaded
    update can stall for minutes)."""
    done, t0, c0 = 0, time.perf_counter(), time.thread_time()
    while done < n and time.perf_counter() - t0 < max_seconds:
        run(10)
        done += 10
    return done / (time.perf_counter() - t0), done / (time.thread_time() - c0)


def main() -> None:
    """Measure every variant for each thread count; print medians (and raw rates) as JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=HelpFormatter)
    ap.add_argument("--rounds", type=int, default=7, help="timed rounds (the median is reported)")
    ap.add_argument("--updates", type=int, default=200, help="updates per timed run")
    ap.add_argument("--transitions", type=int, default=20_000, help="pre-filled buffer size")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts")
    ap.add_argument("--max-seconds", type=float, default=10.0, help="cap on one timed run, s")
    ap.add_argument(
        "--warmup",
        type=int,
        default=1500,
        help="untimed updates first, so that timing sees sustained training (Adam moments "
        "of dead units reach the denormal range after ~1000 updates)",
    )
    ap.add_argument("--peak-size", type=int, default=1024, help="side of the peak matmul")
    ap.add_argument("--no-sb3", action="store_true", help="leave out Stable-Baselines3's TD3")
    args = ap.parse_args()

    data = _data(args.transitions)
    variants = {
        "ours_td3": ours("td3", False, data),
        "ours_td3_ser": ours("td3", True, data),
        "ours_td3_ser_two_pass": ours("td3", True, data, one_pass=False),
        "ours_ddpg": ours("ddpg", False, data),
        "ours_td3_no_flush_denormal": ours("td3", False, data, flush_denormal=False),
    }
    if not args.no_sb3:
        variants["sb3_td3"] = sb3(data)
    td3 = load_algorithm_config("td3")
    ddpg = load_algorithm_config("ddpg")
    shape = (OBS_DIM, ACT_DIM, list(td3.hidden_sizes), td3.batch_size)
    flops = {
        "ours_td3": update_flops(*shape, td3.n_critics, td3.policy_update_frequency, False),
        "ours_td3_ser": update_flops(*shape, td3.n_critics, td3.policy_update_frequency, True),
        "ours_td3_ser_two_pass": update_flops(
            *shape, td3.n_critics, td3.policy_update_frequency, True, two_pass=True
        ),
        "ours_ddpg": update_flops(*shape, ddpg.n_critics, ddpg.policy_update_frequency, False),
    }
    out: dict[str, Any] = {
        "obs_dim": OBS_DIM,
        "action_dim": ACT_DIM,
        "hidden": list(td3.hidden_sizes),
        "batch_size": td3.batch_size,
        "rounds": args.rounds,
        "updates_per_run": args.updates,
        "torch": torch.__version__,
        "cpu": platform.processor() or platform.machine(),
        "warmup_updates": args.warmup,
        "load_avg_start": os.getloadavg()[0],
        "median_updates_per_s": {},
        "median_updates_per_cpu_s": {},
        "raw_updates_per_s": {},
        "raw_updates_per_cpu_s": {},
        "flops_per_update": {k: {p: round(v) for p, v in f.items()} for k, f in flops.items()},
        "flops": {},
    }
    torch.set_num_threads(args.threads[0])
    for run in variants.values():
        run(args.warmup)
    for threads in args.threads:
        torch.set_num_threads(threads)
        wall: dict[str, list[float]] = {k: [] for k in variants}
        cpu: dict[str, list[float]] = {k: [] for k in variants}
        for run in variants.values():
            run(20)
        for _ in range(args.rounds):
            for name, run in variants.items():
                w, c = timed_rate(run, args.updates, args.max_seconds)
                wall[name].append(w)
                cpu[name].append(c)
        key = f"{threads}_thread" + ("s" if threads > 1 else "")
        med_wall = {k: statistics.median(v) for k, v in wall.items()}
        med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
        out["median_updates_per_s"][key] = {k: round(v, 1) for k, v in med_wall.items()}
        out["median_updates_per_cpu_s"][key] = {k: round(v, 1) for k, v in med_cpu.items()}
        out["raw_updates_per_s"][key] = {k: [round(x, 1) for x in v] for k, v in wall.items()}
        out["raw_updates_per_cpu_s"][key] = {k: [round(x, 1) for x in v] for k, v in cpu.items()}
        if threads == 1:
            out["ser_over_td3_1_thread"] = {
                "wall": round(med_wall["ours_td3_ser"] / med_wall["ours_td3"], 3),
                "cpu": round(med_cpu["ours_td3_ser"] / med_cpu["ours_td3"], 3),
                "two_pass_wall": round(med_wall["ours_td3_ser_two_pass"] / med_wall["ours_td3"], 3),
                "two_pass_cpu": round(med_cpu["ours_td3_ser_two_pass"] / med_cpu["ours_td3"], 3),
            }
            peak = peak_flops(args.peak_size, args.rounds)
            out["flops"]["peak_1_thread"] = {k: round(v) for k, v in peak.items()}
            for name, f in flops.items():
                wall_fs = f["total"] * med_wall[name]
                cpu_fs = f["total"] * med_cpu[name]
                out["flops"][name] = {
                    "wall_flop_per_s": round(wall_fs),
                    "cpu_flop_per_s": round(cpu_fs),
                    "of_peak_wall": round(wall_fs / peak["wall_flop_per_s"], 3),
                    "of_peak_cpu": round(cpu_fs / peak["cpu_flop_per_s"], 3),
                }
    out["load_avg_end"] = os.getloadavg()[0]
    out["machine"] = machine_info()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
