"""Byte transports of the MAVLink vehicle: UDP sockets and an in-memory link.

Both carry encoded MAVLink packets and never block: ``read()`` returns what has
arrived (``b""`` if nothing), ``write()`` sends or drops. Each ``write()`` must
hold whole packets, like a UDP datagram; the receiver parses every chunk on
its own.
"""

from __future__ import annotations

import select
import socket
import threading
from collections import deque
from collections.abc import Callable
from typing import Protocol

_RCVBUF = 1 << 20
_MAX_DATAGRAM = 65535


class Link(Protocol):
    """What the vehicle needs of a transport."""

    def write(self, data: bytes) -> None: ...

    def read(self) -> bytes: ...

    def wait(self, timeout: float) -> bool: ...

    def close(self) -> None: ...

    def describe(self) -> str: ...


class MemoryEndpoint:
    """One end of an in-memory link: what is written here is read at the other end.

    By default bytes wait in the peer's inbox until it calls ``read()``. With a
    receiver set (``set_receiver``), writing to the peer calls the receiver
    synchronously with each chunk instead, so a vehicle inside the same process
    has handled a packet, and queued its answer, when ``write()`` returns.
    Queued reads and writes are thread-safe; synchronous delivery is meant for
    one thread.
    """

    def __init__(self, name: str = "memory") -> None:
        self.name = name
        self._peer: MemoryEndpoint | None = None
        self._inbox = bytearray()
        self._cond = threading.Condition(threading.Lock())
        self._receiver: Callable[[bytes], None] | None = None
        self._pending: deque[bytes] = deque()
        self._delivering = False
        self.closed = False

    def write(self, data: bytes) -> None:
        """Send bytes to the other end (dropped if it is closed)."""
        peer = self._peer
        if peer is None or peer.closed or self.closed or not data:
            return
        peer._deliver(bytes(data))

    def read(self) -> bytes:
        """Everything received since the last read, or ``b""``; never blocks."""
        with self._cond:
            if not self._inbox:
                return b""
            data = bytes(self._inbox)
            self._inbox.clear()
            return data

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` seconds until there is something to read."""
        with self._cond:
            if not self._inbox and timeout > 0:
                self._cond.wait(timeout)
            return bool(self._inbox)

    def set_receiver(self, receiver: Callable[[bytes], None] | None) -> None:
        """Deliver incoming chunks to ``receiver`` as they are written (None: queue them)."""
        self._receiver = receiver

    def close(self) -> None:
        """Stop taking and sending bytes; the peer's writes are dropped from now on."""
        self.closed = True
        with self._cond:
            self._inbox.clear()
            self._cond.notify_all()

    def describe(self) -> str:
        return f"in-memory link ({self.name})"

    def _deliver(self, data: bytes) -> None:
        receiver = self._receiver
        if receiver is None:
            with self._cond:
                self._inbox += data
                self._cond.notify_all()
            return
        self._pending.append(data)
        if self._delivering:
            return
        self._delivering = True
        try:
            while self._pending:
                receiver(self._pending.popleft())
        finally:
            self._delivering = False


def memory_link_pair(
    client_type: type[MemoryEndpoint] = MemoryEndpoint,
) -> tuple[MemoryEndpoint, MemoryEndpoint]:
    """Two connected in-memory endpoints: (vehicle side, client side of ``client_type``)."""
    a, b = MemoryEndpoint("vehicle"), client_type("client")
    a._peer, b._peer = b, a
    return a, b


def parse_endpoint(spec: str) -> tuple[str, str, int]:
    """``udpout:HOST:PORT`` / ``udpin:HOST:PORT`` (``udp:`` = udpin) -> (kind, host, port)."""
    kind, sep, rest = spec.partition(":")
    host, sep2, port = rest.rpartition(":")
    if kind == "udp":
        kind = "udpin"
    if kind not in ("udpin", "udpout") or not sep or not sep2 or not port.isdigit():
        raise ValueError(f"endpoint {spec!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    port_n = int(port)
    if not 0 <= port_n <= 65535:
        raise ValueError(f"endpoint {spec!r}: port outside 0..65535")
    if kind == "udpout" and port_n == 0:
        raise ValueError(f"endpoint {spec!r}: udpout needs a destination port")
    return kind, host or "0.0.0.0", port_n


class UdpLink:
    """A non-blocking UDP socket.

    ``udpout:HOST:PORT`` sends to HOST:PORT from ``local_port`` (0: any free
    port) and takes commands arriving on that port, like PX4 SITL's offboard
    link. ``udpin:HOST:PORT`` listens on HOST:PORT and answers the last sender.
    """

    def __init__(self, spec: str, local_port: int = 0) -> None:
        kind, host, port = parse_endpoint(spec)
        self.spec = spec
        self.kind = kind
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
            if kind == "udpin":
                sock.bind((host, port))
                self.peer: tuple[str, int] | None = None
            else:
                sock.bind(("0.0.0.0", local_port))
                self.peer = (socket.gethostbyname(host), port)
            sock.setblocking(False)
        except OSError:
            sock.close()
            raise
        self._sock = sock
        self._poll = select.poll()
        self._poll.register(sock, select.POLLIN)
        self.sent_datagrams = 0
        self.dropped_datagrams = 0
        self.received_datagrams = 0

    @property
    def local_address(self) -> tuple[str, int]:
        """The (host, port) the socket is bound to."""
        return self._sock.getsockname()

    def fileno(self) -> int:
        return self._sock.fileno()

    def write(self, data: bytes) -> None:
        """Send one datagram; dropped (and counted) when no peer is known or the socket is full."""
        peer = self.peer
        if peer is None:
            self.dropped_datagrams += 1
            return
        try:
            self._sock.sendto(data, peer)
            self.sent_datagrams += 1
        except OSError:
            self.dropped_datagrams += 1

    def read(self) -> bytes:
        """One datagram, or ``b""``; a ``udpin`` link answers its sender from now on."""
        try:
            data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            return b""
        self.received_datagrams += 1
        if self.kind == "udpin":
            self.peer = addr
        return data

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` seconds until a datagram is waiting."""
        try:
            events = self._poll.poll(max(0.0, timeout) * 1000.0)
        except (OSError, ValueError):
            return False
        return bool(events) and not events[0][1] & select.POLLNVAL

    def close(self) -> None:
        self._sock.close()

    def describe(self) -> str:
        host, port = self.local_address
        if self.kind == "udpin":
            return f"listening on udp {host}:{port}, answering the last sender"
        dest = f"{self.peer[0]}:{self.peer[1]}" if self.peer else "?"
        return f"sending to udp {dest} from port {port}, taking commands on udp {host}:{port}"
