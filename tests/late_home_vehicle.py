"""A minimal PX4-like vehicle whose HOME_POSITION (and global position) comes only after a delay.

    python tests/late_home_vehicle.py PORT [DELAY_S]

Sends to 127.0.0.1:PORT at 20 Hz: HEARTBEAT, EXTENDED_SYS_STATE (on the ground),
LOCAL_POSITION_NED, ATTITUDE; HOME_POSITION and GLOBAL_POSITION_INT only once
DELAY_S (2 s) have passed, as a real PX4 does before its position estimate and
home are set. Acks every COMMAND_LONG with ACCEPTED and prints one JSON line
per command received, then exits after a NAV_TAKEOFF.
"""

from __future__ import annotations

import json
import socket
import sys
import time

from pymavlink.dialects.v20 import common as mavlink

HOME_ALT_M = 488.0
PX4_HOLD = 3 << 24 | 4 << 16


def main() -> int:
    port = int(sys.argv[1])
    delay_s = float(sys.argv[2]) if len(sys.argv) > 2 else 2.0
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    dest = ("127.0.0.1", port)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    armed = False
    start = time.monotonic()

    def send(msg) -> None:
        sock.sendto(msg.pack(mav), dest)

    while time.monotonic() - start < 30.0:
        now = time.monotonic() - start
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        )
        send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_QUADROTOR,
                mavlink.MAV_AUTOPILOT_PX4,
                base,
                PX4_HOLD,
                mavlink.MAV_STATE_STANDBY,
                3,
            )
        )
        send(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_ON_GROUND))
        ms = int(now * 1000)
        send(mavlink.MAVLink_local_position_ned_message(ms, 0, 0, 0, 0, 0, 0))
        send(mavlink.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0))
        if now >= delay_s:
            alt_mm = int(HOME_ALT_M * 1000)
            send(
                mavlink.MAVLink_home_position_message(
                    int(47.4 * 1e7), int(8.5 * 1e7), alt_mm, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
                )
            )
            send(
                mavlink.MAVLink_global_position_int_message(
                    ms, int(47.4 * 1e7), int(8.5 * 1e7), alt_mm, 0, 0, 0, 0, 0
                )
            )
        deadline = time.monotonic() + 0.05
        while time.monotonic() < deadline:
            try:
                data, addr = sock.recvfrom(65536)
            except TimeoutError:
                break
            for msg in mav.parse_buffer(data) or []:
                if msg.get_type() != "COMMAND_LONG":
                    continue
                hdr = msg._header
                send(
                    mavlink.MAVLink_command_ack_message(
                        msg.command,
                        mavlink.MAV_RESULT_ACCEPTED,
                        0,
                        0,
                        hdr.srcSystem,
                        hdr.srcComponent,
                    )
                )
                print(
                    json.dumps(
                        {
                            "command": msg.command,
                            "param7": repr(msg.param7),
                            "home_sent": now >= delay_s,
                        }
                    ),
                    flush=True,
                )
                if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                    armed = msg.param1 == 1.0
                if msg.command == mavlink.MAV_CMD_NAV_TAKEOFF:
                    return 0
    return 1


if __name__ == "__main__":
    sys.exit(main())
