"""``uav-sar-agent fly`` under each failure kind, seen from the operator's side and the ground.

For each fault kind (and ``none``) and seed: a real-time ``uav-sar-sim`` vehicle (no world
control, as a plain vehicle) on loopback with one more link for a ground tool; ``fly``
flies the policy as a subprocess; the ground tool sets SYS_FAILURE_EN 1 (PARAM_SET) and,
``--inject-after`` seconds after ``fly`` said it entered OFFBOARD, sends
MAV_CMD_INJECT_FAILURE on its own link, as an engineer with a ground station would. Per
run: fly's exit code and last lines, the vehicle's STATUSTEXTs, mode changes and landed
state seen on the ground link, the simulator's logged events, how the flight ended and
when. Runs go ``--parallel`` at a time; each is about a minute of wall time and little CPU
(the vehicle sleeps between physics steps).

    python3 tools/fly_faults.py agents/policies/ahp_td3.pt --seeds 0,1,2 \\
        --out results/faults/fly_faults.json --markdown results/faults/fly_faults.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_modes import Autopilot, mode_name
from agents.sim.sim_process import SimProcess
from sar_common.provenance import machine_info
from uav_sar_sim.mavlink.failures import KINDS

ROOT = Path(__file__).resolve().parents[1]
FAULT_KINDS = ("none", *KINDS)
LANDED = {
    mavlink.MAV_LANDED_STATE_UNDEFINED: "undefined",
    mavlink.MAV_LANDED_STATE_ON_GROUND: "on_ground",
    mavlink.MAV_LANDED_STATE_IN_AIR: "in_air",
    mavlink.MAV_LANDED_STATE_TAKEOFF: "takeoff",
    mavlink.MAV_LANDED_STATE_LANDING: "landing",
}
HOLD_MODES = ("AUTO.LOITER", "BRAKE", "LOITER", "GUIDED", "POSHOLD")
SETTLE_S = 2.0
"""A vehicle in a hold mode below 0.3 m/s this long (after fly ended) is holding."""


class Ground:
    """The ground tool's own link to the vehicle: what it sees, and the two things it sends."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=255, source_component=190, dialect="common"
        )
        self.port: int = self.conn.port.getsockname()[1]
        self.t0 = time.monotonic()
        self.autopilot: Autopilot | None = None
        self.mode = ""
        self.armed: bool | None = None
        self.landed = "undefined"
        self.speed = math.nan
        self.timeline: list[dict[str, Any]] = []
        self.param_confirmed = False
        self.inject_ack: str | None = None
        self._still_since: float | None = None
        self._text_id = 0

    def settled(self) -> bool:
        """Disarmed, or in a hold mode below 0.3 m/s for SETTLE_S."""
        if self.armed is False:
            return True
        if self.mode in HOLD_MODES and self.speed < 0.3:
            if self._still_since is None:
                self._still_since = time.monotonic()
            return time.monotonic() - self._still_since >= SETTLE_S
        self._still_since = None
        return False

    def now(self) -> float:
        return round(time.monotonic() - self.t0, 2)

    def _note(self, what: str, value: Any) -> None:
        self.timeline.append({"t": self.now(), what: value})

    def poll(self, timeout_s: float) -> None:
        """Read what arrived within ``timeout_s`` and note the changes."""
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=left)
            if msg is not None:
                self._take(msg)

    def _take(self, msg: Any) -> None:
        kind = msg.get_type()
        if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
            return
        if kind == "HEARTBEAT":
            self.autopilot = Autopilot.from_heartbeat(msg.autopilot)
            mode = mode_name(self.autopilot, msg.custom_mode)
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if mode != self.mode:
                self.mode = mode
                self._note("mode", mode)
            if armed != self.armed:
                self.armed = armed
                self._note("armed", armed)
        elif kind == "EXTENDED_SYS_STATE":
            landed = LANDED.get(msg.landed_state, str(msg.landed_state))
            if landed != self.landed:
                self.landed = landed
                self._note("landed", landed)
        elif kind == "STATUSTEXT":
            last = self.timeline[-1] if self.timeline else {}
            if msg.id and msg.chunk_seq > 0 and msg.id == self._text_id and "text" in last:
                last["text"] += msg.text
            else:
                self._note("text", msg.text)
            self._text_id = msg.id
        elif kind == "VFR_HUD":
            self.speed = float(msg.groundspeed)
        elif kind == "LOCAL_POSITION_NED" and not math.isfinite(self.speed):
            self.speed = math.hypot(msg.vx, msg.vy)
        elif kind == "PARAM_VALUE" and msg.param_id == "SYS_FAILURE_EN":
            self.param_confirmed = msg.param_value == 1.0
        elif kind == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_INJECT_FAILURE:
            self.inject_ack = mavlink.enums["MAV_RESULT"][msg.result].name
            self._note("inject_ack", self.inject_ack)

    def enable_failures(self) -> None:
        self.conn.mav.param_set_send(1, 1, b"SYS_FAILURE_EN", 1.0, mavlink.MAV_PARAM_TYPE_INT32)

    def inject(self, kind: str) -> None:
        unit, ftype = KINDS[kind]
        self.conn.mav.command_long_send(
            1, 1, mavlink.MAV_CMD_INJECT_FAILURE, 0, unit, ftype, 1, 0, 0, 0, 0
        )

    def close(self) -> None:
        self.conn.close()


class FlyOutput:
    """fly's stdout and stderr, read on two threads, each line with its time."""

    def __init__(self, proc: subprocess.Popen, t0: float) -> None:
        self.lines: list[tuple[float, str, str]] = []
        self.port: int | None = None
        self.port_seen = threading.Event()
        self.offboard_at: float | None = None
        self._t0 = t0
        self._threads = [
            threading.Thread(target=self._read, args=(proc.stdout, "out"), daemon=True),
            threading.Thread(target=self._read, args=(proc.stderr, "err"), daemon=True),
        ]
        for th in self._threads:
            th.start()

    def _read(self, stream: Iterable[str], name: str) -> None:
        for raw in stream:
            line = raw.rstrip()
            now = time.monotonic() - self._t0
            self.lines.append((round(now, 2), name, line))
            m = re.search(r"\(udp port (\d+)\)", line)
            if m and self.port is None:
                self.port = int(m.group(1))
                self.port_seen.set()
            if "flying the policy" in line and self.offboard_at is None:
                self.offboard_at = now
        self.port_seen.set()

    def join(self) -> None:
        for th in self._threads:
            th.join(timeout=5.0)


def _fly_command(policy: str, mission: str, extra: tuple[str, ...]) -> list[str]:
    return [
        sys.executable,
        "-m",
        "agents.cli",
        "fly",
        policy,
        "--endpoint",
        "udpin:127.0.0.1:0",
        "--mission",
        mission,
        *extra,
    ]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


def _vehicle_end(ground: Ground) -> str:
    """How the flight ended as the ground sees it."""
    if ground.armed is False:
        return "disarmed on the ground" if ground.landed == "on_ground" else "disarmed"
    if ground.landed == "on_ground":
        return "landed (armed)"
    if ground.mode in HOLD_MODES and ground.speed < 0.3:
        return f"holding ({ground.mode})"
    return f"still flying ({ground.mode}, {ground.landed}, {ground.speed:.1f} m/s)"


def fly_once(
    policy: str,
    kind: str,
    seed: int,
    *,
    autopilot: str = "px4",
    mission: str = "e2",
    inject_after_s: float = 3.0,
    fly_timeout_s: float = 150.0,
    watch_after_s: float = 30.0,
    log_dir: Path | None = None,
    fly_args: tuple[str, ...] = (),
) -> dict[str, Any]:
    """One real-time ``fly`` run with ``kind`` injected; what fly and the vehicle did."""
    if kind not in FAULT_KINDS:
        raise ValueError(f"fault kind {kind!r}: expected one of {', '.join(FAULT_KINDS)}")
    ground = Ground()
    t0 = ground.t0
    proc = subprocess.Popen(
        _fly_command(policy, mission, fly_args),
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    out = FlyOutput(proc, t0)
    log = None
    if log_dir is not None:
        log = log_dir / f"sim_{autopilot}_{kind}_{seed}.log"
    injected_at: float | None = None
    fly_end: float | None = None
    timed_out = False
    try:
        if not out.port_seen.wait(120.0) or out.port is None:
            raise RuntimeError(f"fly did not listen: {out.lines}")
        sim = SimProcess(
            out.port,
            mission=mission,
            seed=seed,
            lockstep=False,
            autopilot=autopilot,
            log_path=log,
            extra_args=(
                "--no-world-control",
                "--log-level",
                "INFO",
                "--gcs",
                f"udpout:127.0.0.1:{ground.port}",
            ),
        )
        with sim:
            next_param = 0.0
            next_inject = 0.0
            while True:
                ground.poll(0.1)
                now = time.monotonic() - t0
                wants_param = kind != "none" and autopilot == "px4"
                if wants_param and not ground.param_confirmed and ground.autopilot is not None:
                    if now >= next_param:
                        ground.enable_failures()
                        next_param = now + 1.0
                due = out.offboard_at is not None and now >= out.offboard_at + inject_after_s
                if kind != "none" and due and ground.inject_ack is None and now >= next_inject:
                    if injected_at is None:
                        injected_at = now
                        ground._note("inject", kind)
                    ground.inject(kind)
                    next_inject = now + 0.5
                if fly_end is None and proc.poll() is not None:
                    fly_end = now
                if fly_end is None and now > fly_timeout_s:
                    timed_out = True
                    proc.kill()
                    proc.wait(10)
                    fly_end = now
                if fly_end is not None:
                    if now - fly_end > watch_after_s or ground.settled():
                        break
                if not sim.running():
                    break
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
        out.join()
        ground.close()
    events = _events(log) if log is not None and log.exists() else []
    own = [(t, line) for t, _, line in out.lines if not line.startswith("fly: vehicle: ")]
    said_at, final = own[-1] if own else (None, "")
    offboard = out.offboard_at
    return {
        "autopilot": autopilot,
        "mission": mission,
        "kind": kind,
        "seed": seed,
        "inject": "none" if kind == "none" else "MAV_CMD_INJECT_FAILURE on a second link",
        "inject_ack": ground.inject_ack,
        "offboard_s": None if offboard is None else round(offboard, 2),
        "injected_s": None if injected_at is None else round(injected_at, 2),
        "fly_exit": proc.returncode,
        "fly_timed_out": timed_out,
        "fly_end_s": None if fly_end is None else round(fly_end, 2),
        "fly_end_after_inject_s": (
            None if fly_end is None or injected_at is None else round(fly_end - injected_at, 2)
        ),
        "fly_final_after_inject_s": (
            None if said_at is None or injected_at is None else round(said_at - injected_at, 2)
        ),
        "fly_final_line": final,
        "fly_last_lines": [f"{s}: {line}" for _, s, line in out.lines[-6:]],
        "fly_lines": [f"{t:7.2f} {s}: {line}" for t, s, line in out.lines],
        "vehicle_end": _vehicle_end(ground),
        "vehicle_texts": [e["text"] for e in ground.timeline if "text" in e],
        "vehicle_modes": [e["mode"] for e in ground.timeline if "mode" in e],
        "ground_timeline": ground.timeline,
        "events": events,
        "end_s": ground.now(),
    }


def _events(log: Path) -> list[str]:
    return re.findall(r"event at step \d+: (\w+)", log.read_text(errors="replace"))


def failsafe_of(run: dict[str, Any]) -> str:
    """The vehicle's failsafe STATUSTEXT after the injection ("none" when it took none)."""
    texts = [t for t in run["vehicle_texts"] if t.startswith("Failsafe")]
    return "; ".join(dict.fromkeys(texts)) if texts else "none"


def _seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def markdown(runs: list[dict[str, Any]]) -> str:
    """One row per run, in the order flown."""
    head = (
        "| autopilot | fault | seed | fly exit | fly's final line | said after injection (s) "
        "| process exit after (s) | vehicle failsafe | vehicle at the end | events |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for r in runs:
        last = r["fly_final_line"].replace("|", "/")
        said, ended = r["fly_final_after_inject_s"], r["fly_end_after_inject_s"]
        rows.append(
            f"| {r['autopilot']} | {r['kind']} | {r['seed']} | {r['fly_exit']} | {last} | "
            f"{_seconds(said)} | {_seconds(ended)} | {failsafe_of(r)} | {r['vehicle_end']} | "
            f"{', '.join(dict.fromkeys(r['events'])) or '-'} |"
        )
    return head + "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("policy", help="a policy file (agents/policies/ahp_td3.pt)")
    ap.add_argument("--kinds", default=",".join(FAULT_KINDS), help="comma-separated fault kinds")
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated world seeds")
    ap.add_argument("--autopilot", default="px4", choices=("px4",), help="vehicle flavour")
    ap.add_argument("--mission", default="e2", help="mission flown")
    ap.add_argument("--inject-after", type=float, default=3.0, help="s after OFFBOARD")
    ap.add_argument("--parallel", type=int, default=3, help="runs at once")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here too")
    ap.add_argument("--markdown", type=Path, default=None, help="write the table here")
    ap.add_argument("--logs", type=Path, default=None, help="keep the simulator logs here")
    args = ap.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in kinds if k not in FAULT_KINDS]
    if unknown:
        ap.error(f"--kinds: unknown {', '.join(unknown)} (known: {', '.join(FAULT_KINDS)})")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        ap.error(f"--seeds: expected comma-separated integers, got {args.seeds!r}")
    if not seeds:
        ap.error("--seeds: give at least one seed")
    if not 1 <= args.parallel <= 8:
        ap.error("--parallel must be 1..8")
    if not args.inject_after >= 0:
        ap.error("--inject-after must not be negative")
    if not Path(args.policy).is_file():
        ap.error(f"policy {args.policy}: no such file")
    if args.logs is not None:
        args.logs.mkdir(parents=True, exist_ok=True)
    jobs = [(k, s) for k in kinds for s in seeds]
    t0 = time.monotonic()
    with ThreadPoolExecutor(max_workers=args.parallel) as pool:
        runs = list(
            pool.map(
                lambda job: fly_once(
                    args.policy,
                    job[0],
                    job[1],
                    autopilot=args.autopilot,
                    mission=args.mission,
                    inject_after_s=args.inject_after,
                    log_dir=args.logs,
                ),
                jobs,
            )
        )
    result = {
        "policy": args.policy,
        "mission": args.mission,
        "autopilot": args.autopilot,
        "inject_after_offboard_s": args.inject_after,
        "seeds": seeds,
        "parallel": args.parallel,
        "wall_s": round(time.monotonic() - t0, 1),
        "machine": machine_info(),
        "runs": runs,
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    if args.markdown is not None:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(markdown(runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
