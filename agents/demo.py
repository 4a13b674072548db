"""``uav-sar-demo``: fly a trained policy over MAVLink, simulator and agent as two processes.

The simulator runs as a child process (``python -m uav_sar_sim --lockstep
--airborne --record OUT``) sending UDP to a loopback port; this process listens
there and flies the policy episode by episode, exactly as ``uav-sar-agent
evaluate --endpoint`` does. The simulator draws each episode's path (and a
video of the first ones) from its own state, so this side stays PyBullet-free.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from pathlib import Path
from typing import Any

from .evaluate import EVAL_SEED_BASE, format_table, outcome, run_episodes, write_results
from .mavlink_client import MavlinkError
from .sim_process import SimProcess

DEFAULT_POLICY = Path(__file__).resolve().parent / "policies" / "ahp_td3.pt"
READY_MARK = " vehicle, system "
"""Part of the line the simulator prints once its vehicle is up."""


class DemoError(Exception):
    """A problem the demo reports in one line and exits 2 for."""


def free_udp_port() -> int:
    """A UDP port on loopback that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _log_tail(path: Path, lines: int = 15) -> str:
    try:
        text = path.read_text(errors="replace").splitlines()
    except OSError:
        return "(no simulator log)"
    return "\n".join(text[-lines:]) or "(empty simulator log)"


def wait_ready(sim: SimProcess, log: Path, timeout_s: float) -> None:
    """Wait until the simulator reports its vehicle; DemoError if it exits or takes too long."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not sim.running():
            code = sim.proc.returncode if sim.proc is not None else None
            raise DemoError(
                f"the simulator exited with code {code} before it was ready; its log "
                f"({log}):\n{_log_tail(log)}"
            )
        try:
            if READY_MARK in log.read_text(errors="replace"):
                return
        except OSError:
            pass
        time.sleep(0.1)
    raise DemoError(
        f"the simulator was not ready within {timeout_s:g} s; its log ({log}):\n{_log_tail(log)}"
    )


def _load_agent(policy: Path):
    from .policy_io import load_policy

    if not policy.is_file():
        hint = " (the package ships none yet; pass --policy)" if policy == DEFAULT_POLICY else ""
        raise DemoError(f"no policy file at {policy}{hint}")
    try:
        agent, _ = load_policy(policy)
    except (ValueError, KeyError, OSError, RuntimeError) as exc:
        raise DemoError(f"cannot load policy {policy}: {exc}") from exc
    return agent


def _fly(args: argparse.Namespace, agent, endpoint: str) -> dict[str, Any]:
    from .env import SarEnv

    env = SarEnv(args.mission, endpoint=endpoint, ahp=False)
    try:
        n = int(env.observation_space.shape[0])
        if agent.obs_dim != n:
            raise DemoError(
                f"policy {args.policy} expects {agent.obs_dim} observations, "
                f"mission {args.mission} gives {n}"
            )
        return run_episodes(env, agent, args.episodes, args.seed_base)
    finally:
        env.close()


def run_demo(args: argparse.Namespace) -> int:
    """Start the simulator, fly the episodes, stop it, report; raises DemoError."""
    agent = _load_agent(Path(args.policy))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DemoError(f"cannot create {out}: {exc}") from exc
    port = args.port if args.port else free_udp_port()
    log = out / "sim.log"
    sim = SimProcess(
        port,
        mission=args.mission,
        seed=args.seed_base,
        lockstep=True,
        airborne=True,
        log_path=log,
        extra_args=(
            "--record",
            str(out),
            "--record-video",
            str(args.video_episodes),
            "--log-level",
            "INFO",
        ),
    )
    t0 = time.monotonic()
    started = time.time() - 1.0
    print(f"uav-sar-demo: simulator on udp 127.0.0.1:{port}, log {log}", flush=True)
    sim.start()
    try:
        wait_ready(sim, log, args.start_timeout)
        try:
            res = _fly(args, agent, sim.client_endpoint)
        except (MavlinkError, TimeoutError, OSError, ValueError) as exc:
            raise DemoError(f"flying over {sim.client_endpoint}: {exc}\n{_log_tail(log)}") from exc
    finally:
        code = sim.stop(timeout_s=15.0)
    wall = time.monotonic() - t0
    if code != 0:
        print(f"uav-sar-demo: warning: the simulator exited with code {code}", file=sys.stderr)
    rows = res.pop("episodes")
    results = {args.mission: res}
    print(format_table(results))
    for k, row in enumerate(rows):
        png = out / f"episode_{k:03d}.png"
        print(
            f"episode {k:03d} seed {row['seed']}: {outcome(row)}, reward {row['reward']:.2f}, "
            f"path {row['path_length_m']:.1f} m, {row['flight_time_s']:.1f} s -> "
            f"{png if _fresh(png, started) else 'no picture'}"
        )
    meta = {"policy": str(args.policy), "episodes": args.episodes, "seed_base": args.seed_base}
    write_results(results, out / "results.json", meta)
    written = sum(_fresh(out / f"episode_{k:03d}.png", started) for k in range(len(rows)))
    videos = [
        v
        for k in range(min(len(rows), args.video_episodes))
        for v in (out / f"episode_{k:03d}.mp4", out / f"episode_{k:03d}.avi")
        if _fresh(v, started)
    ]
    print(f"path pictures: {out}/episode_NNN.png ({written} of {len(rows)} written)")
    print("video: " + (", ".join(map(str, videos)) if videos else "none"))
    print(f"metrics: {out / 'results.json'}; wall time {wall:.1f} s")
    if written < len(rows):
        print(f"uav-sar-demo: warning: pictures missing, see {log}", file=sys.stderr)
    return 0


def _fresh(path: Path, since: float) -> bool:
    """The file exists and was written by this run (not left over from an earlier one)."""
    try:
        return path.stat().st_mtime >= since
    except OSError:
        return False


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uav-sar-demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=str(DEFAULT_POLICY), help="policy.pt (the shipped one)")
    p.add_argument("--mission", default="e2", help="mission to fly (e2)")
    p.add_argument("--episodes", type=int, default=3, help="episodes to fly (3)")
    p.add_argument(
        "--seed-base", type=int, default=EVAL_SEED_BASE, help=f"first world seed ({EVAL_SEED_BASE})"
    )
    p.add_argument("--out", default="out/demo", help="folder for pictures, video, log (out/demo)")
    p.add_argument("--port", type=int, default=0, help="loopback UDP port (0 = a free one)")
    p.add_argument("--video-episodes", type=int, default=1, help="episodes with a video (1)")
    p.add_argument(
        "--start-timeout", type=float, default=60.0, help="seconds to wait for the simulator (60)"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the demo; 2 with a one-line reason when it cannot."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be at least 1")
    if args.video_episodes < 0:
        parser.error("--video-episodes must be 0 or more")
    if not 0 <= args.port <= 65535:
        parser.error("--port must be in 0..65535")
    try:
        return run_demo(args)
    except DemoError as exc:
        print(f"uav-sar-demo: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("uav-sar-demo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
