"""``uav-sar-sim`` / ``python -m uav_sar_sim``: run the simulator as a MAVLink vehicle."""

from __future__ import annotations

import argparse
import dataclasses
import errno
import logging
import signal
import sys
import tempfile
import threading
from pathlib import Path

from sar_common.cli_help import HelpFormatter

from ..mission import HomeConfig, Mission, load_mission
from ..recorder import EpisodeRecorder
from ..sim import Simulator
from .camera_component import UdpVideoSink
from .flavour import FLAVOURS
from .link import UdpLink, parse_endpoint
from .runner import run
from .vehicle import Vehicle
from .vehicle_config import load_vehicle_config
from .video_framing import FRAMINGS, framing_for, write_sdp

logger = logging.getLogger("uav_sar_sim.mavlink")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="uav-sar-sim",
        description="Run the PyBullet quadrotor world as a PX4-like (or ArduCopter-like) "
        "MAVLink vehicle. Runs until SIGINT or SIGTERM.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--mission", default="train", help="mission name or TOML path")
    p.add_argument("--seed", type=int, default=0, help="world seed of the first episode")
    p.add_argument(
        "--home",
        type=parse_home,
        default=None,
        metavar="LAT,LON,ALT",
        help="anchor the mission's world here instead of its [home] (degrees, metres AMSL), "
        "as PX4 SITL's PX4_HOME_LAT/LON/ALT; 47.397742,8.545594,488 is PX4 SITL's own, "
        "where MAVSDK's examples put their waypoints",
    )
    clock = p.add_mutually_exclusive_group()
    clock.add_argument(
        "--lockstep",
        dest="lockstep",
        action="store_true",
        help="advance one control period per setpoint (or world-control STEP)",
    )
    clock.add_argument(
        "--realtime",
        dest="lockstep",
        action="store_false",
        help="run at wall-clock rate like a real vehicle (the default clock)",
    )
    p.set_defaults(lockstep=False)
    p.add_argument(
        "--mavlink",
        default=None,
        metavar="ENDPOINT",
        help="udpout:HOST:PORT (send there, take commands on --local-port) or "
        "udpin:HOST:PORT (listen, answer the sender); default from missions/vehicle.toml "
        "(udpout:127.0.0.1:14540)",
    )
    p.add_argument(
        "--local-port",
        type=int,
        default=None,
        help="udpout: the UDP port it sends from and listens on (default from "
        "missions/vehicle.toml: 14580; 0 = any free port)",
    )
    p.add_argument(
        "--gcs",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="one more link with its own telemetry streams, e.g. a ground station: "
        "udpout:127.0.0.1:14550 (sent from any free port) or udpin:0.0.0.0:14550; repeatable",
    )
    p.add_argument(
        "--autopilot", choices=sorted(FLAVOURS), default="px4", help="which autopilot to present"
    )
    p.add_argument(
        "--sysid", type=int, default=None, help="MAVLink system id (default from the config: 1)"
    )
    p.add_argument("--airborne", action="store_true", help="start armed, hovering at 10 m")
    p.add_argument(
        "--no-world-control",
        action="store_true",
        help="no simulator-only world-control component (no reset, pause, step, events on "
        "the wire), as a real autopilot; events go to the log",
    )
    p.add_argument(
        "--no-survivor-target",
        action="store_true",
        help="do not publish the survivor as FOLLOW_TARGET (the operator gives its position)",
    )
    p.add_argument(
        "--no-obstacle-distance",
        action="store_true",
        help="a vehicle without a 360-degree range sensor: no OBSTACLE_DISTANCE stream",
    )
    p.add_argument(
        "--video-port",
        type=int,
        default=5600,
        help="UDP port the camera's JPEG frames go to, on the MAVLink peer's host (a mission "
        "with a [camera]; announced in VIDEO_STREAM_INFORMATION); 0 = no video link",
    )
    p.add_argument(
        "--video",
        choices=FRAMINGS,
        default="sarv",
        help="the video link's format: sarv = this project's JPEG datagrams (udp-jpeg://), "
        "rtp = RTP/JPEG (RFC 2435, udp://) that ffplay, GStreamer and OpenCV open from the "
        "SDP file",
    )
    p.add_argument(
        "--video-sdp",
        default=None,
        metavar="PATH",
        help="with --video rtp: write the stream's SDP file here (default: "
        "uav-sar-sim-PORT.sdp in the temporary folder)",
    )
    p.add_argument("--config", default=None, help="vehicle TOML (default: missions/vehicle.toml)")
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI")
    p.add_argument(
        "--record",
        default=None,
        metavar="DIR",
        help="write DIR/episode_NNN.png (top-down path) when each episode ends",
    )
    p.add_argument(
        "--record-video",
        type=int,
        default=1,
        metavar="N",
        help="with --record: also a video DIR/episode_NNN.webm (or .mp4) of the first N episodes",
    )
    p.add_argument(
        "--record-arrival-video",
        action="store_true",
        help="with --record: also film later episodes until one arrives, and keep that video",
    )
    p.add_argument(
        "--log-level",
        default="INFO",
        choices=["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"],
        help="log messages of this level and above to stderr",
    )
    return p


def parse_home(text: str) -> HomeConfig:
    """``LAT,LON,ALT`` for ``--home``, in the ranges a mission's [home] allows."""
    parts = text.split(",")
    try:
        lat, lon, alt = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected LAT,LON,ALT (three numbers, degrees and metres AMSL)"
        ) from None
    for name, value, lo, hi in (
        ("LAT", lat, -90, 90),
        ("LON", lon, -180, 180),
        ("ALT", alt, -500, 9000),
    ):
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: {name} {value:g} not in [{lo}, {hi}]")
    return HomeConfig(lat_deg=lat, lon_deg=lon, alt_m=alt)


def start_mission(name: str, home: HomeConfig | None) -> Mission | str:
    """The mission to start with: its name, or loaded and re-anchored at ``home``."""
    if home is None:
        return name
    return dataclasses.replace(load_mission(name), home=home)


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, start the vehicle, run until SIGINT/SIGTERM; 0 on a clean stop."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.record_video < 0:
        parser.error("--record-video must be 0 or more")
    if args.video_sdp is not None and args.video != "rtp":
        parser.error("--video-sdp goes with --video rtp")
    logging.basicConfig(
        level=getattr(logging, args.log_level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        cfg = load_vehicle_config(args.config)
        if args.sysid is not None:
            cfg = cfg.with_system_id(args.sysid)
        endpoint = args.mavlink or cfg.endpoint
        for spec in (endpoint, *args.gcs):
            parse_endpoint(spec)
    except ValueError as exc:
        print(f"uav-sar-sim: {exc}", file=sys.stderr)
        return 2
    local_port = cfg.udpout_local_port if args.local_port is None else args.local_port
    stop = threading.Event()

    stopped_by: list[str] = []

    def on_signal(signum, frame) -> None:
        stopped_by.append(signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    try:
        link = UdpLink(endpoint, local_port)
    except OSError as exc:
        print(f"uav-sar-sim: {_bind_problem(endpoint, local_port, exc)}", file=sys.stderr)
        return 2
    extra: list[UdpLink] = []
    for spec in args.gcs:
        try:
            extra.append(UdpLink(spec, 0))
        except OSError as exc:
            for opened in (link, *extra):
                opened.close()
            print(f"uav-sar-sim: {_bind_problem(spec, 0, exc)}", file=sys.stderr)
            return 2
    recorder = None
    video = None
    sdp_path = None
    try:
        if args.video_port:
            kind, host, _ = parse_endpoint(endpoint)
            to = host if kind == "udpout" else "127.0.0.1"
            video = UdpVideoSink(to, args.video_port, framing_for(args.video))
            if args.video == "rtp":
                default = Path(tempfile.gettempdir()) / f"uav-sar-sim-{args.video_port}.sdp"
                sdp_path = write_sdp(args.video_sdp or default, args.video_port, to)
        if args.record is not None:
            recorder = EpisodeRecorder(
                args.record,
                video_episodes=args.record_video,
                arrival_video=args.record_arrival_video,
            )
        sim = Simulator(start_mission(args.mission, args.home), seed=args.seed, gui=args.gui)
        if video is not None and sim.camera is not None:
            try:
                video.framing.check(sim.camera.cfg)
            except ValueError:
                sim.close()
                raise
    except (ValueError, RuntimeError, OSError) as exc:
        for opened in (link, *extra):
            opened.close()
        print(f"uav-sar-sim: {exc}", file=sys.stderr)
        return 2
    try:
        vehicle = Vehicle(
            sim,
            link,
            autopilot=args.autopilot,
            lockstep=args.lockstep,
            config=cfg,
            seed=args.seed,
            airborne=args.airborne,
            recorder=recorder,
            world_control=not args.no_world_control,
            absent_streams=frozenset(
                name
                for name, off in (
                    ("OBSTACLE_DISTANCE", args.no_obstacle_distance),
                    ("FOLLOW_TARGET", args.no_survivor_target),
                )
                if off
            ),
            links=extra,
            video=video,
        )
    except Exception:
        for opened in (link, *extra):
            opened.close()
        sim.close()
        raise
    clock = "lockstep" if args.lockstep else "real time"
    without = [
        what
        for what, off in (
            ("world control", args.no_world_control),
            ("survivor FOLLOW_TARGET", args.no_survivor_target),
            ("OBSTACLE_DISTANCE", args.no_obstacle_distance),
        )
        if off
    ]
    print(
        f"uav-sar-sim: {vehicle.flavour.name} vehicle, system {vehicle.system_id}, "
        f"mission {sim.mission.name}, seed {sim.seed}, {clock}"
        + (f", without {', '.join(without)}" if without else ""),
        flush=True,
    )
    for opened in (link, *extra):
        print(f"uav-sar-sim: {opened.describe()}", flush=True)
    if recorder is not None:
        print(f"uav-sar-sim: recording episodes to {recorder.out_dir}", flush=True)
    if sdp_path is not None:
        print(
            f"uav-sar-sim: RTP/JPEG video to {video.address[0]}:{video.address[1]}, SDP {sdp_path}",
            flush=True,
        )
    try:
        run(vehicle, stop)
    finally:
        try:
            vehicle.close()
        finally:
            recorded = ""
            if recorder is not None:
                recorder.close()
                recorded = f", recorded {len(recorder.written)} files in {recorder.out_dir}"
            by = f" by {stopped_by[0]}" if stopped_by else ""
            print(f"uav-sar-sim: stopped{by}{recorded}", flush=True)
    return 0


def _bind_problem(endpoint: str, local_port: int, exc: OSError) -> str:
    """One line on why the UDP socket did not open, naming the port it tried to bind."""
    kind, host, port = parse_endpoint(endpoint)
    if kind == "udpin":
        where, option = f"{host}:{port}", "--mavlink udpin:HOST:PORT"
    else:
        where, option = f"0.0.0.0:{local_port}", "--local-port (0 for any free port)"
    if exc.errno == errno.EADDRINUSE:
        return f"UDP port {where} is already in use (another simulator?); choose another {option}"
    return f"cannot bind UDP {where} for {endpoint}: {exc.strerror or exc}"


if __name__ == "__main__":
    sys.exit(main())
