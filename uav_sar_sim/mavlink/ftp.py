"""MAVLink FTP (FILE_TRANSFER_PROTOCOL) answered at once: the vehicle has no files.

Ground stations and libraries try FTP first for parameters and metadata
(MAVProxy's ``@PARAM/param.pck``, MAVSDK's parameter cache and component
metadata) and wait for a timeout before falling back to the plain protocols.
Every request gets its answer in one reply instead, as the FTP specification
says: NAK FileNotFound for a path to read, NAK FailErrno EROFS for anything
that would write, NAK InvalidSession for a session that was never opened,
ACK for terminating or resetting sessions, NAK UnknownCommand otherwise.
"""

from __future__ import annotations

import errno
import struct

from pymavlink.dialects.v20 import common as mavlink

# opcodes
TERMINATE_SESSION, RESET_SESSIONS, LIST_DIRECTORY, OPEN_FILE_RO = 1, 2, 3, 4
READ_FILE, CREATE_FILE, WRITE_FILE, REMOVE_FILE = 5, 6, 7, 8
CREATE_DIRECTORY, REMOVE_DIRECTORY, OPEN_FILE_WO, TRUNCATE_FILE = 9, 10, 11, 12
RENAME, CALC_FILE_CRC32, BURST_READ_FILE = 13, 14, 15
ACK, NAK = 128, 129

# NAK error codes (data[0]); FAIL_ERRNO carries the errno in data[1]
FAIL_ERRNO, INVALID_SESSION, UNKNOWN_COMMAND, FILE_NOT_FOUND = 2, 4, 7, 10

_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, offset
PAYLOAD_SIZE = 251

_READS = frozenset({LIST_DIRECTORY, OPEN_FILE_RO, CALC_FILE_CRC32})
_WRITES = frozenset(
    {CREATE_FILE, REMOVE_FILE, CREATE_DIRECTORY, REMOVE_DIRECTORY, OPEN_FILE_WO}
    | {TRUNCATE_FILE, RENAME}
)
_SESSION = frozenset({READ_FILE, WRITE_FILE, BURST_READ_FILE})


def answer(payload: bytes | list[int]) -> tuple[int, bytes]:
    """The reply opcode (ACK/NAK) and the reply payload (251 bytes) to a request payload."""
    raw = bytes(payload)[:PAYLOAD_SIZE].ljust(PAYLOAD_SIZE, b"\x00")
    seq, session, opcode, _, _, _, _, _ = _HEADER.unpack_from(raw)
    if opcode in (TERMINATE_SESSION, RESET_SESSIONS):
        reply, data = ACK, b""
    elif opcode in _READS:
        reply, data = NAK, bytes([FILE_NOT_FOUND])
    elif opcode in _WRITES:
        reply, data = NAK, bytes([FAIL_ERRNO, errno.EROFS])
    elif opcode in _SESSION:
        reply, data = NAK, bytes([INVALID_SESSION])
    else:
        reply, data = NAK, bytes([UNKNOWN_COMMAND])
    header = _HEADER.pack((seq + 1) & 0xFFFF, session, reply, len(data), opcode, 0, 0, 0)
    return reply, (header + data).ljust(PAYLOAD_SIZE, b"\x00")


def reply_message(
    msg: mavlink.MAVLink_file_transfer_protocol_message,
) -> mavlink.MAVLink_file_transfer_protocol_message:
    """FILE_TRANSFER_PROTOCOL answering ``msg`` to its sender."""
    _, payload = answer(msg.payload)
    return mavlink.MAVLink_file_transfer_protocol_message(
        0, msg._header.srcSystem, msg._header.srcComponent, list(payload)
    )
