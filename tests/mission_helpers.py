"""Mission items, uploads and lockstep flying for the mission tests (pymavlink, in memory)."""

from __future__ import annotations

import math

from conftest import open_field
from gcs_harness import STEP, WORLD, Gcs, MemoryTransport
from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.mavlink import start_in_process

m = mavlink
NAN = math.nan
REL = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def open_vehicle(seed: int = 3, **kw):
    """A lockstep vehicle in memory over a field without cylinders; (vehicle, Gcs)."""
    vehicle, endpoint = start_in_process(open_field("e1"), seed=seed, lockstep=True, **kw)
    gcs = Gcs(MemoryTransport(endpoint))
    gcs.poll()
    return vehicle, gcs


def item(seq, lat_e7, lon_e7, z=10.0, cmd=m.MAV_CMD_NAV_WAYPOINT, frame=REL, p=(0, 0, 0, NAN),
         mission_type=m.MAV_MISSION_TYPE_MISSION):  # fmt: skip
    """A MISSION_ITEM_INT for system 1, component 1."""
    return m.MAVLink_mission_item_int_message(
        1, 1, seq, frame, cmd, 0, 1, *p, lat_e7, lon_e7, z, mission_type
    )


def at(vehicle, north: float, east: float) -> tuple[int, int]:
    """degE7 of a point ``north``, ``east`` metres from the vehicle's start."""
    n0, e0 = vehicle.autopilot.home_ned[:2]
    return vehicle.geo.to_global_e7(n0 + north, e0 + east)


def upload(gcs, items, mission_type=m.MAV_MISSION_TYPE_MISSION):
    """Upload ``items`` (answering every request); the final MISSION_ACK."""
    gcs.send(m.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    for it in items:
        req = gcs.wait(
            lambda x: x.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"), what="request"
        )
        if req.get_type() == "MISSION_ACK":
            return req
        assert req.seq == it.seq and req.mission_type == mission_type, req
        gcs.send(it)
    return gcs.wait_type("MISSION_ACK")


def download(gcs, mission_type=m.MAV_MISSION_TYPE_MISSION, legacy=False):
    """Download a store: its items (MISSION_ITEM_INT, or MISSION_ITEM when ``legacy``)."""
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, mission_type))
    count = gcs.wait_type("MISSION_COUNT").count
    out = []
    for seq in range(count):
        if legacy:
            gcs.send(m.MAVLink_mission_request_message(1, 1, seq, mission_type))
            out.append(gcs.wait_type("MISSION_ITEM"))
        else:
            gcs.send(m.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
            out.append(gcs.wait_type("MISSION_ITEM_INT"))
    gcs.send(m.MAVLink_mission_ack_message(1, 1, m.MAV_MISSION_ACCEPTED, mission_type))
    return out


def fly(gcs, steps: int, until=None, chunk: int = 5) -> list:
    """World-control STEP in chunks; every message received, until ``until(msgs)`` holds."""
    got: list = []
    for _ in range(0, steps, chunk):
        gcs.send(m.MAVLink_command_long_message(1, WORLD, STEP, 0, chunk, 0, 0, 0, 0, 0, 0))
        got += gcs.poll(0.5)
        if until is not None and until(got):
            return got
    if until is not None:
        raise AssertionError(f"condition not reached in {steps} steps")
    return got


def reached(msgs) -> list[int]:
    return [x.seq for x in msgs if x.get_type() == "MISSION_ITEM_REACHED"]
