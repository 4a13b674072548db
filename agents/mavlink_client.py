"""MAVLink client for a PX4 or ArduPilot multicopter, simulated or real.

Standard common-dialect messages only. The agent side is NED throughout (x
north, y east, z down, yaw clockwise from north, SI units), exactly as
MAVLink carries it; nothing here converts frames.

Typical real-time flight::

    with MavlinkClient("udpin:0.0.0.0:14540") as c:
        c.connect()
        c.request_default_streams()
        c.arm()
        c.takeoff(10.0)
        c.start_offboard(VelocitySetpoint(0.0, 0.0, 0.0, c.telemetry.yaw))
        while ...:
            c.send_setpoint(policy(c.telemetry))   # at the control rate
        c.land()
        c.disarm()

In lockstep (a simulator that advances one control period per setpoint;
construct with ``lockstep=True``) ``step(setpoint)`` sends one setpoint and
returns the telemetry frame that answers it, and waits such as ``takeoff``
advance the clock by holding still.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from .mavlink_modes import MAV_AUTOPILOT_INVALID, Autopilot, is_mode, set_mode_params
from .mavlink_transport import ByteEndpoint, MemoryTransport, open_transport
from .telemetry import (
    MSG_ATTITUDE,
    MSG_BATTERY_STATUS,
    MSG_EXTENDED_SYS_STATE,
    MSG_GLOBAL_POSITION_INT,
    MSG_GPS_GLOBAL_ORIGIN,
    MSG_HEARTBEAT,
    MSG_HOME_POSITION,
    MSG_LOCAL_POSITION_NED,
    MSG_OBSTACLE_DISTANCE,
    MSG_SYS_STATUS,
    Telemetry,
    TelemetryDecoder,
)

NAN = math.nan

MAV_TYPE_GCS = mavlink.MAV_TYPE_GCS
MAV_STATE_ACTIVE = mavlink.MAV_STATE_ACTIVE
MAV_COMP_ID_AUTOPILOT1 = mavlink.MAV_COMP_ID_AUTOPILOT1
MAV_COMP_ID_MISSIONPLANNER = mavlink.MAV_COMP_ID_MISSIONPLANNER
SURVIVOR_COMPONENT = mavlink.MAV_COMP_ID_USER2
"""Where this project's simulator sends the survivor's FOLLOW_TARGET."""
MAV_FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED

MAV_CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
MAV_CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND
MAV_CMD_DO_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
MAV_CMD_COMPONENT_ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE
FORCE_DISARM_MAGIC = 21196.0
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms in flight (PX4, ArduPilot)."""

MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = mavlink.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = mavlink.MAV_RESULT_FAILED
MAV_RESULT_IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS

MSG_COMMAND_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
MSG_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT

_IGNORE_X = mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
_IGNORE_Y = mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
_IGNORE_Z = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
_IGNORE_VZ = mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
_IGNORE_ACCEL = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
_IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_IGNORE_YAW_RATE = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
TYPE_MASK_VELOCITY_YAW = _IGNORE_X | _IGNORE_Y | _IGNORE_Z | _IGNORE_ACCEL | _IGNORE_YAW_RATE
assert TYPE_MASK_VELOCITY_YAW == 0x09C7

DEFAULT_STREAM_RATES_HZ: dict[int, float] = {
    MSG_LOCAL_POSITION_NED: 20.0,
    MSG_ATTITUDE: 20.0,
    MSG_GLOBAL_POSITION_INT: 5.0,
    MSG_OBSTACLE_DISTANCE: 10.0,
    MSG_EXTENDED_SYS_STATE: 2.0,
    MSG_SYS_STATUS: 2.0,
    MSG_BATTERY_STATUS: 1.0,
    MSG_HOME_POSITION: 0.5,
}


def command_name(command: int) -> str:
    """MAV_CMD name of a command id (``MAV_CMD_NAV_TAKEOFF``), or its number."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD {command}"


def result_name(result: int) -> str:
    """MAV_RESULT name of a result code (``MAV_RESULT_DENIED``), or its number."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    if entry is not None and not entry.name.endswith("ENUM_END"):
        return entry.name
    return {6: "MAV_RESULT_CANCELLED", 9: "MAV_RESULT_UNSUPPORTED_MAV_FRAME"}.get(
        result, f"MAV_RESULT {result}"
    )


class MavlinkError(RuntimeError):
    """Base of the client's errors."""


class HeartbeatTimeout(MavlinkError, TimeoutError):
    """No autopilot heartbeat on the endpoint within the timeout."""


class CommandTimeout(MavlinkError, TimeoutError):
    """A command got no COMMAND_ACK after all retries."""


class CommandRejected(MavlinkError):
    """A command was answered with something other than ACCEPTED."""

    def __init__(self, command: int, result: int, detail: str = "") -> None:
        self.command = command
        self.result = result
        self.command_name = command_name(command)
        self.result_name = result_name(result)
        text = f"{self.command_name} rejected: {self.result_name}"
        super().__init__(f"{text} ({detail})" if detail else text)


class StepTimeout(MavlinkError, TimeoutError):
    """No telemetry frame answered a setpoint within the timeout."""


class ConditionTimeout(MavlinkError, TimeoutError):
    """A waited-for vehicle state did not come within the timeout."""


@dataclass(frozen=True, slots=True)
class VelocitySetpoint:
    """NED velocity (m/s) and yaw (rad, clockwise from north); NaN leaves a field out.

    ``down`` (m, NED z) given instead of ``vd`` asks the vehicle to hold that
    altitude while flying the horizontal velocity (PX4 and this project's
    simulator honour it per axis; ArduPilot takes positions only as a whole,
    so keep ``down`` NaN there and command ``vd``). ``north`` and ``east`` (m,
    local NED) with ``down`` make it a position setpoint (velocities then feed
    forward; give all three for ArduPilot).
    """

    vn: float
    ve: float
    vd: float = 0.0
    yaw: float = NAN
    yaw_rate: float = NAN
    down: float = NAN
    north: float = NAN
    east: float = NAN

    def type_mask(self) -> int:
        """POSITION_TARGET_TYPEMASK of the fields given (0x09C7 for velocity + yaw)."""
        mask = _IGNORE_ACCEL
        if self.north != self.north:
            mask |= _IGNORE_X
        if self.east != self.east:
            mask |= _IGNORE_Y
        if self.down != self.down:
            mask |= _IGNORE_Z
        if self.vd != self.vd:
            mask |= _IGNORE_VZ
        if self.yaw != self.yaw:
            mask |= _IGNORE_YAW
        if self.yaw_rate != self.yaw_rate:
            mask |= _IGNORE_YAW_RATE
        return mask


class MavlinkClient:
    """One autopilot on one endpoint.

    ``endpoint`` is a pymavlink-style string (``udpin:0.0.0.0:14540``,
    ``udpout:127.0.0.1:14550``, ``tcp:127.0.0.1:5760``) or an in-memory endpoint
    with ``write(bytes)`` and a non-blocking ``read() -> bytes``.
    ``survivor_component``: the component whose FOLLOW_TARGET is the survivor
    (26 in this project's simulator; ``None`` ignores it). ``obstacle_component``:
    another component whose OBSTACLE_DISTANCE is the range sensor (a companion
    computer's lidar; ``None``: the autopilot's only).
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
        command_timeout_s: float = 0.5,
        command_retries: int = 3,
        heartbeat_period_s: float = 1.0,
        frame_marker: int = MSG_LOCAL_POSITION_NED,
        lockstep: bool = False,
    ) -> None:
        self.endpoint = endpoint if isinstance(endpoint, str) else "in-memory link"
        self._transport = open_transport(endpoint)
        self._in_memory = isinstance(self._transport, MemoryTransport)
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._mav.robust_parsing = True
        self._send_lock = threading.Lock()
        self.autopilot_component = autopilot_component
        self.survivor_component = survivor_component
        self.obstacle_component = obstacle_component
        self.command_timeout_s = command_timeout_s
        self.command_retries = command_retries
        self.in_progress_timeout_s = 3.0
        self.step_timeout_s = 2.0
        self.frame_marker = frame_marker
        self.max_chunks_per_poll = 256
        self.target_system = 0
        self.target_component = autopilot_component
        self.autopilot: Autopilot | None = None
        self.vehicle_type = 0
        self._decoder: TelemetryDecoder | None = None
        self._acks: dict[tuple[int, int], object] = {}
        self.statustexts: deque[tuple[int, str]] = deque(maxlen=32)
        self._statustext_count = 0
        self._statustext_id = 0
        self._listeners: dict[int, list[Callable[[object], None]]] = {}
        self._marker_count = 0
        self.lockstep = lockstep
        self._owed = 0
        self._closed = False

        self._gcs_heartbeat = mavlink.MAVLink_heartbeat_message(
            MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE, 3
        )
        self._sp_msg = mavlink.MAVLink_set_position_target_local_ned_message(
            0, 0, 0, MAV_FRAME_LOCAL_NED, TYPE_MASK_VELOCITY_YAW, *([0.0] * 11)
        )
        self._heartbeat_period_s = heartbeat_period_s
        self._next_heartbeat = 0.0
        self._sim_heartbeat_ms = -1
        self._stop = threading.Event()
        self._hb_thread: threading.Thread | None = None
        if heartbeat_period_s > 0 and not self._in_memory:
            self._hb_thread = threading.Thread(
                target=self._heartbeat_loop, name="gcs-heartbeat", daemon=True
            )
            self._hb_thread.start()

    # -- lifecycle -------------------------------------------------------------------

    def __enter__(self) -> MavlinkClient:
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
        self._send_heartbeat()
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
            msgs = self._mav.parse_buffer(data)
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
            self._sp_msg.target_system = self.target_system
            self._sp_msg.target_component = self.target_component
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
        return self._decoder is not None

    def _require(self) -> TelemetryDecoder:
        if self._decoder is None:
            raise MavlinkError(f"not connected to an autopilot on {self.endpoint}: call connect()")
        return self._decoder

    # -- sending ----------------------------------------------------------------------

    def send(self, msg) -> None:
        """Pack and send one pymavlink message with this client's ids."""
        with self._send_lock:
            buf = msg.pack(self._mav)
            self._mav.seq = (self._mav.seq + 1) & 0xFF
            self._transport.write(buf)

    def _send_heartbeat(self) -> None:
        self.send(self._gcs_heartbeat)
        self._next_heartbeat = time.monotonic() + self._heartbeat_period_s

    def _heartbeat_if_due(self) -> None:
        if self._hb_thread is None and self._heartbeat_period_s > 0:
            if time.monotonic() >= self._next_heartbeat:
                self._send_heartbeat()

    def _heartbeat_loop(self) -> None:
        while not self._stop.wait(max(0.0, self._next_heartbeat - time.monotonic())):
            if time.monotonic() >= self._next_heartbeat:
                try:
                    self._send_heartbeat()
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
        if mid == MSG_COMMAND_ACK:
            self._acks[(hdr.srcComponent, msg.command)] = msg
        elif mid == MSG_STATUSTEXT:
            if hdr.srcComponent == self.target_component:
                self._statustext(msg)
        elif self._decoder.handle(msg):
            if mid == self.frame_marker and hdr.srcComponent == self.target_component:
                self._marker_count += 1
                if self._owed:
                    self._owed -= 1
        listeners = self._listeners.get(mid)
        if listeners:
            for cb in listeners:
                cb(msg)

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
        self._require()
        count = 0
        read = self._transport.read
        for i in range(self.max_chunks_per_poll):
            data = read(timeout_s if i == 0 else 0.0)
            if not data:
                break
            msgs = self._mav.parse_buffer(data)
            if msgs:
                for msg in msgs:
                    self._dispatch(msg)
                count += len(msgs)
        self._heartbeat_if_due()
        return count

    @property
    def telemetry(self) -> Telemetry:
        """A snapshot of the latest telemetry (after reading what is waiting)."""
        self.poll(0.0)
        return self._decoder.telemetry.copy()

    @property
    def live_telemetry(self) -> Telemetry:
        """The client's own telemetry object, updated in place as messages arrive."""
        return self._require().telemetry

    def wait_until(
        self,
        condition: Callable[[Telemetry], bool],
        timeout_s: float,
        what: str,
        tick: Callable[[], None] | None = None,
    ) -> Telemetry:
        """Read telemetry until ``condition`` holds; raise ``ConditionTimeout`` naming ``what``.

        ``tick`` is called between reads; in lockstep it defaults to one
        ``step`` holding still (zero velocity, current yaw), since the vehicle's
        clock moves only with setpoints.
        """
        t = self._require().telemetry
        if tick is None and self.lockstep:
            tick = self._hold_tick
        deadline = time.monotonic() + timeout_s
        while not condition(t):
            if time.monotonic() >= deadline:
                raise ConditionTimeout(
                    f"{what}: not reached within {timeout_s:g} s on {self.endpoint} "
                    f"(mode {t.mode}, armed {t.armed}, landed state {t.landed_state})"
                )
            if tick is not None:
                tick()
                self.poll(0.0)
            else:
                self.poll(0.02)
        return t.copy()

    def _hold_tick(self) -> None:
        yaw = self._decoder.telemetry.yaw
        self.step(VelocitySetpoint(0.0, 0.0, 0.0, yaw if yaw == yaw else 0.0))

    # -- commands ----------------------------------------------------------------------

    def command_long(
        self,
        command: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        p5: float = 0.0,
        p6: float = 0.0,
        p7: float = 0.0,
        *,
        component: int | None = None,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> object:
        """Send COMMAND_LONG and wait for its COMMAND_ACK, retrying like MAVSDK.

        Each attempt waits ``timeout_s`` (0.5 s) for the ack; ``retries`` (3)
        resends raise the confirmation field. IN_PROGRESS extends the wait.
        ``component`` defaults to the autopilot's. Returns the ACCEPTED ack;
        raises ``CommandRejected`` for any other result (with the vehicle's
        STATUSTEXT of that moment, if any) and ``CommandTimeout`` when no ack came.
        """
        self._require()
        comp = self.target_component if component is None else component
        msg = mavlink.MAVLink_command_long_message(
            self.target_system, comp, command, 0, p1, p2, p3, p4, p5, p6, p7
        )
        return self._command(msg, command, comp, timeout_s, retries)

    def command_int(
        self,
        command: int,
        frame: int,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        p4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        *,
        component: int | None = None,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> object:
        """Send COMMAND_INT (x, y as integers: degE7 in global frames) and wait for its ack.

        Acks, retries and errors as ``command_long``.
        """
        self._require()
        comp = self.target_component if component is None else component
        msg = mavlink.MAVLink_command_int_message(
            self.target_system, comp, frame, command, 0, 0, p1, p2, p3, p4, x, y, z
        )
        return self._command(msg, command, comp, timeout_s, retries)

    def _command(
        self, msg, command: int, comp: int, timeout_s: float | None, retries: int | None
    ) -> object:
        timeout_s = self.command_timeout_s if timeout_s is None else timeout_s
        retries = self.command_retries if retries is None else retries
        key = (comp, command)
        self._acks.pop(key, None)
        texts_before = self._statustext_count
        confirm = hasattr(msg, "confirmation")
        for attempt in range(retries + 1):
            if confirm:
                msg.confirmation = min(attempt, 255)
            self.send(msg)
            deadline = time.monotonic() + timeout_s
            while True:
                ack = self._acks.pop(key, None)
                if ack is not None:
                    if ack.result == MAV_RESULT_ACCEPTED:
                        return ack
                    if ack.result == MAV_RESULT_IN_PROGRESS:
                        deadline = time.monotonic() + self.in_progress_timeout_s
                        continue
                    raise CommandRejected(command, ack.result, self._texts_since(texts_before))
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                self.poll(min(remaining, 0.05))
        raise CommandTimeout(
            f"{command_name(command)}: no COMMAND_ACK from system {self.target_system} "
            f"component {comp} on {self.endpoint} after {retries + 1} attempts of {timeout_s:g} s"
        )

    def _texts_since(self, count_before: int) -> str:
        n = min(self._statustext_count - count_before, len(self.statustexts))
        return "; ".join(text for _, text in list(self.statustexts)[-n:]) if n > 0 else ""

    def request_message_intervals(
        self, rates_hz: Mapping[int, float], strict: bool = False
    ) -> dict[int, str]:
        """SET_MESSAGE_INTERVAL for each message id (rate 0 stops it).

        Returns each message's result name; with ``strict`` a rejection raises.
        """
        results: dict[int, str] = {}
        for msg_id, rate in rates_hz.items():
            interval_us = -1.0 if rate <= 0 else 1e6 / rate
            try:
                self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), interval_us)
                results[msg_id] = result_name(MAV_RESULT_ACCEPTED)
            except CommandRejected as err:
                if strict:
                    raise
                results[msg_id] = err.result_name
        return results

    def request_default_streams(self, rate_scale: float = 1.0) -> dict[int, str]:
        """Ask for the telemetry the snapshot uses at ``DEFAULT_STREAM_RATES_HZ``.

        Also requests GPS_GLOBAL_ORIGIN once (MAV_CMD_REQUEST_MESSAGE), which
        the survivor's position needs and which vehicles send rarely.
        """
        results = self.request_message_intervals(
            {k: v * rate_scale for k, v in DEFAULT_STREAM_RATES_HZ.items()}
        )
        try:
            self.command_long(MAV_CMD_REQUEST_MESSAGE, float(MSG_GPS_GLOBAL_ORIGIN))
            results[MSG_GPS_GLOBAL_ORIGIN] = result_name(MAV_RESULT_ACCEPTED)
        except CommandRejected as err:
            results[MSG_GPS_GLOBAL_ORIGIN] = err.result_name
        return results

    def set_mode(self, mode: str) -> None:
        """Switch to a generic mode (OFFBOARD, HOLD, TAKEOFF, LAND, LOITER, ...) by DO_SET_MODE."""
        self._require()
        p2, p3 = set_mode_params(self.autopilot, mode)
        flags = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._decoder.telemetry.armed:
            flags |= MAV_MODE_FLAG_SAFETY_ARMED
        self.command_long(MAV_CMD_DO_SET_MODE, float(flags), p2, p3)

    def in_mode(self, mode: str) -> bool:
        """Whether the last HEARTBEAT reported this generic mode."""
        t = self._require().telemetry
        return t.heartbeats > 0 and is_mode(self.autopilot, t.custom_mode, mode)

    def arm(self) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(1)."""
        self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def disarm(self, force: bool = False) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(0); ``force`` disarms in the air."""
        self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM_MAGIC if force else 0.0)

    def takeoff(
        self,
        altitude_m: float,
        wait: bool = True,
        timeout_s: float = 30.0,
        tick: Callable[[], None] | None = None,
        home_timeout_s: float = 5.0,
    ) -> None:
        """Arm if needed and climb to ``altitude_m`` above home (MAV_CMD_NAV_TAKEOFF).

        PX4 takes the altitude AMSL in param7: home comes from HOME_POSITION or
        GLOBAL_POSITION_INT, waited for up to ``home_timeout_s`` (see
        ``home_altitude_amsl``), so param7 is never NaN. ArduPilot takes it
        relative to home and must be in GUIDED first. With ``wait`` it returns
        once the vehicle is in the air within 0.5 m of the altitude.
        """
        d = self._require()
        if not math.isfinite(altitude_m) or altitude_m <= 0.0:
            raise ValueError(
                f"takeoff altitude must be a positive number of metres, got {altitude_m!r}"
            )
        if self.autopilot is Autopilot.ARDUPILOT:
            if not self.in_mode("GUIDED"):
                self.set_mode("GUIDED")
            if not d.telemetry.armed:
                self.arm()
            self.command_long(MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, NAN, NAN, NAN, altitude_m)
        else:
            home = self.home_altitude_amsl(home_timeout_s, tick)
            if not d.telemetry.armed:
                self.arm()
            self.command_long(MAV_CMD_NAV_TAKEOFF, NAN, 0.0, 0.0, NAN, NAN, NAN, home + altitude_m)
        if wait:
            self.wait_until(
                lambda t: t.in_air and t.altitude_m >= altitude_m - 0.5,
                timeout_s,
                f"takeoff to {altitude_m:g} m",
                tick,
            )

    def home_altitude_amsl(
        self, timeout_s: float = 5.0, tick: Callable[[], None] | None = None
    ) -> float:
        """Home altitude AMSL (m), from HOME_POSITION or GLOBAL_POSITION_INT.

        When neither has come yet it asks for HOME_POSITION (MAV_CMD_REQUEST_MESSAGE)
        and waits up to ``timeout_s``; then, on the ground, the present altitude
        AMSL stands in for home. Raises ``ConditionTimeout`` when no altitude at
        all is known, rather than let a NaN through.
        """
        t = self._require().telemetry
        if math.isnan(t.home_alt_amsl_m):
            try:
                self.command_long(MAV_CMD_REQUEST_MESSAGE, float(MSG_HOME_POSITION))
            except CommandRejected:
                pass
            try:
                self.wait_until(
                    lambda t: not math.isnan(t.home_alt_amsl_m), timeout_s, "HOME_POSITION", tick
                )
            except ConditionTimeout:
                if not (t.on_ground and math.isfinite(t.alt_amsl_m)):
                    raise ConditionTimeout(
                        f"no HOME_POSITION or GLOBAL_POSITION_INT from the vehicle on "
                        f"{self.endpoint} within {timeout_s:g} s: no altitude to take off from"
                    ) from None
                return t.alt_amsl_m
        return t.home_alt_amsl_m

    def listen(self, duration_s: float) -> int:
        """Read and fold in everything that arrives for ``duration_s`` (wall clock).

        Unlike ``poll``, which returns at the first chunk, this takes the whole
        time. Returns the number of messages handled.
        """
        self._require()
        deadline = time.monotonic() + duration_s
        count = 0
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return count
            count += self.poll(min(remaining, 0.05))

    def request_message(self, msg_id: int) -> bool:
        """MAV_CMD_REQUEST_MESSAGE for one message; False when the vehicle refuses it."""
        try:
            self.command_long(MAV_CMD_REQUEST_MESSAGE, float(msg_id))
        except CommandRejected:
            return False
        return True

    def send_setpoint(self, sp: VelocitySetpoint) -> None:
        """Send one SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED)."""
        m = self._sp_msg
        m.time_boot_ms = self._decoder.telemetry.time_boot_ms if self._decoder else 0
        m.type_mask = sp.type_mask()
        m.x = sp.north if sp.north == sp.north else 0.0
        m.y = sp.east if sp.east == sp.east else 0.0
        m.z = sp.down if sp.down == sp.down else 0.0
        m.vx = sp.vn
        m.vy = sp.ve
        m.vz = sp.vd if sp.vd == sp.vd else 0.0
        m.yaw = sp.yaw if sp.yaw == sp.yaw else 0.0
        m.yaw_rate = sp.yaw_rate if sp.yaw_rate == sp.yaw_rate else 0.0
        self.send(m)
        if self.lockstep:
            self._owed += 1

    def start_offboard(
        self,
        sp: VelocitySetpoint,
        prestream_s: float = 0.5,
        rate_hz: float = 20.0,
    ) -> None:
        """Stream ``sp`` for ``prestream_s`` then switch to OFFBOARD (PX4) / GUIDED (ArduPilot).

        PX4 refuses OFFBOARD unless setpoints already stream. In lockstep the
        pre-stream is ``prestream_s * rate_hz`` steps (vehicle time) and the
        call returns right after the switch; in real time it is wall-clock
        time and one more setpoint follows the switch.
        """
        self._require()
        n = max(1, int(round(prestream_s * rate_hz)))
        for _ in range(n):
            if self.lockstep:
                self.step(sp)
            else:
                self.send_setpoint(sp)
                self.listen(1.0 / rate_hz)
        self.set_mode("OFFBOARD")
        if not self.lockstep:
            self.send_setpoint(sp)

    @property
    def frame_count(self) -> int:
        """Telemetry frames seen so far (each closed by ``frame_marker``, LOCAL_POSITION_NED)."""
        return self._marker_count

    def wait_frame(self, after: int, timeout_s: float = 2.0) -> Telemetry:
        """Read until ``frame_count`` exceeds ``after`` (in lockstep, and every frame owed
        to a sent setpoint has come); return the snapshot then.

        Raises ``StepTimeout`` when no frame closes within ``timeout_s``.
        """
        d = self._require()
        read = self._transport.read
        parse = self._mav.parse_buffer
        dispatch = self._dispatch
        deadline = 0.0
        while self._marker_count <= after or self._owed:
            data = read(0.0)
            if not data:
                now = time.monotonic()
                if deadline == 0.0:
                    deadline = now + timeout_s
                elif now >= deadline:
                    raise StepTimeout(
                        f"no telemetry frame within {timeout_s:g} s on {self.endpoint}"
                    )
                data = read(min(0.05, deadline - now))
                if not data:
                    continue
            msgs = parse(data)
            if msgs:
                for msg in msgs:
                    dispatch(msg)
        return d.telemetry.copy()

    def settle(self, timeout_s: float = 2.0) -> None:
        """In lockstep, read until every frame owed to a sent setpoint has come."""
        if self._owed:
            self.wait_frame(self._marker_count - 1, timeout_s)

    def step(self, sp: VelocitySetpoint, timeout_s: float | None = None) -> Telemetry:
        """Send one setpoint and return the telemetry frame that answers it.

        With ``lockstep`` set, the vehicle advances one control period per
        setpoint and answers each with one frame; the client counts the frames
        it is owed, so a setpoint sent with ``send_setpoint`` in between never
        shifts the answers. In real time this is the next frame after the send.
        In lockstep a GCS heartbeat also goes out once per second of vehicle
        time, so a vehicle running faster than real time still hears from its GCS.
        ``timeout_s`` defaults to ``step_timeout_s`` (2 s).
        """
        d = self._require()
        if timeout_s is None:
            timeout_s = self.step_timeout_s
        self.poll(0.0)
        if self.lockstep:
            ms = d.telemetry.time_boot_ms
            if ms - self._sim_heartbeat_ms >= 1000 or ms < self._sim_heartbeat_ms:
                self._sim_heartbeat_ms = ms
                self._send_heartbeat()
        before = self._marker_count
        self.send_setpoint(sp)
        return self.wait_frame(before, timeout_s)

    def hold(self) -> None:
        """Stop and hold position (PX4 AUTO.LOITER, ArduCopter BRAKE)."""
        self.set_mode("HOLD")

    def return_to_launch(self) -> None:
        """Switch to RTL (PX4 AUTO.RTL, ArduCopter RTL)."""
        self.set_mode("RTL")

    def land(
        self, wait: bool = True, timeout_s: float = 60.0, tick: Callable[[], None] | None = None
    ) -> None:
        """Switch to LAND; with ``wait`` return once the landed state is ON_GROUND."""
        self.set_mode("LAND")
        if wait:
            self.wait_until(lambda t: t.on_ground, timeout_s, "landing", tick)
