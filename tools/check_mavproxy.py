"""Fly the simulator from MAVProxy and report which of its commands work.

Starts the vehicle in real time on UDP (a second link, ``--gcs``, for the
ground station), starts MAVProxy on that link with only ``--master`` chosen,
types a list of commands into its console, and prints JSON: for each command
``ok`` or ``failed`` with the console line that decided it.

    python tools/check_mavproxy.py /path/to/mavproxy.py [--autopilot ardupilot]

MAVProxy is not a dependency of this project: install it anywhere (a venv
with ``pip install MAVProxy``) and give the path of its ``mavproxy.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from agents.sim.sim_process import REPO_ROOT, simulator_command, start_simulator

ACK_REFUSED = r"COMMAND_ACK: \w+: (?!ACCEPTED)"
MODE_BAD = r"Unknown mode|ERROR in command|" + ACK_REFUSED
ITEMS_BAD = r"Unable|Failed|failed|MISSION_ACK: \w+: (?!ACCEPTED)"

# What each command prints when it works, when it fails, and how long to wait (s);
# the longest matching prefix of the command is used.
EXPECT = {
    "status": (r"HEARTBEAT \{", r"No master", 5),
    "status HOME_POSITION": (r"HOME_POSITION \{", None, 5),
    "param show": (r"(^|\s){name}\s+{value}", None, 3),
    "param set": (None, r"Unable|Failed to set", 3),
    "mode": (r"Available modes", r"No mode mapping", 3),
    "mode ": (r"Mode {name}\b", MODE_BAD, 5),
    "long ": (r"COMMAND_ACK: {name}: ACCEPTED", ACK_REFUSED, 5),
    "arm throttle": (r"\bARMED", r"PreArm|" + ACK_REFUSED, 8),
    "disarm": (r"\bDISARMED", ACK_REFUSED, 8),
    "takeoff": (r"NAV_TAKEOFF: ACCEPTED", ACK_REFUSED, 8),
    "wp load": (r"Loaded \d+ waypoints in", ITEMS_BAD, 20),
    "wp list": (r"Saved \d+ waypoints", ITEMS_BAD, 20),
    "fence load": (r"Sent all \d+ fence items", ITEMS_BAD, 20),
    "fence list": (r"Saved \d+ fence items", ITEMS_BAD, 20),
    "rally load": (r"Sent all \d+ rally items", ITEMS_BAD, 20),
    "rally list": (r"Saved \d+ rally items", ITEMS_BAD, 20),
    "guided": (r"DO_REPOSITION: ACCEPTED", ACK_REFUSED + r"|Usage", 8),
    "orbit": (r"(?!)", r"Unknown command", 3),
    "rtl": (r"Mode RTL", r"ERROR in command|Unknown command|" + ACK_REFUSED, 5),
    "land": (r"Mode LAND|DO_LAND_START: ACCEPTED", r"Unknown command|" + ACK_REFUSED, 5),
    "wait landed": (r"\bDISARMED", None, 90),
}

FLIGHT = [
    "arm throttle",
    "disarm",
    "arm throttle",
    "takeoff 10",
    "wait 8",
    "wp load {wp}",
    "wp list",
    "{auto}",
    "wait 6",
    "fence load {fence}",
    "fence list",
    "rally load {rally}",
    "rally list",
]
STEPS = {
    "px4": [
        "status",
        "status HOME_POSITION",
        "param show NAV_RCL_ACT",
        "param set MPC_XY_CRUISE 6",
        "param show MPC_XY_CRUISE 6",
        "mode",
        "mode GUIDED",
        "mode OFFBOARD",
        "mode AUTO",
        "mode LOITER",
        "mode MISSION",
        "long MAV_CMD_DO_SET_MODE 1 4 3",  # AUTO.LOITER as (main, sub) custom mode
        *FLIGHT,
        "guided {lat} {lon} 20",
        "long MAV_CMD_DO_CHANGE_SPEED 1 3 -1 0",
        "orbit",
        "long MAV_CMD_DO_ORBIT 15 2 0 nan nan nan nan",
        "rtl",
        "long MAV_CMD_NAV_RETURN_TO_LAUNCH",
        "wait 4",
        "land",
        "long MAV_CMD_NAV_LAND 0 0 0 nan nan nan 0",
        "disarm",
        "wait landed",
    ],
    "ardupilot": [
        "status",
        "status HOME_POSITION",
        "param show NAV_RCL_ACT",
        "param set WPNAV_SPEED 600",
        "param show WPNAV_SPEED 600",
        "mode",
        "mode OFFBOARD",
        "mode AUTO",
        "mode LOITER",
        "mode GUIDED",
        "long MAV_CMD_DO_SET_MODE 1 5 0",  # LOITER as ArduCopter's mode number
        "mode GUIDED",
        *FLIGHT,
        "mode GUIDED",
        "guided {lat} {lon} 20",
        "long MAV_CMD_DO_CHANGE_SPEED 1 3 -1 0",
        "orbit",
        "long MAV_CMD_DO_ORBIT 15 2 0 nan nan nan nan",
        "rtl",
        "wait 4",
        "land",
        "mode LAND",
        "disarm",
        "wait landed",
    ],
}
START_MISSION = {"px4": "long MAV_CMD_MISSION_START 0 0", "ardupilot": "mode AUTO"}


def expectation(cmd: str) -> tuple[str | None, str | None, float]:
    """The (works, fails, seconds) of one command, its names filled in."""
    key = max((k for k in EXPECT if cmd.startswith(k)), key=len, default=None)
    if key is None:
        return None, None, 3
    ok, bad, timeout = EXPECT[key]
    words = cmd.split()
    name, value = "", ""
    if key == "param show":
        name, value = words[2], (words[3] if len(words) > 3 else "")
    elif key == "mode ":
        name = words[1]
    elif key == "long ":
        name = words[1].replace("MAV_CMD_", "")
    if ok:
        ok = ok.replace("{name}", re.escape(name)).replace("{value}", re.escape(value))
    return ok, bad, timeout


class Console:
    """MAVProxy's console through pipes: every line, with its time."""

    def __init__(self, argv: list[str], cwd: str) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            argv,
            cwd=cwd,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: queue.Queue[tuple[float, str]] = queue.Queue()
        self.log: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip()
            if line:
                self.log.append(line)
                self.lines.put((time.monotonic(), line))

    def drain(self) -> None:
        while not self.lines.empty():
            self.lines.get_nowait()

    def wait_for(self, ok: str | None, bad: str | None, timeout: float) -> tuple[str, str]:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                _, line = self.lines.get(timeout=max(0.05, end - time.monotonic()))
            except queue.Empty:
                break
            if bad and re.search(bad, line):
                return "failed", line
            if ok and re.search(ok, line):
                return "ok", line
        return "failed", f"no matching output in {timeout:.0f} s"

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def stop(self) -> None:
        for proc_stop in (lambda: self.send("exit"), self.proc.terminate, self.proc.kill):
            try:
                proc_stop()
                self.proc.wait(5)
                return
            except (OSError, subprocess.TimeoutExpired, ValueError):
                continue


def write_files(folder: Path, lat: float, lon: float, alt: float, home_row: bool) -> dict[str, str]:
    """A 4-waypoint mission, a 4-vertex inclusion fence and one rally point near home.

    ArduPilot takes row 0 of a QGC WPL file as home; PX4 flies every row, so its file
    has the four waypoints only.
    """
    d = 0.0004  # about 45 m north, 30 m east
    wp = ["QGC WPL 110"]
    if home_row:
        wp.append(f"0\t1\t0\t16\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t{alt:.2f}\t1")
    for i, (dn, de) in enumerate([(d, 0), (d, d), (0, d), (0, 0)], start=len(wp) - 1):
        wp.append(f"{i}\t0\t3\t16\t0\t0\t0\t0\t{lat + dn:.7f}\t{lon + de:.7f}\t15\t1")
    fence = ["QGC WPL 110"]
    for i, (dn, de) in enumerate(
        [(-0.003, -0.003), (0.003, -0.003), (0.003, 0.003), (-0.003, 0.003)]
    ):
        fence.append(f"{i}\t0\t0\t5001\t4\t0\t0\t0\t{lat + dn:.7f}\t{lon + de:.7f}\t0\t1")
    rally = ["QGC WPL 110", f"0\t0\t3\t5100\t0\t0\t0\t0\t{lat - d:.7f}\t{lon - d:.7f}\t30\t1"]
    paths = {}
    for name, lines in (("wp", wp), ("fence", fence), ("rally", rally)):
        path = folder / (name + ".txt")
        path.write_text("\n".join(lines) + "\n")
        paths[name] = str(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("mavproxy", help="path of mavproxy.py (e.g. VENV/bin/mavproxy.py)")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    p.add_argument("--port", type=int, default=24550, help="UDP port of the ground-station link")
    p.add_argument("--log", help="also write MAVProxy's whole console output here")
    a = p.parse_args(argv)
    mavproxy = shutil.which(a.mavproxy) or a.mavproxy
    if not (os.path.isfile(mavproxy) and os.access(mavproxy, os.X_OK)):
        print(
            f"check_mavproxy: MAVProxy not found at {a.mavproxy!r}. It is not a dependency of this "
            "project; install it (pip install MAVProxy, e.g. in a venv) and pass its "
            "mavproxy.py.",
            file=sys.stderr,
        )
        return 2

    version = (
        subprocess.run([mavproxy, "--version"], capture_output=True, text=True, timeout=60)
        .stdout.strip()
        .splitlines()
    )
    tmp = Path(tempfile.mkdtemp(prefix="check_mavproxy_"))
    vehicle_cmd = simulator_command(
        a.port - 10,
        "--autopilot",
        a.autopilot,
        "--no-world-control",
        log_level=None,
        local_port=a.port + 30,
        gcs=[f"udpout:127.0.0.1:{a.port}"],
    )
    mavproxy_cmd = [mavproxy, f"--master=udpin:127.0.0.1:{a.port}", f"--state-basedir={tmp}"]
    with open(a.log + ".vehicle" if a.log else os.devnull, "w") as vehicle_log:
        vehicle = start_simulator(vehicle_cmd, vehicle_log, cwd=REPO_ROOT)
    console = Console(mavproxy_cmd, cwd=str(tmp))
    results: dict[str, object] = {
        "autopilot": a.autopilot,
        "mavproxy_version": version[-1] if version else "unknown",
        "vehicle": " ".join(vehicle_cmd[1:]),
        "mavproxy": " ".join(mavproxy_cmd[:2]),
        "commands": [],
    }
    try:
        results["connect"] = dict(
            zip(("result", "line"), console.wait_for(r"online system \d", None, 60), strict=False)
        )
        if results["connect"]["result"] != "ok":
            raise SystemExit(json.dumps(results, indent=1))
        results["mode_shown"] = dict(
            zip(("result", "line"), console.wait_for(r"Mode \w", None, 10), strict=False)
        )
        t0 = time.monotonic()
        state, line = console.wait_for(r"Received \d+ parameters", None, 90)
        results["params"] = {
            "result": state,
            "line": line,
            "seconds_after_online": round(time.monotonic() - t0, 1),
            "ftp_timeout": any("FTP: request timed out" in x for x in console.log),
        }
        console.drain()
        console.send("status HOME_POSITION")
        state, line = console.wait_for(r"HOME_POSITION \{", None, 10)
        m = re.search(r"latitude : (-?\d+), longitude : (-?\d+), altitude : (-?\d+)", line)
        lat, lon, alt = (int(g) for g in m.groups()) if m else (0, 0, 0)
        lat, lon, alt = lat * 1e-7, lon * 1e-7, alt * 1e-3
        results["home"] = [round(lat, 7), round(lon, 7), alt]
        files = write_files(tmp, lat, lon, alt, home_row=a.autopilot == "ardupilot")
        fill = dict(files, lat=f"{lat + 0.0003:.7f}", lon=f"{lon + 0.0003:.7f}")
        fill["auto"] = START_MISSION[a.autopilot]
        for cmd in STEPS[a.autopilot]:
            cmd = cmd.format(**fill)
            if cmd.startswith("wait ") and cmd != "wait landed":
                time.sleep(float(cmd.split()[1]))
                continue
            ok, bad, timeout = expectation(cmd)
            console.drain()
            if cmd.startswith("param show") and len(cmd.split()) > 3:
                console.send(" ".join(cmd.split()[:3]))  # the value is what to expect
            elif cmd != "wait landed":
                console.send(cmd)
            state, line = console.wait_for(ok, bad, timeout)
            if ok is None and line.startswith("no matching output"):
                state, line = "ok", "no output (checked by the next command)"
            results["commands"].append({"command": cmd, "result": state, "line": line})
    finally:
        console.stop()
        vehicle.terminate()
        try:
            vehicle.wait(10)
        except subprocess.TimeoutExpired:
            vehicle.kill()
        if a.log:
            Path(a.log).write_text("\n".join(console.log) + "\n")
        shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
