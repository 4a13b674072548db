"""The camera's video link per frame, RTP/JPEG against the project's datagrams, as JSON.

    python tools/bench_rtp.py --frames 200

Renders ``--frames`` frames of a mission's camera (s1: thermal 320 x 256, its noise makes
each frame its own) once, then times each stage of a frame over them: the JPEG encode of
the grey frame (the project's framing) and of the same frame as colour (RTP/JPEG carries
three components only), packetising (``sar_common.rtp_jpeg``) against cutting into
datagrams (``sar_common.video_wire``), the whole framing as the camera component calls it,
and reassembly on the receiving side. Medians of this thread's CPU time per frame (so the
load of other processes counts little), with the wall-clock medians beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from sar_common.cli_help import HelpFormatter
from sar_common.provenance import machine_info
from sar_common.rtp_jpeg import RtpJpegDepacketiser, RtpJpegPacketiser
from sar_common.video_wire import DEFAULT_DATAGRAM, FrameAssembler, pack_frame
from uav_sar_sim.mavlink.video_framing import RtpJpegFraming, SarvFraming
from uav_sar_sim.sim import Simulator


def _time(fn: Callable[[Any], Any], items: list[Any]) -> tuple[dict[str, float], list[Any]]:
    """Median CPU and wall ms of ``fn`` over ``items``, and its results."""
    cpu, wall, out = [], [], []
    for item in items:
        c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
        out.append(fn(item))
        wall.append((time.perf_counter_ns() - w0) / 1e6)
        cpu.append((time.thread_time_ns() - c0) / 1e6)
    return {
        "cpu_ms": round(statistics.median(cpu), 4),
        "wall_ms": round(statistics.median(wall), 4),
    }, out


def _reassemble(assembler_type: type, datagrams: list[bytes]) -> bytes:
    assembler = assembler_type()
    done = [f for f in map(assembler.feed, datagrams) if f is not None]
    assert len(done) == 1
    return done[0].jpeg


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--frames", type=int, default=200, help="frames to time each stage over")
    p.add_argument("--mission", default="s1", help="a mission with a [camera]")
    p.add_argument("--datagram", type=int, default=DEFAULT_DATAGRAM, help="largest datagram")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.frames < 3:
        raise SystemExit("bench_rtp: --frames must be 3 or more")
    sim = Simulator(args.mission, seed=0)
    try:
        cam = sim.camera
        if cam is None:
            raise SystemExit(f"bench_rtp: mission {args.mission} has no [camera]")
        frames = [sim.render_camera() for _ in range(args.frames)]
    finally:
        sim.close()
    n = args.datagram
    stages: dict[str, dict[str, float]] = {}
    stages["encode_grey"], grey = _time(cam.encode, frames)
    stages["encode_colour"], colour = _time(
        lambda f: cam.encode(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR) if f.ndim == 2 else f), frames
    )
    packetiser = RtpJpegPacketiser(n)
    timed = list(enumerate(colour))
    stages["rtp_packetise"], packets = _time(
        lambda it: packetiser.packetise(it[1], it[0] * 9000), timed
    )
    stages["sarv_pack"], datagrams = _time(
        lambda it: pack_frame(it[1], it[0], it[0] * 100_000), list(enumerate(grey))
    )
    rtp, sarv = RtpJpegFraming(RtpJpegPacketiser(n)), SarvFraming()
    stages["rtp_framing_whole"], _ = _time(lambda f: rtp.pack(cam, f, 0, 0.1, n), frames)
    stages["sarv_framing_whole"], _ = _time(lambda f: sarv.pack(cam, f, 0, 0.1, n), frames)
    stages["rtp_depacketise"], back = _time(
        lambda ps: _reassemble(RtpJpegDepacketiser, ps), packets
    )
    stages["sarv_reassemble"], _ = _time(lambda ds: _reassemble(FrameAssembler, ds), datagrams)
    same = all(
        np.array_equal(
            cv2.imdecode(np.frombuffer(a, np.uint8), 1), cv2.imdecode(np.frombuffer(b, np.uint8), 1)
        )
        for a, b in zip(colour[:5], back[:5], strict=True)
    )
    out = {
        "mission": args.mission,
        "camera": f"{cam.cfg.mode} {cam.cfg.width}x{cam.cfg.height}",
        "frames": args.frames,
        "max_datagram": n,
        "stages_median_per_frame": stages,
        "jpeg_bytes_median": {
            "grey": statistics.median(map(len, grey)),
            "colour": statistics.median(map(len, colour)),
        },
        "packets_per_frame_median": {
            "rtp": statistics.median(map(len, packets)),
            "sarv": statistics.median(map(len, datagrams)),
        },
        "rtp_reassembled_equals_sent": same,
        "load_average": os.getloadavg(),
        "machine": machine_info(),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
