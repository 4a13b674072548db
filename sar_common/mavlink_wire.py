"""MAVLink 2 packing and parsing with pymavlink's bytes and messages, at a fraction of its cost.

Both sides use it: the vehicle (``uav_sar_sim.mavlink.codec``) and the agent's client
(``agents.mavlink_connection``), which imports nothing of the simulator. With it
comes ``ChunkParser``: a chunk of whole, valid, unsigned MAVLink 2 packets is
decoded here; anything else goes through pymavlink's own stream parser untouched.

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


def _whole_packets(data: bytes) -> list[mavlink.MAVLink_message] | None:
    """The messages of a chunk of whole, clean MAVLink 2 packets; None for anything else."""
    n = len(data)
    if n < 12:
        return None
    if not isinstance(data, (bytes, bytearray)):
        data = bytes(data)
    view = memoryview(data)
    reversed_bits = memoryview(data.translate(_REV8))
    out = []
    i = 0
    while i < n:
        if data[i] != 0xFD or n - i < 12 or data[i + 2] or data[i + 3]:
            return None
        end = i + 12 + data[i + 1]
        if end > n:
            return None
        msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        cls = _MAP.get(msg_id)
        if cls is None:
            return None
        crc = data[end - 2] | data[end - 1] << 8
        r = _crc_hqx(_EXTRA[cls.crc_extra], _crc_hqx(reversed_bits[i + 1 : end - 2], 0xFFFF))
        if _REV8[r & 0xFF] << 8 | _REV8[r >> 8] != crc:
            return None
        try:
            out.append(decode(view[i:end], msg_id, crc))
        except Exception:
            return None
        i = end
    return out
