"""MAVLink framing on top of pymavlink: find packets in a chunk, check them, pack replies.

pymavlink's own stream parser drops a whole packet's length of bytes when a
CRC fails, which can swallow good packets that follow garbage. The decoder
here scans for a start byte, checks length and CRC (with the message's
CRC_EXTRA), and only then hands the packet to ``MAVLink.decode``; a failed
candidate costs one byte and the scan goes on. Each chunk is parsed on its own,
so bytes of an unfinished packet at the end of a chunk are dropped.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sar_common import mavlink_wire as wire

from .link import Link

STX_V2 = 0xFD
STX_V1 = 0xFE
_SIGNED = 0x01
_SIGNATURE_LEN = 13
_MAP = mavlink.mavlink_map


class FrameDecoder:
    """Decodes the MAVLink 1 and 2 packets of a byte chunk; counts what it throws away."""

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
        i = 0
        find = data.find
        while i < n:
            a = find(b"\xfd", i)
            b = find(b"\xfe", i)
            if a < 0:
                j = b
            elif b < 0:
                j = a
            else:
                j = a if a < b else b
            if j < 0:
                self.garbage_bytes += n - i
                break
            self.garbage_bytes += j - i
            i = j
            msg, size = self._candidate(data, j, n)
            if msg is None:
                i = j + 1
                continue
            out.append(msg)
            i = j + size
        return out

    def _candidate(self, data: bytes, j: int, n: int) -> tuple[mavlink.MAVLink_message | None, int]:
        if data[j] == STX_V2:
            if n - j < 12:
                self.truncated += 1
                return None, 0
            plen = data[j + 1]
            flags = data[j + 2]
            if flags & ~_SIGNED:
                return None, 0
            body = 10 + plen
            size = body + 2 + (_SIGNATURE_LEN if flags & _SIGNED else 0)
            msgid = data[j + 7] | data[j + 8] << 8 | data[j + 9] << 16
        else:
            if n - j < 8:
                self.truncated += 1
                return None, 0
            plen = data[j + 1]
            body = 6 + plen
            size = body + 2
            msgid = data[j + 5]
        if j + size > n:
            self.truncated += 1
            return None, 0
        cls = _MAP.get(msgid)
        if cls is None:
            self.unknown_ids += 1
            self.last_unknown_id = msgid
            return None, 0
        crc = data[j + body] | data[j + body + 1] << 8
        if wire.checksum(memoryview(data)[j + 1 : j + body], cls.crc_extra) != crc:
            self.bad_crc += 1
            return None, 0
        try:
            if size == body + 2 and data[j] == STX_V2:
                msg = wire.decode(data[j : j + size], msgid, crc)
            else:
                msg = self._mav.decode(bytearray(data[j : j + size]))
        except Exception:
            self.bad_crc += 1
            return None, 0
        self.packets += 1
        return msg, size


class Outbox:
    """Packs outgoing messages per source component and writes them in batched datagrams.

    Each component has its own pymavlink ``MAVLink`` packer (and so its own
    sequence number). ``flush()`` writes the queued packets to the link in
    chunks of at most ``max_datagram`` bytes.
    """

    def __init__(self, link: Link, system_id: int, max_datagram: int = 1400) -> None:
        self.link = link
        self.system_id = system_id
        self.max_datagram = max_datagram
        self._packers: dict[int, mavlink.MAVLink] = {}
        self._queue: list[bytes] = []
        self._size = 0
        self.sent_packets = 0
        self.pack_errors = 0

    def packer(self, component: int) -> mavlink.MAVLink:
        p = self._packers.get(component)
        if p is None:
            p = mavlink.MAVLink(None, srcSystem=self.system_id, srcComponent=component)
            self._packers[component] = p
        return p

    def send(self, msg: mavlink.MAVLink_message, component: int = 1) -> None:
        """Pack ``msg`` as coming from ``component`` and queue it (the bytes of
        ``msg.pack(packer)``, through ``wire.pack``)."""
        p = self._packers.get(component) or self.packer(component)
        buf = wire.pack(msg, p)
        p.seq = (p.seq + 1) & 0xFF
        if self._size + len(buf) > self.max_datagram:
            self.flush()
        self._queue.append(buf)
        self._size += len(buf)
        self.sent_packets += 1

    def flush(self) -> None:
        """Write what is queued, as one datagram per ``max_datagram`` bytes."""
        if self._queue:
            data = b"".join(self._queue)
            self._queue.clear()
            self._size = 0
            self.link.write(data)
