"""Byte transports under the MAVLink client: UDP, TCP, or an in-memory endpoint.

Endpoint strings follow pymavlink's spelling:

- ``udpin:HOST:PORT`` (or ``udp:``): listen on HOST:PORT and answer whoever
  sends (PX4 SITL sends to 14540, a GCS listens on 14550).
- ``udpout:HOST:PORT``: send to HOST:PORT from an ephemeral port and read the
  replies that come back to it.
- ``tcp:HOST:PORT``: connect to a TCP server (ArduPilot SITL serves 5760).

An in-memory endpoint is any object with ``write(data: bytes)`` and a
non-blocking ``read() -> bytes`` (and optionally ``wait(timeout) -> bool`` to
sleep until data is there). Every ``write`` carries whole packets.
"""

from __future__ import annotations

import errno
import select
import socket
import time
from typing import Protocol, runtime_checkable

_RCVBUF = 1 << 20


class EndpointError(OSError):
    """An endpoint that cannot be opened; the message names it and what to do."""


def _bind_error(spec: str, host: str, port: int, exc: OSError) -> EndpointError:
    where = f"endpoint {spec}"
    if exc.errno == errno.EADDRINUSE:
        return EndpointError(
            f"{where}: UDP port {host}:{port} is already in use (another uav-sar-agent or "
            "simulator, a ground station such as QGroundControl, or MAVProxy listens there); "
            "stop it or choose another port"
        )
    if exc.errno == errno.EADDRNOTAVAIL:
        return EndpointError(
            f"{where}: {host} is not an address of this machine; listen on 0.0.0.0 (all) or "
            "127.0.0.1 (this machine only)"
        )
    if exc.errno == errno.EACCES:
        return EndpointError(f"{where}: port {port} needs privileges; choose a port above 1023")
    if isinstance(exc, socket.gaierror):
        return EndpointError(f"{where}: unknown host {host!r}")
    return EndpointError(f"{where}: cannot listen on {host}:{port} ({exc.strerror or exc})")


def _connect_error(spec: str, host: str, port: int, timeout_s: float, exc: OSError):
    where = f"endpoint {spec}"
    if isinstance(exc, ConnectionRefusedError):
        return EndpointError(
            f"{where}: nothing accepts TCP connections on {host}:{port} (connection refused); "
            "start the vehicle first (ArduPilot SITL serves tcp:127.0.0.1:5760) or check "
            "the port"
        )
    if isinstance(exc, TimeoutError):
        return EndpointError(
            f"{where}: no answer from {host}:{port} within {timeout_s:g} s; check the address "
            "and that the vehicle is up"
        )
    if isinstance(exc, socket.gaierror):
        return EndpointError(f"{where}: unknown host {host!r}")
    return EndpointError(f"{where}: cannot connect to {host}:{port} ({exc.strerror or exc})")


@runtime_checkable
class ByteEndpoint(Protocol):
    """An in-memory link end: ``write`` bytes in, non-blocking ``read`` bytes out."""

    def write(self, data: bytes) -> None: ...

    def read(self) -> bytes: ...


class Transport(Protocol):
    """What the client needs from a link."""

    name: str

    def write(self, data: bytes) -> None: ...

    def read(self, timeout: float) -> bytes: ...

    def pin_peer(self) -> None: ...

    def close(self) -> None: ...


def _split_host_port(spec: str, rest: str) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"endpoint {spec!r}: expected KIND:HOST:PORT")
    return host or "0.0.0.0", int(port)


class UdpTransport:
    """A UDP socket; ``udpin`` answers the last sender, ``udpout`` a fixed address."""

    def __init__(self, spec: str) -> None:
        kind, _, rest = spec.partition(":")
        host, port = _split_host_port(spec, rest)
        self.name = spec
        if kind not in ("udpin", "udp", "udpout"):
            raise ValueError(f"endpoint {spec!r}: not a UDP endpoint")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
        listen = kind in ("udpin", "udp")
        if listen:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind((host, port) if listen else ("0.0.0.0", 0))
        except OSError as exc:
            self._sock.close()
            raise _bind_error(spec, host, port, exc) from None
        self._peer: tuple[str, int] | None = None if listen else (host, port)
        self._follow = listen
        self._sock.setblocking(False)
        self._poll = select.poll()
        self._poll.register(self._sock, select.POLLIN)

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        return self._sock.getsockname()

    def write(self, data: bytes) -> None:
        """Send one datagram; dropped while no peer is known (``udpin`` before any reply)."""
        if self._peer is not None:
            try:
                self._sock.sendto(data, self._peer)
            except OSError:
                pass

    def read(self, timeout: float) -> bytes:
        """One datagram, or ``b""`` when none arrives within ``timeout`` seconds.

        The socket stays non-blocking; a wait is a ``poll`` on it (no switching
        of the socket's own timeout, which costs system calls every step).
        """
        if timeout > 0.0 and not self._poll.poll(timeout * 1000.0):
            return b""
        try:
            data, addr = self._sock.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            return b""
        except ConnectionRefusedError:
            return b""
        if self._follow:
            self._peer = addr
        return data

    def pin_peer(self) -> None:
        """Keep answering the current peer even if others send to this port."""
        self._follow = False

    def close(self) -> None:
        self._sock.close()


class TcpTransport:
    """A TCP client connection (e.g. ArduPilot SITL's serial-over-TCP port)."""

    def __init__(self, spec: str, connect_timeout: float = 5.0) -> None:
        _, _, rest = spec.partition(":")
        host, port = _split_host_port(spec, rest)
        self.name = spec
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout)
        except OSError as exc:
            raise _connect_error(spec, host, port, connect_timeout, exc) from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._timeout: float | None = -1.0

    def write(self, data: bytes) -> None:
        self._sock.sendall(data)

    def read(self, timeout: float) -> bytes:
        t = timeout if timeout > 0.0 else 0.0
        if t != self._timeout:
            self._sock.settimeout(t)
            self._timeout = t
        try:
            data = self._sock.recv(65536)
        except (TimeoutError, BlockingIOError, InterruptedError):
            return b""
        if not data:
            raise ConnectionError(f"{self.name}: connection closed by the vehicle")
        return data

    def pin_peer(self) -> None:
        return None

    def close(self) -> None:
        self._sock.close()


class MemoryTransport:
    """An in-memory endpoint; ``read`` polls it until data or the timeout."""

    name = "in-memory link"

    def __init__(self, endpoint: ByteEndpoint) -> None:
        self._ep = endpoint
        self.write = endpoint.write
        wait = getattr(endpoint, "wait", None)
        self._wait = wait if callable(wait) else None

    def read(self, timeout: float) -> bytes:
        data = self._ep.read()
        if data or timeout <= 0.0:
            return data
        if self._wait is not None:
            self._wait(timeout)
            return self._ep.read()
        deadline = time.monotonic() + timeout
        while True:
            time.sleep(0.0005)
            data = self._ep.read()
            if data or time.monotonic() >= deadline:
                return data

    def pin_peer(self) -> None:
        return None

    def close(self) -> None:
        close = getattr(self._ep, "close", None)
        if callable(close):
            close()


def check_endpoint(endpoint: str) -> None:
    """Open and close ``endpoint`` at once: ``EndpointError`` (naming it) if it cannot be opened.

    A command that loads a policy before it connects asks first, so a busy port or a
    refused connection is said in a second, not after torch has loaded."""
    open_transport(endpoint).close()


def open_transport(endpoint: str | ByteEndpoint) -> Transport:
    """A transport for an endpoint string or an in-memory endpoint object."""
    if isinstance(endpoint, str):
        kind = endpoint.partition(":")[0]
        if kind in ("udpin", "udp", "udpout"):
            return UdpTransport(endpoint)
        if kind == "tcp":
            return TcpTransport(endpoint)
        raise ValueError(f"endpoint {endpoint!r}: use udpin:, udpout: or tcp:")
    if isinstance(endpoint, ByteEndpoint):
        return MemoryTransport(endpoint)
    raise TypeError(
        f"endpoint {endpoint!r}: neither an endpoint string nor a write()/read() object"
    )
