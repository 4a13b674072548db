"""The fast MAVLink packing and decoding give pymavlink's bytes and messages exactly.

Every message of the common dialect, with random field values (and mostly-zero
ones, so that MAVLink 2's trailing-zero trimming is exercised), is packed by
pymavlink and by ``sar_common.mavlink_wire`` (which the vehicle and the client
share) and decoded by both; the client's chunk parser gives
what pymavlink's stream parser gives for clean chunks and bad ones; a
telemetry frame of a fixed vehicle state is compared message by message with
``MAVLink_*_message(...).pack(mav)`` at the same sequence numbers, and so is
every packet both ends write in a short lockstep episode.
"""

from __future__ import annotations

import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sar_common import mavlink_wire as wire
from sar_common.mavlink_wire import ChunkParser, PacketScanner
from uav_sar_sim.mavlink.codec import Outbox
from uav_sar_sim.mavlink.telemetry_requested import ProtocolVersionMessage

_INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)


def _value(rng: random.Random, ftype: str, n: int, zeros: bool) -> object:
    if ftype == "char":
        k = 0 if zeros else rng.randint(0, n or 1)
        return bytes(rng.randint(33, 126) for _ in range(k))

    def one() -> object:
        if zeros and rng.random() < 0.7:
            return 0
        if ftype in ("float", "double"):
            return rng.choice([rng.uniform(-1e3, 1e3), float("nan"), float("inf"), 0.0])
        lo, hi = _INT_RANGES[ftype]
        return rng.randint(lo, hi)

    return [one() for _ in range(n)] if n else one()


def random_message(cls: type, rng: random.Random, zeros: bool) -> mavlink.MAVLink_message:
    """A message of ``cls`` with random field values (``zeros``: most of them 0)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    return cls(
        *[
            _value(rng, t, lengths[f], zeros)
            for f, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)
        ]
    )


def same_message(a: mavlink.MAVLink_message, b: mavlink.MAVLink_message) -> None:
    """Every attribute equal (NaN equal to NaN) and of the same type, headers included."""
    va, vb = dict(vars(a)), dict(vars(b))
    assert vars(va.pop("_header")) == vars(vb.pop("_header"))
    assert va.keys() == vb.keys()
    for key, x in va.items():
        y = vb[key]
        assert type(x) is type(y), key
        if isinstance(x, list):
            assert len(x) == len(y), key
            assert all(v == w or (v != v and w != w) for v, w in zip(x, y, strict=True)), key
        else:
            assert x == y or (x != x and y != y), key


@pytest.mark.parametrize("cls", CLASSES, ids=[c.msgname for c in CLASSES])
def test_pack_and_decode_match_pymavlink(cls: type) -> None:
    rng = random.Random(cls.id)
    for k in range(6):
        msg = random_message(cls, rng, zeros=k % 2 == 1)
        system, component, seq = rng.randint(1, 255), rng.randint(0, 255), rng.randint(0, 255)
        mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        mav.seq = seq
        want = msg.pack(mav)
        assert wire.pack(msg, mav) == want
        crc = want[-2] | want[-1] << 8
        assert wire.checksum(want[1:-2], cls.crc_extra) == crc
        same_message(wire.decode(want, cls.id, crc), mavlink.MAVLink(None).decode(bytearray(want)))


def test_pack_refuses_what_pymavlink_refuses() -> None:
    msg = mavlink.MAVLink_attitude_message(-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(struct.error):
        msg.pack(mavlink.MAVLink(None))
    with pytest.raises(struct.error):
        wire.pack(msg, mavlink.MAVLink(None))


class _Sink:
    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.chunks.append(data)


def _fixed_frame() -> list[tuple[mavlink.MAVLink_message, int]]:
    """One lockstep frame of a fixed vehicle state, as (message, source component)."""
    m = mavlink
    return [
        (m.MAVLink_heartbeat_message(2, 12, 157, 393216, 4, 3), 1),
        (m.MAVLink_sys_status_message(*([0x3F] * 3), 37, 15800, 1234, 87, 0, 5, 0, 0, 0, 0), 1),
        (m.MAVLink_extended_sys_state_message(0, 2), 1),
        (
            m.MAVLink_battery_status_message(
                0, 0, 1, 32767, [15800] + [65535] * 9, 1234, 812, 9001, 87, 4000, 1, [0] * 4, 0, 0
            ),
            1,
        ),
        (m.MAVLink_attitude_message(12300, 0.01, -0.02, 1.5, 0.001, 0.0, -0.3), 1),
        (
            m.MAVLink_global_position_int_message(
                12300, 473977418, 85455939, 498000, 10000, 120, -35, 2, 8594
            ),
            1,
        ),
        (
            m.MAVLink_obstacle_distance_message(
                123000000, 0, [2001] * 30 + [455, 412] + [2001] * 40, 0, 10, 2000, 5.0, 0.0, 12
            ),
            1,
        ),
        (
            m.MAVLink_follow_target_message(
                12300, 3, 473978000, 85456000, 488.0, [0.1, -0.2, 0.0], [0.0] * 3,
                [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 1,
            ),
            26,
        ),
        (m.MAVLink_local_position_ned_message(12300, 1.25, -3.5, -10.0, 0.1, 0.2, -0.05), 1),
    ]  # fmt: skip


def test_a_telemetry_frame_is_pymavlinks_bytes_in_order() -> None:
    sink = _Sink()
    box = Outbox(sink, system_id=1)
    packers = {c: mavlink.MAVLink(None, srcSystem=1, srcComponent=c) for c in (1, 26)}
    for p in packers.values():
        p.seq = 250  # the sequence numbers wrap inside the frame
    for c in packers:
        box.packer(c).seq = 250
    want = b""
    for _ in range(3):
        for msg, comp in _fixed_frame():
            box.send(msg, comp)
            want += msg.pack(packers[comp])
            packers[comp].seq = (packers[comp].seq + 1) & 0xFF
        box.flush()
    assert b"".join(sink.chunks) == want
    assert all(len(c) <= box.max_datagram for c in sink.chunks)
    decoded = PacketScanner().decode(want)
    ref = mavlink.MAVLink(None)
    assert len(decoded) == 3 * len(_fixed_frame())
    for got, expect in zip(decoded, ref.parse_buffer(want), strict=True):
        same_message(got, expect)


def _frame_bytes() -> bytes:
    packers = {c: mavlink.MAVLink(None, srcSystem=1, srcComponent=c) for c in (1, 26)}
    out = b""
    for msg, comp in _fixed_frame():
        out += msg.pack(packers[comp])
        packers[comp].seq += 1
    return out


def _parsed_alike(chunks: list[bytes]) -> None:
    """The client's parser and pymavlink's give the same messages and counters, chunk by
    chunk (a stream's pieces included)."""
    ref = mavlink.MAVLink(None)
    ref.robust_parsing = True
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    parser = ChunkParser(mav)
    for chunk in chunks:
        want = ref.parse_buffer(chunk)
        got = parser.parse(chunk)
        assert (got is None) == (want is None)
        for a, b in zip(got or [], want or [], strict=True):
            if isinstance(b, mavlink.MAVLink_bad_data):
                assert type(a) is type(b) and a.data == b.data and a.reason == b.reason
            else:
                same_message(a, b)
        for name in ("total_packets_received", "total_bytes_received", "total_receive_errors"):
            assert getattr(mav, name) == getattr(ref, name), name
        assert mav.buf_len() == ref.buf_len()
        assert mav.expected_length == ref.expected_length


def test_the_client_parses_chunks_as_pymavlink_does() -> None:
    frame = _frame_bytes()
    bad_crc = bytearray(frame)
    bad_crc[20] ^= 0xFF
    v1 = mavlink.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(
        mavlink.MAVLink(None, 1, 1), force_mavlink1=True
    )
    unknown = bytearray(frame[:40])
    unknown[7] = 0xFE  # an id no dialect message has
    _parsed_alike([frame, frame, b"\x00garbage" + frame, frame])
    _parsed_alike([frame[:100], frame[100:], frame, frame[:5], frame[5:] + frame])
    _parsed_alike([bytes(bad_crc), frame, v1 + frame, bytes(unknown), frame])
    _parsed_alike([frame + b"\xfd\x09", frame, b"", b"\xfe", frame])
    rng = random.Random(7)
    stream = frame * 20
    cuts = sorted(rng.sample(range(1, len(stream)), 40))
    _parsed_alike([stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)])


def test_clean_chunks_take_the_fast_path() -> None:
    parser = ChunkParser(mavlink.MAVLink(None))
    frame = _frame_bytes()
    for _ in range(3):
        assert len(parser.parse(frame)) == len(_fixed_frame())
    assert len(parser.parse(frame[:50])) == 1  # a whole HEARTBEAT, then a cut packet
    assert (parser.fast_chunks, parser.slow_chunks) == (3, 1)


def test_messages_of_other_classes_are_packed_by_their_own_pack() -> None:
    msg = ProtocolVersionMessage(200, 100, 200)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    assert wire.pack(msg, mav) == msg.pack(mav)


def test_an_episodes_packets_are_what_pymavlink_packs_for_their_fields(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every packet both ends write in a short lockstep episode is, byte for byte, what
    pymavlink packs for the fields it carries at its sequence number (no physics value
    is pinned: the expected bytes come from each packet's own fields)."""
    from agents.link.mavlink_client import MavlinkClient, VelocitySetpoint
    from agents.sim.sim_world import SimWorldControl
    from uav_sar_sim.mavlink import start_in_process
    from uav_sar_sim.mavlink.link import MemoryEndpoint

    written: list[bytes] = []

    class Recording(MemoryEndpoint):
        def write(self, data: bytes) -> None:
            written.append(bytes(data))
            super().write(data)

    vehicle, end = start_in_process("e2", 3, lockstep=True, client_type=Recording)
    vehicle_write = vehicle.link.write

    def record_vehicle(data: bytes) -> None:
        written.append(bytes(data))
        vehicle_write(data)

    monkeypatch.setattr(vehicle.link, "write", record_vehicle)
    client = MavlinkClient(end, lockstep=True)
    try:
        client.connect(timeout_s=10.0)
        t = SimWorldControl(client).reset(airborne=True, offboard=True)
        for k in range(30):
            t = client.step(VelocitySetpoint(0.5 * (k % 3), -0.2, 0.1, t.yaw))
    finally:
        client.close()
        vehicle.close()
    ref = mavlink.MAVLink(None)
    seen = set()
    for chunk in written:
        for msg in ref.parse_buffer(chunk) or []:
            assert not isinstance(msg, mavlink.MAVLink_bad_data)
            hdr = msg._header
            cls = type(msg)
            args = [
                getattr(msg, f"_{f}_raw") if t == "char" else getattr(msg, f)
                for f, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)
            ]
            mav = mavlink.MAVLink(None, srcSystem=hdr.srcSystem, srcComponent=hdr.srcComponent)
            mav.seq = hdr.seq
            assert cls(*args).pack(mav) == bytes(msg.get_msgbuf()), msg.get_type()
            seen.add(msg.get_type())
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "OBSTACLE_DISTANCE", "FOLLOW_TARGET"} <= seen
    assert {"SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG", "COMMAND_ACK"} <= seen
