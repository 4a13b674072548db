"""The vehicle's MAVLink output: packing replies per component and batching datagrams.

Input is scanned by ``sar_common.mavlink_wire.PacketScanner`` (one packet scanner for
the vehicle and the client, in ``sar_common``).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from sar_common import mavlink_wire as wire

from .link import Link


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
