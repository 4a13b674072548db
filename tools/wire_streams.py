"""Record every MAVLink byte of a fixed scripted session with the vehicle, per segment.

The session runs an in-process lockstep vehicle (``uav_sar_sim.mavlink.start_in_process``)
on the PX4 and on the ArduPilot flavour and talks to it in raw pymavlink, as system
255 / component 190: connect, arm and take off, an offboard setpoint stream that stops
(the setpoint-loss failsafe), a reposition, a mission upload and flight, an orbit, RTL,
a world reset, and a takeoff and landing. Each segment's bytes each way are hashed; the
same code gives the same hashes, so a refactor that keeps the hashes kept the wire.

Determinism: the clock is lockstep (it moves only with setpoints and world-control
STEPs), the simulator is seeded, and the session never sends what depends on the wall
clock: no SYSTEM_TIME request (its ``time_unix_usec`` is the wall clock at the episode's
start), no identical COMMAND_INT twice (a copy within ``command_resend_window_s`` of wall
time is answered, not run), and the mission protocol's wall-clock timers only fire in
the real-time loop, which lockstep does not run.

    python3 tools/wire_streams.py [--out FILE] [--flavours px4,ardupilot]

prints JSON: per flavour and segment the bytes and message counts each way, a SHA-256
of each direction, and what the segment reached (armed, in air, ...).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.mavlink import start_in_process

m = mavlink
MISSION = "open"
SEED = 3
RESET_SEED = 5
WORLD = 25
RESET, STEP = m.MAV_CMD_USER_1, m.MAV_CMD_USER_3
MASK_VELOCITY_YAW = 0x09C7
REL = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
ARMED = m.MAV_MODE_FLAG_SAFETY_ARMED
IN_AIR = m.MAV_LANDED_STATE_IN_AIR
ON_GROUND = m.MAV_LANDED_STATE_ON_GROUND
TAKEOFF_ALT_M = 8.0
STEP_CHUNK = 5
RTL_ALT_M = 15.0


def _px4(main: int, sub: int = 0) -> int:
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


class FlavourScript(NamedTuple):
    """What differs between the flavours in the session: mode numbers and conventions."""

    name: str
    offboard: int  # custom_mode of the offboard/guided mode
    orbit: int | None  # custom_mode of the orbit mode (None: the flavour has none)
    rtl: int
    set_mode_main: Callable[[int], tuple[float, float]]  # DO_SET_MODE param2, param3
    mission_seq0_is_home: bool
    takeoff_in_offboard: bool  # ArduCopter: NAV_TAKEOFF only in GUIDED
    takeoff_amsl: bool  # PX4: NAV_TAKEOFF param7 is AMSL
    rtl_alt: tuple[bytes, float, int]  # PARAM_SET of the return altitude: name, value, type


def _px4_params(custom: int) -> tuple[float, float]:
    return float((custom >> 16) & 0xFF), float((custom >> 24) & 0xFF)


FLAVOURS = {
    "px4": FlavourScript(
        name="px4",
        offboard=_px4(6),
        orbit=_px4(3, 1),
        rtl=_px4(4, 5),
        set_mode_main=_px4_params,
        mission_seq0_is_home=False,
        takeoff_in_offboard=False,
        takeoff_amsl=True,
        rtl_alt=(b"RTL_RETURN_ALT", RTL_ALT_M, m.MAV_PARAM_TYPE_REAL32),
    ),
    "ardupilot": FlavourScript(
        name="ardupilot",
        offboard=4,
        orbit=None,
        rtl=6,
        set_mode_main=lambda c: (float(c), 0.0),
        mission_seq0_is_home=True,
        takeoff_in_offboard=True,
        takeoff_amsl=False,
        rtl_alt=(b"RTL_ALT", RTL_ALT_M * 100.0, m.MAV_PARAM_TYPE_INT32),
    ),
}


class Segment:
    """The bytes one segment of the session sent and received, and what it reached."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.tx = bytearray()
        self.rx = bytearray()
        self.tx_names: Counter[str] = Counter()
        self.rx_names: Counter[str] = Counter()
        self.reached: dict[str, bool] = {}

    def report(self) -> dict:
        return {
            "tx_bytes": len(self.tx),
            "rx_bytes": len(self.rx),
            "tx_sha256": hashlib.sha256(self.tx).hexdigest(),
            "rx_sha256": hashlib.sha256(self.rx).hexdigest(),
            "tx_messages": dict(sorted(self.tx_names.items())),
            "rx_messages": dict(sorted(self.rx_names.items())),
            "reached": self.reached,
        }


class Session:
    """A raw pymavlink ground station on the vehicle's in-memory lockstep link."""

    def __init__(self, script: FlavourScript) -> None:
        self.script = script
        self.vehicle, self.ep = start_in_process(
            MISSION, seed=SEED, lockstep=True, autopilot=script.name
        )
        self.mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
        self.rx = m.MAVLink(None)
        self.rx.robust_parsing = True
        self.segments: list[Segment] = []
        self.seg = Segment("boot")
        self.heartbeat = None
        self.landed_state: int | None = None
        self.seen: list = []
        self._take(self.ep.read())

    # -- bytes -----------------------------------------------------------------------
    def _take(self, data: bytes) -> None:
        if not data:
            return
        self.seg.rx += data
        for msg in self.rx.parse_buffer(data) or []:
            name = msg.get_type()
            if name == "BAD_DATA":
                continue
            self.seg.rx_names[name] += 1
            self.seen.append(msg)
            if name == "HEARTBEAT" and msg._header.srcComponent == 1:
                self.heartbeat = msg
            elif name == "EXTENDED_SYS_STATE":
                self.landed_state = msg.landed_state

    def send(self, msg) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        self.seg.tx += buf
        self.seg.tx_names[msg.get_type()] += 1
        self.ep.write(buf)
        self._take(self.ep.read())

    def begin(self, name: str) -> None:
        self.segments.append(self.seg)
        self.seg = Segment(name)
        self.seen = []

    # -- state -----------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.heartbeat is not None and bool(self.heartbeat.base_mode & ARMED)

    @property
    def mode(self) -> int | None:
        return None if self.heartbeat is None else self.heartbeat.custom_mode

    def got(self, name: str, pred: Callable[[object], bool] = lambda msg: True) -> bool:
        return any(msg.get_type() == name and pred(msg) for msg in self.seen)

    # -- messages --------------------------------------------------------------------
    def gcs_heartbeat(self) -> None:
        self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))

    def command(self, command: int, *params: float, comp: int = 1) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.send(m.MAVLink_command_long_message(1, comp, command, 0, *p))

    def command_int(self, command: int, *params: float, x: int, y: int, z: float) -> None:
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        self.send(m.MAVLink_command_int_message(1, 1, REL, command, 0, 0, *p, x, y, z))

    def set_mode(self, custom: int) -> None:
        main, sub = self.script.set_mode_main(custom)
        self.command(m.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def velocity(self, vn: float, ve: float, vd: float) -> None:
        self.send(
            m.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, m.MAV_FRAME_LOCAL_NED, MASK_VELOCITY_YAW,
                0, 0, 0, vn, ve, vd, 0, 0, 0, 0.0, 0,
            )
        )  # fmt: skip

    def step(self, n: int) -> None:
        """World-control STEP n control periods."""
        self.command(STEP, n, comp=WORLD)

    def fly(self, max_steps: int, until: Callable[[], bool]) -> bool:
        """STEP in chunks until ``until()`` holds or ``max_steps`` passed; whether it held."""
        for _ in range(0, max_steps, STEP_CHUNK):
            self.step(STEP_CHUNK)
            if until():
                return True
        return until()

    def home(self):
        """The last HOME_POSITION (asked for when none came in this segment)."""
        home = next((msg for msg in reversed(self.seen) if msg.get_type() == "HOME_POSITION"), None)
        if home is None:
            self.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION)
            home = next(msg for msg in reversed(self.seen) if msg.get_type() == "HOME_POSITION")
        return home

    def takeoff(self, rel_alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``rel_alt_m`` above home (AMSL on PX4)."""
        alt = rel_alt_m + self.home().altitude * 1e-3 if self.script.takeoff_amsl else rel_alt_m
        self.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt)

    def point(self, north: float, east: float) -> tuple[int, int]:
        """degE7 of a point ``north``, ``east`` metres from the vehicle's home (read from
        HOME_POSITION, as a ground station knows it)."""
        home = self.home()
        lat = home.latitude * 1e-7
        dlat = north / 6_378_137.0
        dlon = east / (6_378_137.0 * math.cos(math.radians(lat)))
        return (
            home.latitude + round(math.degrees(dlat) * 1e7),
            home.longitude + round(math.degrees(dlon) * 1e7),
        )

    def upload(self, points: list[tuple[float, float]]) -> bool:
        """A mission of waypoints at ``points`` (north, east m); whether it was accepted."""
        items = []
        if self.script.mission_seq0_is_home:
            items.append((0, 0, 0.0))
        items += [(*self.point(n, e), TAKEOFF_ALT_M) for n, e in points]
        self.send(m.MAVLink_mission_count_message(1, 1, len(items), m.MAV_MISSION_TYPE_MISSION))
        for seq, (lat, lon, alt) in enumerate(items):
            self.send(
                m.MAVLink_mission_item_int_message(
                    1, 1, seq, REL, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 1.0, 0, math.nan,
                    lat, lon, alt, m.MAV_MISSION_TYPE_MISSION,
                )
            )  # fmt: skip
        return self.got("MISSION_ACK", lambda a: a.type == m.MAV_MISSION_ACCEPTED)

    def close(self) -> list[Segment]:
        self.segments.append(self.seg)
        self.vehicle.close()
        return self.segments


def run_session(name: str) -> dict[str, dict]:
    """The scripted session on flavour ``name``: each segment's report, in order."""
    s = Session(FLAVOURS[name])
    sc = s.script
    s.seg.reached["heartbeat"] = s.heartbeat is not None

    s.begin("connect")
    s.gcs_heartbeat()
    s.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    s.seg.reached["autopilot_version"] = s.got("AUTOPILOT_VERSION")

    s.begin("params")
    name, value, kind = sc.rtl_alt
    s.send(m.MAVLink_param_request_read_message(1, 1, name, -1))
    s.send(m.MAVLink_param_set_message(1, 1, name, value, kind))
    s.seg.reached["param_value"] = s.got("PARAM_VALUE", lambda p: p.param_id == name.decode())

    s.begin("arm_takeoff")
    if sc.takeoff_in_offboard:
        s.set_mode(sc.offboard)
    s.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    s.seg.reached["armed"] = s.armed
    s.takeoff(TAKEOFF_ALT_M)
    s.seg.reached["in_air"] = s.fly(200, lambda: s.landed_state == IN_AIR)
    s.fly(150, lambda: s.got("STATUSTEXT", lambda t: t.text.startswith("Takeoff complete")))
    s.seg.reached["takeoff_complete"] = s.got(
        "STATUSTEXT", lambda t: t.text.startswith("Takeoff complete")
    )

    s.begin("setpoint_loss_failsafe")
    for _ in range(10):
        s.velocity(1.0, 0.0, 0.0)
    s.set_mode(sc.offboard)
    for _ in range(20):
        s.velocity(1.0, 0.5, 0.0)
    s.seg.reached["offboard"] = s.mode == sc.offboard
    s.fly(40, lambda: False)
    s.seg.reached["failsafe"] = s.got(
        "STATUSTEXT", lambda t: t.text.startswith(("Failsafe: offboard", "GUIDED: velocity"))
    )

    s.begin("reposition")
    lat, lon = s.point(6.0, -4.0)
    s.command_int(m.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, x=lat, y=lon, z=TAKEOFF_ALT_M)
    s.seg.reached["accepted"] = s.got(
        "COMMAND_ACK",
        lambda a: a.command == m.MAV_CMD_DO_REPOSITION and a.result == m.MAV_RESULT_ACCEPTED,
    )
    s.fly(100, lambda: False)

    s.begin("mission")
    s.seg.reached["uploaded"] = s.upload([(10.0, 0.0), (10.0, 8.0), (0.0, 8.0)])
    s.command(m.MAV_CMD_MISSION_START, 0, 0)
    last = 3 if sc.mission_seq0_is_home else 2
    s.seg.reached["item_reached"] = s.fly(
        600, lambda: s.got("MISSION_ITEM_REACHED", lambda r: r.seq == last)
    )

    s.begin("orbit")
    lat, lon = s.point(4.0, 4.0)
    s.send(
        m.MAVLink_command_int_message(
            1, 1, REL, m.MAV_CMD_DO_ORBIT, 0, 0, 5.0, 1.0, 0, math.nan, lat, lon, math.nan
        )
    )
    s.fly(60, lambda: False)
    s.seg.reached["orbit"] = sc.orbit is not None and s.mode == sc.orbit
    s.seg.reached["orbit_refused"] = s.got(
        "COMMAND_ACK",
        lambda a: a.command == m.MAV_CMD_DO_ORBIT and a.result != m.MAV_RESULT_ACCEPTED,
    )

    s.begin("rtl")
    s.command(m.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    s.seg.reached["rtl"] = s.mode == sc.rtl
    s.fly(900, lambda: not s.armed)
    s.seg.reached["landed_home"] = not s.armed

    s.begin("world_reset")
    s.command(RESET, RESET_SEED, 0, 0, comp=WORLD)
    s.seg.reached["reset"] = s.got("NAMED_VALUE_INT", lambda v: v.name == "reset")

    s.begin("takeoff_land")
    if sc.takeoff_in_offboard:
        s.set_mode(sc.offboard)
    s.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    s.takeoff(5.0)
    s.seg.reached["in_air"] = s.fly(200, lambda: s.landed_state == IN_AIR)
    s.fly(100, lambda: s.got("STATUSTEXT", lambda t: t.text.startswith("Takeoff complete")))
    s.command(m.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, 0)
    s.seg.reached["landed"] = s.fly(600, lambda: not s.armed and s.landed_state == ON_GROUND)

    return {seg.name: seg.report() for seg in s.close()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="also write the JSON to this file")
    ap.add_argument("--flavours", default="px4,ardupilot", help="comma-separated flavours")
    args = ap.parse_args(argv)
    names = [n for n in args.flavours.split(",") if n]
    unknown = [n for n in names if n not in FLAVOURS]
    if unknown or not names:
        ap.error(f"--flavours: unknown {unknown or names!r}; choose from {sorted(FLAVOURS)}")
    out = {
        "mission": MISSION,
        "seed": SEED,
        "flavours": {name: run_session(name) for name in names},
    }
    text = json.dumps(out, indent=1, sort_keys=True)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
