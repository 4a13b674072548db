"""One MAVLink connection to an autopilot: the link, heartbeats, reading and dispatch.

Standard common-dialect messages only; everything is NED as MAVLink carries
it. The command channel (``mavlink_commands``), the frame stepper
(``lockstep``) and the flight actions (``flight``) are given a connection;
``MavlinkClient`` composes them.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_errors import HeartbeatTimeout, MavlinkError
from agents.link.mavlink_modes import MAV_AUTOPILOT_INVALID, Autopilot
from agents.link.mavlink_transport import ByteEndpoint, MemoryTransport, open_transport
from agents.link.vehicle_telemetry import (
    MSG_HEARTBEAT,
    MSG_LOCAL_POSITION_NED,
    Telemetry,
    TelemetryDecoder,
)
from sar_common.mavlink_wire import ChunkParser, pack

MAV_TYPE_GCS = mavlink.MAV_TYPE_GCS
MAV_STATE_ACTIVE = mavlink.MAV_STATE_ACTIVE
MAV_COMP_ID_AUTOPILOT1 = mavlink.MAV_COMP_ID_AUTOPILOT1
MAV_COMP_ID_MISSIONPLANNER = mavlink.MAV_COMP_ID_MISSIONPLANNER
SURVIVOR_COMPONENT = mavlink.MAV_COMP_ID_USER2
"""Where this project's simulator sends the survivor's FOLLOW_TARGET."""
MSG_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT
STATUSTEXT_KEPT = 32
"""How many STATUSTEXT lines the connection keeps."""
MAX_CHUNKS_PER_POLL = 256
"""Chunks one ``poll`` reads at most, so a chatty link cannot hold it."""


class MavlinkConnection:
    """One autopilot on one endpoint: connect, send, read and fold in its messages.

    ``endpoint`` is a pymavlink-style string (``udpin:0.0.0.0:14540``,
    ``udpout:127.0.0.1:14550``, ``tcp:127.0.0.1:5760``) or an in-memory endpoint
    with ``write(bytes)`` and a non-blocking ``read() -> bytes``.
    ``survivor_component``: the component whose FOLLOW_TARGET is the survivor
    (26 in this project's simulator; ``None`` ignores it). ``obstacle_component``:
    another component whose OBSTACLE_DISTANCE is the range sensor (a companion
    computer's lidar; ``None``: the autopilot's only). ``frame_marker``: the
    message that closes a telemetry frame; ``on_frame`` (settable) is called once
    per frame, after ``frame_count`` has grown.
    """

    def __init__(
        self,
        endpoint: str | ByteEndpoint,
        *,
        system_id: int = 255,
        component_id: int = MAV_COMP_ID_MISSIONPLANNER,
        autopilot_component: int = MAV_COMP_ID_AUTOPILOT1,
        survivor_component: int | None = SURVIVOR_COMPONENT,
        obstacle_component: int | None = None,
        heartbeat_period_s: float = 1.0,
        frame_marker: int = MSG_LOCAL_POSITION_NED,
    ) -> None:
        self.endpoint = endpoint if isinstance(endpoint, str) else "in-memory link"
        self._transport = open_transport(endpoint)
        self._in_memory = isinstance(self._transport, MemoryTransport)
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._mav.robust_parsing = True
        self._parse = ChunkParser(self._mav).parse
        self._send_lock = threading.Lock()
        self.autopilot_component = autopilot_component
        self.survivor_component = survivor_component
        self.obstacle_component = obstacle_component
        self.frame_marker = frame_marker
        self.max_chunks_per_poll = MAX_CHUNKS_PER_POLL
        self.target_system = 0
        self.target_component = autopilot_component
        self.autopilot: Autopilot | None = None
        self.vehicle_type = 0
        self._decoder: TelemetryDecoder | None = None
        self.statustexts: deque[tuple[int, str]] = deque(maxlen=STATUSTEXT_KEPT)
        self._statustext_count = 0
        self._statustext_id = 0
        self._listeners: dict[int, list[Callable[[object], None]]] = {}
        self._marker_count = 0
        self.on_frame: Callable[[], None] | None = None
        self._closed = False

        self._gcs_heartbeat = mavlink.MAVLink_heartbeat_message(
            MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE, 3
        )
        self._heartbeat_period_s = heartbeat_period_s
        self._next_heartbeat = 0.0
        self._stop = threading.Event()
        self._hb_thread: threading.Thread | None = None
        if heartbeat_period_s > 0 and not self._in_memory:
            self._hb_thread = threading.Thread(
                target=self._heartbeat_loop, name="gcs-heartbeat", daemon=True
            )
            self._hb_thread.start()

    # -- lifecycle -------------------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the GCS heartbeat and close the link."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2.0)
        self._transport.close()

    def connect(self, timeout_s: float = 10.0) -> Autopilot:
        """Wait for an autopilot HEARTBEAT (component 1, not a GCS) and learn its flavour."""
        deadline = time.monotonic() + timeout_s
        self.send_heartbeat()
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise HeartbeatTimeout(
                    f"no autopilot HEARTBEAT on {self.endpoint} within {timeout_s:g} s "
                    f"(expected component {self.autopilot_component}, not a GCS)"
                )
            data = self._transport.read(min(remaining, 0.1))
            self._heartbeat_if_due()
            if not data:
                continue
            msgs = self._parse(data)
            if not msgs:
                continue
            found = None
            for msg in msgs:
                if found is None and self._is_autopilot_heartbeat(msg):
                    found = msg
            if found is None:
                continue
            hdr = found._header
            self.target_system = hdr.srcSystem
            self.target_component = hdr.srcComponent
            self.autopilot = Autopilot.from_heartbeat(found.autopilot)
            self.vehicle_type = found.type
            self._decoder = TelemetryDecoder(
                self.target_system,
                self.target_component,
                self.autopilot,
                self.survivor_component,
                self.obstacle_component,
            )
            self._transport.pin_peer()
            for msg in msgs:
                self._dispatch(msg)
            return self.autopilot

    def _is_autopilot_heartbeat(self, msg) -> bool:
        return (
            msg._header.msgId == MSG_HEARTBEAT
            and msg._header.srcComponent == self.autopilot_component
            and msg.type != MAV_TYPE_GCS
            and msg.autopilot != MAV_AUTOPILOT_INVALID
        )

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The (host, port) this client's socket is bound to (None for other links)."""
        addr = getattr(self._transport, "local_address", None)
        return addr if isinstance(addr, tuple) else None

    @property
    def connected(self) -> bool:
        """Whether ``connect`` has found an autopilot."""
        return self._decoder is not None

    def require(self) -> TelemetryDecoder:
        """The telemetry decoder; raises ``MavlinkError`` before ``connect``."""
        if self._decoder is None:
            raise MavlinkError(f"not connected to an autopilot on {self.endpoint}: call connect()")
        return self._decoder

    # -- sending ----------------------------------------------------------------------

    def send(self, msg) -> None:
        """Pack and send one pymavlink message with this client's ids (the bytes of
        ``msg.pack``, through ``mavlink_wire.pack``)."""
        with self._send_lock:
            mav = self._mav
            buf = pack(msg, mav)
            mav.seq = (mav.seq + 1) & 0xFF
            self._transport.write(buf)

    def send_heartbeat(self) -> None:
        """Send one GCS HEARTBEAT now (and count the period from now)."""
        self.send(self._gcs_heartbeat)
        self._next_heartbeat = time.monotonic() + self._heartbeat_period_s

    def _heartbeat_if_due(self) -> None:
        if self._hb_thread is None and self._heartbeat_period_s > 0:
            if time.monotonic() >= self._next_heartbeat:
                self.send_heartbeat()

    def _heartbeat_loop(self) -> None:
        while not self._stop.wait(max(0.0, self._next_heartbeat - time.monotonic())):
            if time.monotonic() >= self._next_heartbeat:
                try:
                    self.send_heartbeat()
                except OSError:
                    return

    # -- receiving ---------------------------------------------------------------------

    def add_listener(self, msg_id: int, callback: Callable[[object], None]) -> None:
        """Call ``callback(msg)`` for every message of this id from the vehicle's system."""
        self._listeners.setdefault(msg_id, []).append(callback)

    def _dispatch(self, msg) -> None:
        hdr = msg._header
        if hdr.srcSystem != self.target_system:
            return
        mid = hdr.msgId
        if mid == MSG_STATUSTEXT:
            if hdr.srcComponent == self.target_component:
                self._statustext(msg)
        elif self._decoder.handle(msg):
            if mid == self.frame_marker and hdr.srcComponent == self.target_component:
                self._marker_count += 1
                if self.on_frame is not None:
                    self.on_frame()
        listeners = self._listeners.get(mid)
        if listeners:
            for cb in listeners:
                cb(msg)

    @property
    def statustext_count(self) -> int:
        """STATUSTEXT lines seen so far (chunks of one line count once)."""
        return self._statustext_count

    def texts_since(self, count_before: int) -> str:
        """The STATUSTEXT lines that came after ``statustext_count`` was ``count_before``."""
        n = min(self._statustext_count - count_before, len(self.statustexts))
        return "; ".join(text for _, text in list(self.statustexts)[-n:]) if n > 0 else ""

    def receive_once(self, timeout_s: float) -> bool:
        """Read one chunk (waiting up to ``timeout_s``) and fold it in; False when none came."""
        data = self._transport.read(timeout_s)
        if not data:
            return False
        msgs = self._parse(data)
        if msgs:
            for msg in msgs:
                self._dispatch(msg)
        return True

    @property
    def frame_count(self) -> int:
        """Telemetry frames seen so far (each closed by ``frame_marker``, LOCAL_POSITION_NED)."""
        return self._marker_count

    def _statustext(self, msg) -> None:
        text = msg.text
        if isinstance(text, bytes):
            text = text.decode("ascii", "replace")
        text = text.split("\x00", 1)[0]
        if msg.id and msg.chunk_seq > 0 and msg.id == self._statustext_id and self.statustexts:
            severity, head = self.statustexts[-1]
            self.statustexts[-1] = (severity, head + text)
        else:
            self.statustexts.append((msg.severity, text))
            self._statustext_count += 1
        self._statustext_id = msg.id

    def poll(self, timeout_s: float = 0.0) -> int:
        """Read and fold in what has arrived; wait up to ``timeout_s`` for the first chunk.

        It returns as soon as something has arrived (use ``listen`` to read for
        a given time). Reads at most ``max_chunks_per_poll`` chunks, so a chatty
        link cannot hold it. Returns the number of messages handled.
        """
        self.require()
        count = 0
        read = self._transport.read
        for i in range(self.max_chunks_per_poll):
            data = read(timeout_s if i == 0 else 0.0)
            if not data:
                break
            msgs = self._parse(data)
            if msgs:
                for msg in msgs:
                    self._dispatch(msg)
                count += len(msgs)
        self._heartbeat_if_due()
        return count

    def listen(self, duration_s: float) -> int:
        """Read and fold in everything that arrives for ``duration_s`` (wall clock).

        Unlike ``poll``, which returns at the first chunk, this takes the whole
        time. Returns the number of messages handled.
        """
        self.require()
        deadline = time.monotonic() + duration_s
        count = 0
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return count
            count += self.poll(min(remaining, 0.05))

    @property
    def telemetry(self) -> Telemetry:
        """A snapshot of the latest telemetry (after reading what is waiting)."""
        self.poll(0.0)
        return self._decoder.telemetry.copy()

    @property
    def live_telemetry(self) -> Telemetry:
        """The client's own telemetry object, updated in place as messages arrive."""
        return self.require().telemetry
