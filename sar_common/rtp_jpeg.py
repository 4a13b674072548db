"""JPEG frames over RTP (RFC 2435, RTP/AVP payload type 26), as standard players read them.

``RtpJpegPacketiser`` cuts one baseline JPEG file (three components, Y sampled 2x1 or 2x2
against Cb and Cr, the standard Huffman tables of JPEG Annex K.3: what ``cv2.imencode``
writes) into RTP packets: a 12-byte RTP header (RFC 3550: version 2, payload type 26, a
random SSRC, a sequence number per packet, the marker bit on a frame's last packet, a
90 kHz timestamp), the 8-byte main JPEG header (fragment offset, type 0 for 4:2:2 or 1 for
4:2:0, Q = 255, width and height in 8-pixel blocks) and, in each frame's first packet, the
quantization table header with the frame's two tables, then the entropy-coded scan. The
receiver rebuilds the JPEG headers from these fields alone; ``RtpJpegDepacketiser`` does
so (RFC 2435 appendix B), and ``sdp`` writes the session description a player opens.

Restart markers (types 64-127), 16-bit tables and any other JPEG are refused with a
``ValueError`` saying why: RFC 2435 cannot carry them.
"""

from __future__ import annotations

import secrets
import struct
from dataclasses import dataclass

PAYLOAD_TYPE = 26
CLOCK_HZ = 90_000
RTP_HEADER = struct.Struct(">BBHII")
RTP_VERSION_BYTE = 0x80  # version 2, no padding, no extension, no CSRC
MAIN_HEADER_SIZE = 8
QTABLE_HEADER = struct.Struct(">BBH")
Q_IN_BAND = 255  # the tables travel in each frame's first packet
DEFAULT_PACKET = 1400
MAX_DIMENSION = 2040  # 255 blocks of 8 pixels
MAX_OFFSET = 1 << 24

# The standard Huffman tables (JPEG Annex K.3): class/id, code counts by length, values.
_DC_VALUES = bytes(range(12))
_AC_LUMA_VALUES = bytes.fromhex(
    "01020300041105122131410613516107227114328191a1082342b1c11552d1f02433627282090a16"
    "1718191a25262728292a3435363738393a434445464748494a535455565758595a63646566676869"
    "6a737475767778797a838485868788898a92939495969798999aa2a3a4a5a6a7a8a9aab2b3b4b5b6"
    "b7b8b9bac2c3c4c5c6c7c8c9cad2d3d4d5d6d7d8d9dae1e2e3e4e5e6e7e8e9eaf1f2f3f4f5f6f7f8"
    "f9fa"
)
_AC_CHROMA_VALUES = bytes.fromhex(
    "000102031104052131061241510761711322328108144291a1b1c109233352f0156272d10a162434"
    "e125f11718191a262728292a35363738393a434445464748494a535455565758595a636465666768"
    "696a737475767778797a82838485868788898a92939495969798999aa2a3a4a5a6a7a8a9aab2b3b4"
    "b5b6b7b8b9bac2c3c4c5c6c7c8c9cad2d3d4d5d6d7d8d9dae2e3e4e5e6e7e8e9eaf2f3f4f5f6f7f8"
    "f9fa"
)
STANDARD_HUFFMAN: dict[int, tuple[bytes, bytes]] = {
    0x00: (bytes.fromhex("00010501010101010100000000000000"), _DC_VALUES),
    0x10: (bytes.fromhex("0002010303020403050504040000017d"), _AC_LUMA_VALUES),
    0x01: (bytes.fromhex("00030101010101010101010000000000"), _DC_VALUES),
    0x11: (bytes.fromhex("00020102040403040705040400010277"), _AC_CHROMA_VALUES),
}
_SAMPLING_TYPE = {0x21: 0, 0x22: 1}  # the Y component's H/V factors -> RFC 2435 type
_TYPE_SAMPLING = {t: hv for hv, t in _SAMPLING_TYPE.items()}
_BASELINE_SOF = 0xC0
_OTHER_SOF = frozenset({0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


@dataclass(frozen=True, slots=True)
class JpegScan:
    """What RFC 2435 carries of one JPEG file."""

    type: int
    width: int
    height: int
    tables: bytes  # the luma then the chroma quantization table, 64 bytes each, zigzag
    scan: bytes  # the entropy-coded data, without the EOI marker


def _segments(jpeg: bytes):
    """(marker, payload offset, payload length) of each header segment up to and with SOS."""
    if jpeg[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG file: no SOI marker")
    i = 2
    while True:
        while i < len(jpeg) and jpeg[i] == 0xFF and i + 1 < len(jpeg) and jpeg[i + 1] == 0xFF:
            i += 1  # fill bytes
        if i + 4 > len(jpeg) or jpeg[i] != 0xFF:
            raise ValueError(f"JPEG header broken at byte {i}")
        marker = jpeg[i + 1]
        length = int.from_bytes(jpeg[i + 2 : i + 4], "big")
        if length < 2 or i + 2 + length > len(jpeg):
            raise ValueError(f"JPEG segment 0x{marker:02X} at byte {i} runs past the file")
        yield marker, i + 4, length - 2
        if marker == 0xDA:
            return
        i += 2 + length


def parse_jpeg(jpeg: bytes) -> JpegScan:
    """The fields RFC 2435 needs from a baseline JPEG, or ValueError naming what it lacks."""
    qtables: dict[int, bytes] = {}
    sof: tuple[int, int, list[tuple[int, int, int]]] | None = None
    scan_start = -1
    for marker, at, n in _segments(jpeg):
        seg = jpeg[at : at + n]
        if marker == 0xDB:
            j = 0
            while j < len(seg):
                pq, tq = seg[j] >> 4, seg[j] & 0x0F
                if pq != 0:
                    raise ValueError("JPEG has a 16-bit quantization table; RTP/JPEG takes 8-bit")
                qtables[tq] = seg[j + 1 : j + 65]
                j += 65
        elif marker == _BASELINE_SOF:
            precision, height, width, count = struct.unpack_from(">BHHB", seg)
            if precision != 8:
                raise ValueError(f"JPEG of {precision}-bit samples; RTP/JPEG takes 8-bit")
            comps = [tuple(seg[6 + 3 * k : 9 + 3 * k]) for k in range(count)]
            sof = (width, height, comps)
        elif marker in _OTHER_SOF:
            raise ValueError(f"JPEG is not baseline (SOF 0x{marker:02X}); RTP/JPEG takes baseline")
        elif marker == 0xC4:
            j = 0
            while j < len(seg):
                tc_th, bits = seg[j], seg[j + 1 : j + 17]
                vals = seg[j + 17 : j + 17 + sum(bits)]
                if STANDARD_HUFFMAN.get(tc_th) != (bits, vals):
                    raise ValueError(
                        f"JPEG Huffman table 0x{tc_th:02X} is not the standard one (Annex K.3); "
                        "RTP/JPEG receivers assume the standard tables (no optimised coding)"
                    )
                j += 17 + len(vals)
        elif marker == 0xDD:
            if int.from_bytes(seg[:2], "big"):
                raise ValueError("JPEG has restart markers (DRI); this packetiser sends types 0/1")
        elif marker == 0xDA:
            scan_start = at + n
    if sof is None:
        raise ValueError("JPEG has no baseline frame header (SOF0)")
    width, height, comps = sof
    if len(comps) != 3:
        raise ValueError(
            f"JPEG of {len(comps)} component(s); RTP/JPEG carries three (Y, Cb, Cr): "
            "encode a grey image as colour"
        )
    (_, y_hv, y_tq), (_, cb_hv, cb_tq), (_, cr_hv, cr_tq) = comps
    if y_hv not in _SAMPLING_TYPE or cb_hv != 0x11 or cr_hv != 0x11:
        raise ValueError(
            f"JPEG sampling Y 0x{y_hv:02X}, Cb 0x{cb_hv:02X}, Cr 0x{cr_hv:02X}; "
            "RTP/JPEG takes 4:2:2 (Y 2x1) or 4:2:0 (Y 2x2) with Cb, Cr 1x1"
        )
    if cb_tq != cr_tq or y_tq == cb_tq or y_tq not in qtables or cb_tq not in qtables:
        raise ValueError("JPEG quantization tables: RTP/JPEG needs one for Y and one for Cb, Cr")
    for name, size in (("width", width), ("height", height)):
        if size % 8 or not 8 <= size <= MAX_DIMENSION:
            raise ValueError(
                f"JPEG {name} {size}: RTP/JPEG carries multiples of 8 up to {MAX_DIMENSION}"
            )
    end = len(jpeg) - 2 if jpeg.endswith(b"\xff\xd9") else len(jpeg)
    if scan_start < 0 or end <= scan_start:
        raise ValueError("JPEG has no scan data")
    return JpegScan(
        _SAMPLING_TYPE[y_hv], width, height, qtables[y_tq] + qtables[cb_tq], jpeg[scan_start:end]
    )


def timestamp_90k(time_s: float) -> int:
    """A capture time in seconds as a 32-bit 90 kHz RTP timestamp (wraps every 13.3 h)."""
    return round(time_s * CLOCK_HZ) & 0xFFFFFFFF


def _check_packet_size(max_packet: int) -> None:
    overhead = RTP_HEADER.size + MAIN_HEADER_SIZE + QTABLE_HEADER.size + 128
    if max_packet < overhead + 64:
        raise ValueError(
            f"RTP packet size {max_packet} leaves no room for data (at least {overhead + 64})"
        )


class RtpJpegPacketiser:
    """JPEG frames in, RTP packets of at most ``max_packet`` bytes out (one SSRC, one
    sequence of numbers across frames)."""

    def __init__(
        self,
        max_packet: int = DEFAULT_PACKET,
        ssrc: int | None = None,
        first_seq: int | None = None,
    ) -> None:
        _check_packet_size(max_packet)
        self.max_packet = max_packet
        self.ssrc = secrets.randbits(32) if ssrc is None else ssrc & 0xFFFFFFFF
        self.seq = secrets.randbits(16) if first_seq is None else first_seq & 0xFFFF

    def packetise(self, jpeg: bytes, timestamp: int, max_packet: int | None = None) -> list[bytes]:
        """The packets of one frame; ``timestamp`` is its 90 kHz RTP timestamp, ``max_packet``
        overrides the packet size for this frame."""
        if max_packet is None:
            max_packet = self.max_packet
        else:
            _check_packet_size(max_packet)
        frame = parse_jpeg(jpeg)
        if len(frame.scan) >= MAX_OFFSET:
            raise ValueError(f"JPEG scan of {len(frame.scan)} bytes: RTP/JPEG offsets are 24-bit")
        qheader = QTABLE_HEADER.pack(0, 0, len(frame.tables)) + frame.tables
        room = max_packet - RTP_HEADER.size - MAIN_HEADER_SIZE
        ts = timestamp & 0xFFFFFFFF
        packets = []
        offset, scan = 0, frame.scan
        blocks = (frame.width // 8, frame.height // 8)
        while offset < len(scan):
            extra = qheader if offset == 0 else b""
            take = min(room - len(extra), len(scan) - offset)
            last = offset + take == len(scan)
            rtp = RTP_HEADER.pack(
                RTP_VERSION_BYTE,
                (0x80 if last else 0) | PAYLOAD_TYPE,
                self.seq,
                ts,
                self.ssrc,
            )
            main = struct.pack(">I", offset)  # type-specific 0, then the 24-bit offset
            main += bytes((frame.type, Q_IN_BAND, *blocks))
            packets.append(rtp + main + extra + scan[offset : offset + take])
            self.seq = (self.seq + 1) & 0xFFFF
            offset += take
        return packets


@dataclass(frozen=True, slots=True)
class RtpPacket:
    """The RTP header fields of one packet and its payload."""

    marker: bool
    payload_type: int
    seq: int
    timestamp: int
    ssrc: int
    payload: bytes


def parse_rtp(packet: bytes) -> RtpPacket:
    """An RTP packet's header (RFC 3550), or ValueError when it is not one."""
    if len(packet) < RTP_HEADER.size:
        raise ValueError(f"RTP packet of {len(packet)} bytes is shorter than its header")
    b0, b1, seq, ts, ssrc = RTP_HEADER.unpack_from(packet)
    if b0 >> 6 != 2:
        raise ValueError(f"RTP version {b0 >> 6}, expected 2")
    start = RTP_HEADER.size + 4 * (b0 & 0x0F)
    if b0 & 0x10:
        if len(packet) < start + 4:
            raise ValueError("RTP header extension runs past the packet")
        start += 4 + 4 * int.from_bytes(packet[start + 2 : start + 4], "big")
    end = len(packet) - (packet[-1] if b0 & 0x20 else 0)
    if start > end:
        raise ValueError("RTP header runs past the packet")
    return RtpPacket(bool(b1 & 0x80), b1 & 0x7F, seq, ts, ssrc, packet[start:end])


def _marker(code: int, body: bytes) -> bytes:
    return bytes((0xFF, code)) + struct.pack(">H", len(body) + 2) + body


def make_jpeg(type_: int, width: int, height: int, tables: bytes, scan: bytes) -> bytes:
    """A JPEG file from RFC 2435's fields: the headers a receiver rebuilds (appendix B)."""
    if type_ not in _TYPE_SAMPLING or len(tables) != 128:
        raise ValueError(f"RTP/JPEG type {type_} with {len(tables)} table bytes: not supported")
    dqt = _marker(0xDB, b"\x00" + tables[:64] + b"\x01" + tables[64:])
    comps = bytes((1, _TYPE_SAMPLING[type_], 0, 2, 0x11, 1, 3, 0x11, 1))
    sof = _marker(0xC0, struct.pack(">BHHB", 8, height, width, 3) + comps)
    dht = b"".join(
        _marker(0xC4, bytes((tc_th,)) + bits + vals)
        for tc_th, (bits, vals) in STANDARD_HUFFMAN.items()
    )
    sos = _marker(0xDA, bytes((3, 1, 0x00, 2, 0x11, 3, 0x11, 0, 63, 0)))
    return b"\xff\xd8" + dqt + sof + dht + sos + scan + b"\xff\xd9"


@dataclass(frozen=True, slots=True)
class RtpFrame:
    """One reassembled frame: its RTP timestamp and a JPEG file."""

    timestamp: int
    jpeg: bytes


class RtpJpegDepacketiser:
    """RTP/JPEG packets in, JPEG files out. A frame is complete when the packet with the
    marker bit came and its fragments cover the scan from offset 0 without a gap; a packet
    of a newer timestamp drops an incomplete frame (counted in ``dropped``), and packets
    that are not RTP/JPEG count in ``bad``."""

    def __init__(self) -> None:
        self._timestamp: int | None = None
        self._fragments: dict[int, bytes] = {}
        self._header: tuple[int, int, int] | None = None
        self._tables = b""
        self._end = -1
        self.bad = 0
        self.dropped = 0

    def feed(self, packet: bytes) -> RtpFrame | None:
        """One packet; the frame it completes, if any."""
        try:
            rtp = parse_rtp(packet)
        except ValueError:
            self.bad += 1
            return None
        body = rtp.payload
        if rtp.payload_type != PAYLOAD_TYPE or len(body) < MAIN_HEADER_SIZE:
            self.bad += 1
            return None
        offset = int.from_bytes(body[1:4], "big")
        type_, q, w, h = body[4:8]
        data = body[MAIN_HEADER_SIZE:]
        if rtp.timestamp != self._timestamp:
            if self._fragments:
                self.dropped += 1
            self._timestamp, self._fragments, self._end = rtp.timestamp, {}, -1
            self._header, self._tables = None, b""
        if offset == 0:
            if q >= 128:
                if len(data) < QTABLE_HEADER.size:
                    self.bad += 1
                    return None
                _, precision, length = QTABLE_HEADER.unpack_from(data)
                if precision != 0 or length != 128 or len(data) < 4 + length:
                    self.bad += 1
                    return None
                self._tables = data[4 : 4 + length]
                data = data[4 + length :]
            else:
                self.bad += 1  # tables from Q < 128 are not supported; the sender uses 255
                return None
            self._header = (type_, w * 8, h * 8)
        self._fragments[offset] = data
        if rtp.marker:
            self._end = offset + len(data)
        if self._end < 0 or self._header is None:
            return None
        chunks, at = [], 0
        for off in sorted(self._fragments):
            if off != at:
                return None
            chunks.append(self._fragments[off])
            at += len(self._fragments[off])
        if at != self._end:
            return None
        type_, width, height = self._header
        self._fragments = {}
        try:
            jpeg = make_jpeg(type_, width, height, self._tables, b"".join(chunks))
        except ValueError:
            self.bad += 1
            return None
        return RtpFrame(rtp.timestamp, jpeg)


def sdp(port: int, address: str = "127.0.0.1", name: str = "uav-sar-sim camera") -> str:
    """The session description of an RTP/JPEG stream sent to ``address:port``."""
    if not 1 <= port <= 65535:
        raise ValueError(f"RTP port {port} outside 1..65535")
    return (
        "v=0\r\n"
        f"o=- 0 0 IN IP4 {address}\r\n"
        f"s={name}\r\n"
        f"c=IN IP4 {address}\r\n"
        "t=0 0\r\n"
        f"m=video {port} RTP/AVP {PAYLOAD_TYPE}\r\n"
        f"a=rtpmap:{PAYLOAD_TYPE} JPEG/{CLOCK_HZ}\r\n"
        "a=recvonly\r\n"
    )
