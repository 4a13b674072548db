"""Telemetry streams: what the vehicle sends, at which rate, packed from pre-built messages.

Every message object is built once and refilled in place. Rates count in
"ticks": one tick per control period (one simulator step, or one real-time
period while paused). A stream is due when its tick comes; streams at or above
the control rate go out every tick. Times are the simulator clock.

Each link of the vehicle has its own ``Schedule`` (rates and due ticks), as
each PX4 MAVLink instance has its own streams: SET_MESSAGE_INTERVAL changes
the schedule of the link it came on, and a schedule's streams go out on its
link only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from .mission_flight import MissionFlight
from .telemetry_messages import TelemetryMessages, VehicleView
from .telemetry_requested import MESSAGE_IDS, RequestedMessages


class TelemetryVehicle(VehicleView, Protocol):
    """A ``VehicleView`` with the links the streams go out on and the mission flight."""

    input_channel: int
    mission_flight: MissionFlight

    def only_channel(self, index: int | None) -> int | None: ...


class Stream:
    """One periodic message: its rate (Hz, ``EVERY_STEP`` or 0) and the next tick it is due."""

    __slots__ = ("msg_id", "name", "send", "default_hz", "hz", "interval", "next_due")

    def __init__(self, msg_id: int, name: str, send, hz: float, control_hz: float) -> None:
        self.msg_id = msg_id
        self.name = name
        self.send = send
        self.default_hz = hz
        self.next_due = 0.0
        self.set_rate(hz, control_hz)

    def set_rate(self, hz: float, control_hz: float) -> None:
        self.hz = hz
        if hz <= 0.0:
            self.interval = 0.0
        elif hz >= control_hz:
            self.interval = 1.0
        else:
            self.interval = control_hz / hz

    def interval_us(self, control_hz: float) -> int:
        """MESSAGE_INTERVAL.interval_us of the stream as it is sent (-1: off)."""
        if self.interval <= 0.0:
            return -1
        return round(self.interval * 1e6 / control_hz)

    def send_once(self) -> None:
        """The message now (MAV_CMD_REQUEST_MESSAGE), whatever the stream's rate."""
        self.send()


class Schedule:
    """The streams of one link: a ``Stream`` per message, in frame order, and by id."""

    def __init__(self, streams: list[Stream]) -> None:
        self.streams = streams
        self.by_id = {s.msg_id: s for s in streams}


class TelemetryStreams:
    """The vehicle's telemetry streams and single-message replies.

    The messages are built and sent by two parts, ``messages`` (the streams on by
    default) and ``requested`` (on request or in some modes); the streams here
    schedule them per link.
    """

    ORDER = (
        "HEARTBEAT",
        "SYS_STATUS",
        "EXTENDED_SYS_STATE",
        "GPS_RAW_INT",
        "VFR_HUD",
        "HOME_POSITION",
        "GPS_GLOBAL_ORIGIN",
        "MISSION_CURRENT",
        "BATTERY_STATUS",
        "ATTITUDE",
        "GLOBAL_POSITION_INT",
        "OBSTACLE_DISTANCE",
        "FOLLOW_TARGET",
        "RC_CHANNELS",
        "ATTITUDE_QUATERNION",
        "SYSTEM_TIME",
        "ORBIT_EXECUTION_STATUS",
        "PROTOCOL_VERSION",
        "LOCAL_POSITION_NED",
    )
    """Streams in the order a frame carries them; LOCAL_POSITION_NED closes a lockstep frame."""

    FRAME_MARKER = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED

    OPTIONAL = frozenset({"OBSTACLE_DISTANCE", "FOLLOW_TARGET", "RC_CHANNELS"})
    """Streams a vehicle can be built without (no range sensor, no survivor source, no RC)."""

    def __init__(
        self,
        vehicle: TelemetryVehicle,
        rates: dict[str, float],
        control_hz: float,
        absent: frozenset[str] = frozenset(),
    ) -> None:
        """``absent``: streams of ``OPTIONAL`` this vehicle does not have at all."""
        self.v = vehicle
        self.control_hz = control_hz
        unknown = set(rates) - set(self.ORDER)
        if unknown:
            raise ValueError(f"no telemetry stream named {', '.join(sorted(unknown))}")
        if not absent <= self.OPTIONAL:
            raise ValueError(f"streams that cannot be left out: {', '.join(sorted(absent))}")
        self.absent = absent
        self.rates = rates
        self.messages = TelemetryMessages(vehicle, absent)
        self.requested = RequestedMessages(vehicle)
        self._interval = mavlink.MAVLink_message_interval_message(0, 0)
        self.send_heartbeat = self.messages.send_heartbeat
        self.send_extended_sys_state = self.messages.send_extended_sys_state
        self.send_home_position = self.messages.send_home_position
        self.send_gps_global_origin = self.messages.send_gps_global_origin
        self.send_protocol_version = self.requested.send_protocol_version
        self.schedules: list[Schedule] = [self._new_schedule()]

    def _new_schedule(self) -> Schedule:
        streams = []
        for name in self.ORDER:
            if name in self.absent:
                continue
            msg_id = MESSAGE_IDS.get(name) or getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
            send = self._sender(name)
            streams.append(Stream(msg_id, name, send, self.rates.get(name, 0.0), self.control_hz))
        return Schedule(streams)

    def _sender(self, name: str) -> Callable[[], None]:
        """The part's method that sends stream ``name`` (``send_`` + its lower-case name)."""
        method = f"send_{name.lower()}"
        for part in (self, self.messages, self.requested):
            send = getattr(part, method, None)
            if send is not None:
                return send
        raise ValueError(f"no sender for telemetry stream {name}")

    def add_schedule(self) -> None:
        """Streams for one more link, at the configured rates."""
        self.schedules.append(self._new_schedule())

    @property
    def schedule(self) -> Schedule:
        """The schedule of the link the vehicle is handling input from."""
        return self.schedules[self.v.input_channel]

    @property
    def by_id(self) -> dict[int, Stream]:
        """The streams, by message id, of the link the vehicle is handling input from."""
        return self.schedule.by_id

    # -- scheduling ---------------------------------------------------------------------
    def restart(self, tick: int) -> None:
        """Make every stream due at ``tick`` (a new episode starts with a full frame)."""
        self.requested.restart_clock()
        for sched in self.schedules:
            for s in sched.streams:
                s.next_due = float(tick)

    def due_now(self, msg_ids: tuple[int, ...], tick: int) -> None:
        """Make these streams due at ``tick`` (state changes go out in the next frame)."""
        for sched in self.schedules:
            for msg_id in msg_ids:
                s = sched.by_id[msg_id]
                if s.interval:
                    s.next_due = min(s.next_due, float(tick))

    def set_control_rate(self, control_hz: float) -> None:
        """A mission with another control rate: keep every stream's rate in Hz."""
        self.control_hz = control_hz
        for sched in self.schedules:
            for s in sched.streams:
                s.set_rate(s.hz, control_hz)

    def emit(self, tick: int) -> None:
        """Send every stream due at ``tick``, in frame order, each link its own."""
        v = self.v
        for index, sched in enumerate(self.schedules):
            before = v.only_channel(index)
            try:
                for s in sched.streams:
                    interval = s.interval
                    if interval and tick >= s.next_due:
                        s.send()
                        nxt = s.next_due + interval
                        s.next_due = nxt if nxt > tick else tick + interval
            finally:
                v.only_channel(before)

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 the configured default, else that period."""
        s = self.by_id.get(msg_id)
        if s is None or not math.isfinite(interval_us):
            return False
        if interval_us == 0:
            hz = s.default_hz
        elif interval_us < 0:
            hz = 0.0
        else:
            hz = 1e6 / interval_us
        s.set_rate(hz, self.control_hz)
        return True

    def send_mission_current(self) -> None:
        self.v.mission_flight.send_current()

    def send_interval(self, msg_id: int) -> None:
        """MESSAGE_INTERVAL for one message id (0: not a stream of this vehicle)."""
        s = self.by_id.get(msg_id)
        m = self._interval
        m.message_id = msg_id
        m.interval_us = s.interval_us(self.control_hz) if s is not None else 0
        self.v.send(m)
