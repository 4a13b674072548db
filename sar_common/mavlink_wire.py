"""MAVLink 2 packing and parsing with pymavlink's bytes and messages, at a fraction of its cost.

Both sides use it: the vehicle (``uav_sar_sim.mavlink.codec``, ``vehicle``) and the agent's
client (``agents.link.mavlink_connection``), which imports nothing of the simulator. One packet
scanner (``_frame_at``: start byte, length, flags, known id, CRC) serves two policies:
``PacketScanner`` (the vehicle's input) skips a byte after a bad candidate and retries;
``ChunkParser`` (the client's) decodes a chunk of whole, valid, unsigned MAVLink 2 packets
all at once and hands anything else to pymavlink's own stream parser untouched.

``pack`` gives the bytes of ``msg.pack(mav)`` (unsigned MAVLink 2: trailing zero
bytes of the payload cut, header, CRC with the message's CRC_EXTRA) from the
message class's own ``struct`` layout, without pymavlink's per-call header
object and byte-by-byte trimming. ``decode`` builds the same message object as
``MAVLink.decode`` from a packet whose length and CRC were already checked.
Each message class's field layout is worked out once and cached.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Callable, Sequence
from operator import attrgetter, itemgetter

from pymavlink.dialects.v20 import common as mavlink

_MAP = mavlink.mavlink_map
_Header = mavlink.MAVLink_header
_new = object.__new__
_HEADER = struct.Struct("<BBBBBBHB")
"""A MAVLink 2 header after its start byte: length, flags, seq, system, component, id."""
_CRC16 = struct.Struct("<H")
_header_pack = _HEADER.pack
_crc_pack = _CRC16.pack

_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
"""Each byte value with its bits in reverse order."""
_EXTRA = [bytes((_REV8[i],)) for i in range(256)]
_crc_hqx = binascii.crc_hqx


def _crc(data: bytes, extra: bytes) -> int:
    """CRC-16/MCRF4XX of ``data`` then the (bit-reversed) CRC_EXTRA byte ``extra``.

    MCRF4XX is CRC-CCITT with reflected bits: ``binascii.crc_hqx`` (plain C,
    byte by byte) over bit-reversed bytes, the result reversed. fastcrc, which
    pymavlink uses, is faster per call, but its AVX-512 code leaves the CPU
    slower for the simulator step that follows (measured: 7 calls between
    steps made the next ``Simulator.step()`` 20-70 us slower; these none).
    """
    r = _crc_hqx(extra, _crc_hqx(data.translate(_REV8), 0xFFFF))
    return _REV8[r & 0xFF] << 8 | _REV8[r >> 8]


def _payload_packer(cls: type) -> Callable[[mavlink.MAVLink_message], bytes]:
    """The struct packing of ``cls.pack``: fields in wire order, arrays spread, raw chars."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    names = []
    spread = []
    for i, name in enumerate(cls.ordered_fieldnames):
        if types[name] == "char":
            names.append(f"_{name}_raw")
        else:
            names.append(name)
            if lengths[name]:
                spread.append((i, lengths[name]))
    pack = cls.unpacker.pack
    get = attrgetter(*names)
    if len(names) == 1:
        return lambda msg: pack(get(msg))
    if not spread:
        return lambda msg: pack(*get(msg))
    runs = []
    start = 0
    for i, n in spread:
        if i > start:
            runs.append((start, i, 0))
        runs.append((i, i + 1, n))
        start = i + 1
    if start < len(names):
        runs.append((start, len(names), 0))

    def pack_spread(msg: mavlink.MAVLink_message) -> bytes:
        v = get(msg)
        values: list = []
        add = values.extend
        for a, b, n in runs:
            add(v[a][:n] if n else v[a:b])
        return pack(*values)

    return pack_spread


class _Layout:
    """What packing and decoding one message class needs, worked out once."""

    __slots__ = (
        "payload",
        "crc_extra",
        "id_lo",
        "id_hi",
        "size",
        "unpack",
        "unpack_from",
        "fields",
        "names",
        "base",
    )

    def __init__(self, cls: type) -> None:
        self.payload = _payload_packer(cls)
        self.crc_extra = _EXTRA[cls.crc_extra]
        self.id_lo = cls.id & 0xFFFF
        self.id_hi = cls.id >> 16
        self.size = cls.unpacker.size
        self.unpack = cls.unpacker.unpack
        self.unpack_from = cls.unpacker.unpack_from
        self.fields = _field_builder(cls)
        self.names = tuple(cls.fieldnames)
        self.base = _constant_attributes(cls, self)


def _arguments(lay: _Layout, unpacked: tuple) -> Sequence:
    return unpacked if lay.fields is None else lay.fields(unpacked)


_PER_PACKET = frozenset({"_header", "_payload", "_msgbuf", "_crc", "_signed"})


def _constant_attributes(cls: type, lay: _Layout) -> dict | None:
    """The attributes ``cls.__init__`` sets besides the fields and the packet's own, when
    they are constants (None for a class with char fields, whose ``__init__`` derives
    attributes from them); with them a message is built without calling ``__init__``."""
    if "char" in cls.fieldtypes:
        return None
    attrs = vars(cls(*_arguments(lay, lay.unpack(bytes(lay.size)))))
    names = set(lay.names)
    extra = set(attrs) - names - _PER_PACKET
    if not names <= set(attrs) or not all(k.startswith("_") for k in extra):
        return None
    return {k: attrs[k] for k in extra}


def _field_builder(cls: type) -> Callable[[tuple], Sequence] | None:
    """``MAVLink.decode``'s unpacked-tuple-to-constructor-arguments step for ``cls`` (None:
    the unpacked tuple is the arguments already)."""
    orders, lengths = cls.orders, cls.lengths
    chars = [i for i, t in enumerate(cls.fieldtypes) if t == "char"]
    if sum(lengths) == len(lengths):
        picks = [(o, 0) for o in orders]
    else:
        picks = [(sum(lengths[:o]), lengths[o] if lengths[o] > 1 else 0) for o in orders]
    if not chars and not any(n for _, n in picks):
        idx = [tip for tip, _ in picks]
        if idx == list(range(len(idx))):
            return None
        return itemgetter(*idx)

    def fields(t: tuple) -> list:
        out = [list(t[tip : tip + n]) if n else t[tip] for tip, n in picks]
        for i in chars:
            out[i] = out[i].rstrip(b"\x00")
        return out

    return fields


_LAYOUTS: dict[type, _Layout | None] = {}


def layout(cls: type) -> _Layout | None:
    """The cached layout of a message class of the dialect (None for any other class)."""
    if cls not in _LAYOUTS:
        ours = mavlink.mavlink_map.get(getattr(cls, "id", None)) is cls
        _LAYOUTS[cls] = _Layout(cls) if ours else None
    return _LAYOUTS[cls]


def checksum(data: bytes | bytearray | memoryview, crc_extra: int) -> int:
    """The MAVLink CRC of a packet's bytes after the start byte up to the checksum."""
    return _crc(bytes(data), _EXTRA[crc_extra])


def pack(msg: mavlink.MAVLink_message, mav: mavlink.MAVLink) -> bytes:
    """The bytes ``msg.pack(mav)`` gives (``mav``'s ``seq`` is not advanced).

    An unsigned MAVLink 2 packet of a dialect message is packed here and the
    message object is left as it was (no ``_header``, ``_msgbuf`` or ``_crc``
    set); a message of another class, or a signing ``mav``, goes to
    ``msg.pack``. Raises what the payload's ``struct`` raises for a field it
    cannot hold.
    """
    cls = type(msg)
    lay = _LAYOUTS[cls] if cls in _LAYOUTS else layout(cls)
    if lay is None or mav.signing.sign_outgoing:
        return msg.pack(mav)
    payload = lay.payload(msg)
    trimmed = payload.rstrip(b"\x00") or payload[:1]
    body = _header_pack(
        len(trimmed), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, lay.id_lo, lay.id_hi
    )
    body += trimmed
    return b"\xfd" + body + _crc_pack(_crc(body, lay.crc_extra))


def decode(
    packet: bytes | bytearray | memoryview, msg_id: int, crc: int
) -> mavlink.MAVLink_message:
    """The message ``MAVLink.decode`` makes of one whole, unsigned, CRC-checked MAVLink 2
    packet of a known ``msg_id`` (``crc``: its checksum as on the wire)."""
    cls = _MAP[msg_id]
    lay = _LAYOUTS.get(cls) or layout(cls)
    assert lay is not None
    buf = bytearray(packet)
    mlen = buf[1]
    size = lay.size
    if mlen >= size:
        values = lay.unpack_from(buf, 10)
    else:
        values = lay.unpack(bytes(buf[10 : 10 + mlen]) + bytes(size - mlen))
    if lay.fields is not None:
        values = lay.fields(values)
    header = _new(_Header)
    header.__dict__ = {
        "mlen": mlen,
        "seq": buf[4],
        "srcSystem": buf[5],
        "srcComponent": buf[6],
        "msgId": msg_id,
        "incompat_flags": buf[2],
        "compat_flags": buf[3],
    }
    base = lay.base
    if base is None:
        msg = cls(*values)
        msg._signed = False
        msg._msgbuf = buf
        msg._payload = buf[6:-2]
        msg._crc = crc
        msg._header = header
        return msg
    msg = _new(cls)
    attrs = base.copy()
    attrs.update(zip(lay.names, values, strict=True))
    attrs["_header"] = header
    attrs["_msgbuf"] = buf
    attrs["_payload"] = buf[6:-2]
    attrs["_crc"] = crc
    attrs["_signed"] = False
    msg.__dict__ = attrs
    return msg


class ChunkParser:
    """``MAVLink.parse_buffer`` of a pymavlink ``mav``, with a fast path for clean chunks.

    A chunk that is one or more whole MAVLink 2 packets, each unsigned, of a
    known message and with a good CRC, while ``mav`` holds no partial packet,
    is decoded by ``decode`` and counted in ``mav``'s totals as pymavlink
    counts it. Any other chunk (garbage, a cut packet, a TCP stream's piece, a
    bad CRC, MAVLink 1, signing, callbacks) goes to ``mav.parse_buffer`` whole,
    so the messages are those pymavlink gives in every case.
    """

    def __init__(self, mav: mavlink.MAVLink) -> None:
        self.mav = mav
        self.fast_chunks = 0
        self.slow_chunks = 0

    def parse(self, data: bytes) -> list[mavlink.MAVLink_message] | None:
        """The messages in ``data`` (None when there are none, as ``parse_buffer``)."""
        mav = self.mav
        msgs = None
        if (
            len(mav.buf) == mav.buf_index
            and mav.callback is None
            and mav.signing.secret_key is None
            and not mavlink.MAVLINK_IGNORE_CRC
        ):
            msgs = _whole_packets(data)
        if msgs is None:
            self.slow_chunks += 1
            return mav.parse_buffer(data)
        self.fast_chunks += 1
        mav.total_bytes_received += len(data)
        mav.total_packets_received += len(msgs)
        mav.expected_length = 12
        return msgs


STX_V2 = 0xFD
_SIGNED = 0x01
_SIGNATURE_LEN = 13
_V2_MIN = 12
"""Bytes of the shortest MAVLink 2 packet: start byte, 9 header bytes, checksum, no payload
(pymavlink's ``MAVLink.decode`` wants at least one payload byte: a packet that short fails
there, not here)."""
_V1_MIN = 8
TRUNCATED, BAD_FLAGS, UNKNOWN_ID, BAD_CRC = -1, -2, -3, -4
"""Why ``_frame_at`` found no packet at a start byte (its negative ``size``)."""


def _frame_at(data: bytes, rev: memoryview, i: int, n: int) -> tuple[int, int, int]:
    """(size, msg_id, crc) of the MAVLink 1 or 2 packet starting at ``data[i]``, a start
    byte; ``size`` is one of the negative reasons when there is none. ``rev`` is
    ``data`` with its bits reversed, for the CRC. A signed MAVLink 2 packet is taken
    (its signature is not checked); any other incompatibility flag is not."""
    if data[i] == STX_V2:
        if n - i < _V2_MIN:
            return TRUNCATED, 0, 0
        flags = data[i + 2]
        if flags & ~_SIGNED:
            return BAD_FLAGS, 0, 0
        body = 10 + data[i + 1]
        size = body + 2 + (_SIGNATURE_LEN if flags & _SIGNED else 0)
        msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
    else:
        if n - i < _V1_MIN:
            return TRUNCATED, 0, 0
        body = 6 + data[i + 1]
        size = body + 2
        msg_id = data[i + 5]
    if i + size > n:
        return TRUNCATED, msg_id, 0
    cls = _MAP.get(msg_id)
    if cls is None:
        return UNKNOWN_ID, msg_id, 0
    crc = data[i + body] | data[i + body + 1] << 8
    r = _crc_hqx(_EXTRA[cls.crc_extra], _crc_hqx(rev[i + 1 : i + body], 0xFFFF))
    if _REV8[r & 0xFF] << 8 | _REV8[r >> 8] != crc:
        return BAD_CRC, msg_id, crc
    return size, msg_id, crc


def _chunk(data: bytes | bytearray | memoryview) -> tuple[bytes | bytearray, memoryview]:
    """The chunk as bytes and its bit-reversed view (computed once per chunk)."""
    if not isinstance(data, (bytes, bytearray)):
        data = bytes(data)
    return data, memoryview(data.translate(_REV8))


def _whole_packets(data: bytes) -> list[mavlink.MAVLink_message] | None:
    """All or nothing: the messages of a chunk of whole, clean MAVLink 2 packets (unsigned,
    no flags, known ids, good CRCs, nothing between or after them); None for anything else."""
    n = len(data)
    if n < _V2_MIN:
        return None
    data, rev = _chunk(data)
    view = memoryview(data)
    out = []
    i = 0
    while i < n:
        if data[i] != STX_V2 or n - i < _V2_MIN or data[i + 2] or data[i + 3]:
            return None
        size, msg_id, crc = _frame_at(data, rev, i, n)
        if size < 0:
            return None
        try:
            out.append(decode(view[i : i + size], msg_id, crc))
        except Exception:
            return None
        i += size
    return out


class PacketScanner:
    """Skip a byte and retry: every valid MAVLink 1 and 2 packet of a chunk, counting the rest.

    pymavlink's own stream parser drops a whole packet's length of bytes when a CRC
    fails, which can swallow good packets that follow garbage. This scanner finds a
    start byte, checks length, flags and CRC (with the message's CRC_EXTRA) and only
    then decodes; a failed candidate costs one byte and the scan goes on. Each chunk
    is scanned on its own (a datagram is whole), so an unfinished packet at its end is
    dropped. Unsigned MAVLink 2 packets are decoded by ``decode``, others by pymavlink.
    """

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self.packets = 0
        self.bad_crc = 0
        self.unknown_ids = 0
        self.garbage_bytes = 0
        self.truncated = 0
        self.last_unknown_id = -1

    def decode(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """Every valid packet in ``data``, in order."""
        out: list[mavlink.MAVLink_message] = []
        n = len(data)
        if n == 0:
            return out
        data, rev = _chunk(data)
        i = 0
        find = data.find
        while i < n:
            a = find(b"\xfd", i)
            b = find(b"\xfe", i)
            j = b if a < 0 else a if b < 0 else min(a, b)
            if j < 0:
                self.garbage_bytes += n - i
                break
            self.garbage_bytes += j - i
            msg, size = self._candidate(data, rev, j, n)
            if msg is None:
                i = j + 1
                continue
            out.append(msg)
            i = j + size
        return out

    def _candidate(
        self, data: bytes, rev: memoryview, j: int, n: int
    ) -> tuple[mavlink.MAVLink_message | None, int]:
        size, msg_id, crc = _frame_at(data, rev, j, n)
        if size < 0:
            if size == TRUNCATED:
                self.truncated += 1
            elif size == UNKNOWN_ID:
                self.unknown_ids += 1
                self.last_unknown_id = msg_id
            elif size == BAD_CRC:
                self.bad_crc += 1
            return None, 0
        try:
            if data[j] == STX_V2 and not data[j + 2] & _SIGNED:
                msg = decode(data[j : j + size], msg_id, crc)
            else:
                msg = self._mav.decode(bytearray(data[j : j + size]))
        except Exception:
            self.bad_crc += 1
            return None, 0
        self.packets += 1
        return msg, size
