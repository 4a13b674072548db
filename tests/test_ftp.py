"""MAVLink FTP: every request is answered at once, so clients fall back without a timeout."""

from __future__ import annotations

import errno
import struct

import pytest
from gcs_harness import memory_vehicle
from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.mavlink import ftp

HEADER = struct.Struct("<HBBBBBBI")


def request(seq: int, opcode: int, data: bytes = b"", session: int = 0) -> list[int]:
    head = HEADER.pack(seq, session, opcode, len(data), 0, 0, 0, 0)
    return list((head + data).ljust(251, b"\x00"))


@pytest.mark.parametrize(
    ("opcode", "data", "reply", "error"),
    [
        (ftp.OPEN_FILE_RO, b"@PARAM/param.pck\x00", ftp.NAK, [ftp.FILE_NOT_FOUND]),
        (ftp.LIST_DIRECTORY, b"/\x00", ftp.NAK, [ftp.FILE_NOT_FOUND]),
        (ftp.CREATE_FILE, b"/x\x00", ftp.NAK, [ftp.FAIL_ERRNO, errno.EROFS]),
        (ftp.READ_FILE, b"", ftp.NAK, [ftp.INVALID_SESSION]),
        (ftp.BURST_READ_FILE, b"", ftp.NAK, [ftp.INVALID_SESSION]),
        (ftp.RESET_SESSIONS, b"", ftp.ACK, []),
        (99, b"", ftp.NAK, [ftp.UNKNOWN_COMMAND]),
    ],
)
def test_pymavlink_ftp_request_is_answered_at_once(opcode, data, reply, error) -> None:
    vehicle, gcs = memory_vehicle()
    try:
        gcs.poll()
        gcs.send(mavlink.MAVLink_file_transfer_protocol_message(0, 1, 1, request(41, opcode, data)))
        answer = gcs.wait_type("FILE_TRANSFER_PROTOCOL", timeout=0.5)
        assert (answer.target_system, answer.target_component) == (255, 190)
        seq, _, op, size, req, _, _, _ = HEADER.unpack_from(bytes(answer.payload))
        assert (seq, op, req, size) == (42, reply, opcode, len(error))
        assert list(answer.payload[12 : 12 + size]) == error
    finally:
        vehicle.close()


def test_ftp_for_another_component_is_not_answered() -> None:
    vehicle, gcs = memory_vehicle()
    try:
        gcs.poll()
        msg = mavlink.MAVLink_file_transfer_protocol_message(0, 1, 77, request(1, ftp.OPEN_FILE_RO))
        gcs.send(msg)
        assert not [m for m in gcs.poll(0.1) if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    finally:
        vehicle.close()
