"""``uav-sar-demo``: fly a trained policy over MAVLink, simulator and agent as two processes.

The simulator runs as a child process (``python -m uav_sar_sim --lockstep
--airborne --record OUT``) sending UDP to a loopback port; this process listens
there and flies the policy episode by episode, exactly as ``uav-sar-agent
evaluate --endpoint`` does. The simulator draws each episode's path (and a
video of the first ones and of the first arrival) from its own state, so this
side stays PyBullet-free. OUT is relative to the current directory and is
emptied of an earlier demo's files first; SIGINT or SIGTERM stop the simulator
before the demo exits.
"""

from __future__ import annotations

import argparse
import json
import re
import socket
import sys
import time
from pathlib import Path
from typing import Any

from agents.interrupt import Interrupted, signals_raise
from agents.learn.eval_seeds import EVAL_SEED_BASE
from agents.learn.evaluate import format_table, run_episodes, write_results
from agents.link.mavlink_client import MavlinkError
from agents.sim.sim_process import SimProcess
from sar_common.cli_help import HelpFormatter

DEFAULT_POLICY = Path(__file__).resolve().parent / "policies" / "ahp_td3.pt"
READY_MARK = " vehicle, system "
"""Part of the line the simulator prints once its vehicle is up."""
DEMO_FILES = re.compile(r"(episode|search)_\d{3}\.(png|webm|mp4|avi)|results\.json|sim\.log")
"""What the demo writes into its folder (and so may delete there before a new run)."""
VIDEO_SUFFIXES = (".webm", ".mp4", ".avi")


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
    from agents.learn.policy_io import card_periods, load_policy

    if not policy.is_file():
        hint = " (the package ships none yet; pass --policy)" if policy == DEFAULT_POLICY else ""
        raise DemoError(f"no policy file at {policy}{hint}")
    try:
        agent, card = load_policy(policy)
        periods = card_periods(card)
    except (ValueError, OSError) as exc:
        raise DemoError(str(exc)) from exc
    return agent, periods


def _fly(args: argparse.Namespace, agent, periods: int, endpoint: str) -> dict[str, Any]:
    from agents.env.sar_env import SarEnv

    env = SarEnv(args.mission, endpoint=endpoint, ahp=False, periods_per_step=periods)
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


def prepare_out(out: Path) -> None:
    """Create ``out``, or empty it of an earlier demo's files; DemoError if it holds others."""
    if out.exists() and not out.is_dir():
        raise DemoError(f"{out} is a file, not a folder; choose another --out")
    if out.is_dir():
        names = sorted(p.name for p in out.iterdir())
        foreign = [n for n in names if not DEMO_FILES.fullmatch(n)]
        if foreign:
            raise DemoError(
                f"{out} holds {foreign[0]!r}, which is not a demo file; choose a new or empty --out"
            )
        for name in names:
            (out / name).unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DemoError(f"cannot create {out}: {exc}") from exc


def _simulator(args: argparse.Namespace, out: Path, extra: list[str]) -> tuple[SimProcess, Path]:
    """The simulator child of a demo, recording into ``out``, and its log's path."""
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
            *extra,
            "--log-level",
            "INFO",
        ),
    )
    return sim, log


def run_search_demo(args: argparse.Namespace) -> int:
    """``--search``: the simulator as a process with its camera streaming over UDP; this side
    finds the survivor and flies the approach, filming the first mission as it saw it
    (map and camera, ``search_000.webm``) beside the simulator's own top-down record."""
    from .search.report import summarise
    from .search.runner import SearchRunner
    from .search.video import SearchVideo

    out = Path(args.out).expanduser().resolve()
    prepare_out(out)
    sim, log = _simulator(args, out, ["--video-port", str(free_udp_port())])
    t0 = time.monotonic()
    rows, written = [], []
    try:
        sim.start()
        print(f"uav-sar-demo: simulator (pid {sim.pid}) on udp 127.0.0.1:{sim.port}, log {log}")
        wait_ready(sim, log, args.start_timeout)
        try:
            runner = SearchRunner(
                args.mission, args.policy, sim.client_endpoint, say=lambda s: print(s, flush=True)
            )
            try:
                for k in range(args.episodes):
                    film = SearchVideo(out / f"search_{k:03d}", runner.info)
                    res = runner.episode(
                        args.seed_base + k, observer=film if k < args.video_episodes else None
                    )
                    path = film.close(res.outcome)
                    if path is not None:
                        written.append(path)
                    rows.append(res)
                    print(
                        f"mission {k:03d} seed {res.seed}: {res.outcome}, found "
                        f"{res.found} after {res.detection_time_s:.1f} s, mission "
                        f"{res.mission_time_s:.1f} s",
                        flush=True,
                    )
            finally:
                runner.close()
        except (MavlinkError, TimeoutError, OSError, ValueError) as exc:
            raise DemoError(f"flying over {sim.client_endpoint}: {exc}\n{_log_tail(log)}") from exc
    finally:
        sim.stop(timeout_s=15.0)
    summary = summarise(rows)
    doc = {"mission": args.mission, "summary": summary, "episodes": [r.as_dict() for r in rows]}
    (out / "results.json").write_text(json.dumps(doc, indent=1))
    print(json.dumps(summary))
    print("video: " + (", ".join(str(p) for p in written) or "none"))
    print(f"metrics: {out / 'results.json'}; wall time {time.monotonic() - t0:.1f} s")
    return 0


def run_demo(args: argparse.Namespace) -> int:
    """Start the simulator, fly the episodes, stop it, report; raises DemoError."""
    if args.search:
        return run_search_demo(args)
    agent, periods = _load_agent(Path(args.policy))
    out = Path(args.out).expanduser().resolve()
    prepare_out(out)
    sim, log = _simulator(args, out, [] if args.no_arrival_video else ["--record-arrival-video"])
    port = sim.port
    t0 = time.monotonic()
    try:
        sim.start()
        print(
            f"uav-sar-demo: simulator (pid {sim.pid}) on udp 127.0.0.1:{port}, log {log}",
            flush=True,
        )
        wait_ready(sim, log, args.start_timeout)
        try:
            res = _fly(args, agent, periods, sim.client_endpoint)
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
    videos = []
    for k, row in enumerate(rows):
        png = out / f"episode_{k:03d}.png"
        video = next((v for ext in VIDEO_SUFFIXES if (v := png.with_suffix(ext)).exists()), None)
        if video is not None:
            videos.append(f"{video} ({row['outcome']})")
        print(
            f"episode {k:03d} seed {row['seed']}: {row['outcome']}, reward {row['reward']:.2f}, "
            f"path {row['path_length_m']:.1f} m, {row['flight_time_s']:.1f} s -> "
            f"{png if png.exists() else 'no picture'}"
        )
    meta = {"policy": str(args.policy), "episodes": args.episodes, "seed_base": args.seed_base}
    write_results(results, out / "results.json", meta)
    written = sum((out / f"episode_{k:03d}.png").exists() for k in range(len(rows)))
    print(f"path pictures: {out}/episode_NNN.png ({written} of {len(rows)} written)")
    print("video: " + (", ".join(videos) if videos else "none"))
    print(f"metrics: {out / 'results.json'}; wall time {wall:.1f} s")
    if written < len(rows):
        print(f"uav-sar-demo: warning: pictures missing, see {log}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The options of ``uav-sar-demo``."""
    p = argparse.ArgumentParser(
        prog="uav-sar-demo", description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter
    )
    p.add_argument(
        "--policy", default=str(DEFAULT_POLICY), help="policy.pt or checkpoint.pt to fly"
    )
    p.add_argument(
        "--mission", default=None, help="mission to fly (name or TOML path; e2, s2 with --search)"
    )
    p.add_argument(
        "--search",
        action="store_true",
        help="a search mission: find the survivor with the camera, then approach; films the "
        "agent's map with the camera view and its detections (search_000.webm)",
    )
    p.add_argument("--episodes", type=int, default=3, help="episodes to fly")
    p.add_argument(
        "--seed-base",
        type=int,
        default=EVAL_SEED_BASE,
        help="world seed of the first episode (then +1 per episode)",
    )
    p.add_argument(
        "--out",
        default="out/demo",
        help="folder for pictures, videos, metrics and the simulator log, relative to the "
        "current directory; an earlier demo's files there are deleted first",
    )
    p.add_argument("--port", type=int, default=0, help="loopback UDP port (0: a free one)")
    p.add_argument(
        "--video-episodes", type=int, default=1, help="film the first this many episodes"
    )
    p.add_argument(
        "--no-arrival-video",
        action="store_true",
        help="do not also film the first arriving episode",
    )
    p.add_argument(
        "--start-timeout", type=float, default=60.0, help="seconds to wait for the simulator"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the demo; 2 with a one-line reason when it cannot."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.mission is None:
        args.mission = "s2" if args.search else "e2"
    for ok, problem in (
        (args.episodes >= 1, "--episodes must be at least 1"),
        (args.video_episodes >= 0, "--video-episodes must be 0 or more"),
        (0 <= args.port <= 65535, "--port must be in 0..65535"),
    ):
        if not ok:
            print(f"uav-sar-demo: {problem}", file=sys.stderr)
            return 2
    try:
        with signals_raise():
            return run_demo(args)
    except DemoError as exc:
        print(f"uav-sar-demo: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"uav-sar-demo: stopped by {exc.name}; the simulator is stopped", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("uav-sar-demo: interrupted; the simulator is stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
