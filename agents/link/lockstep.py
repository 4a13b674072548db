"""Setpoints and the telemetry frames that answer them, in lockstep or real time.

A vehicle in lockstep advances its clock one control period for each
SET_POSITION_TARGET_LOCAL_NED and answers with one telemetry frame (closed by
LOCAL_POSITION_NED). The stepper counts the frames it is owed, so ``step``
returns the frame that answers its setpoint; in real time ``step`` is the next
frame after the send. Waits in lockstep move the clock by holding still.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_connection import MavlinkConnection
from agents.link.mavlink_errors import StepTimeout
from agents.link.setpoint import TYPE_MASK_VELOCITY_YAW, VelocitySetpoint
from agents.link.vehicle_telemetry import Telemetry

LOCKSTEP_STEP_TIMEOUT_S = 30.0
"""How long a lockstep client waits for a frame. The simulator computes it only when asked, so
the wait changes nothing it simulates and only tells a dead simulator; beside other load a step
may take seconds (the demo's video episodes at a slice of a busy CPU took more than 2 s)."""
REALTIME_STEP_TIMEOUT_S = 2.0
"""How long a real-time client waits for the next frame."""
FRAME_POLL_S = 0.05
"""The longest single read while waiting for a frame."""
GCS_HEARTBEAT_PERIOD_MS = 1000
"""In lockstep a GCS heartbeat goes out once per this much vehicle time."""


def _or_zero(x: float) -> float:
    """``x``, or 0.0 where it is NaN (a field the setpoint's type mask ignores)."""
    return 0.0 if math.isnan(x) else x


class FrameStepper:
    """Sends setpoints on ``connection`` and waits for the frames that answer them.

    ``lockstep``: the vehicle advances one control period per setpoint, so every
    setpoint sent is owed one frame. ``step_timeout_s`` (settable) is the default
    wait of ``step``.
    """

    def __init__(self, connection: MavlinkConnection, lockstep: bool = False) -> None:
        self.connection = connection
        self.lockstep = lockstep
        self.step_timeout_s = LOCKSTEP_STEP_TIMEOUT_S if lockstep else REALTIME_STEP_TIMEOUT_S
        self._owed = 0
        self._sim_heartbeat_ms = -1
        self._sp_msg = mavlink.MAVLink_set_position_target_local_ned_message(
            0, 0, 0, mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK_VELOCITY_YAW, *([0.0] * 11)
        )
        connection.on_frame = self._frame_came

    def _frame_came(self) -> None:
        if self._owed:
            self._owed -= 1

    @property
    def frame_count(self) -> int:
        """Telemetry frames seen so far (each closed by the connection's ``frame_marker``)."""
        return self.connection.frame_count

    def send_setpoint(self, sp: VelocitySetpoint) -> None:
        """Send one SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED)."""
        conn = self.connection
        m = self._sp_msg
        if conn.connected:
            m.target_system = conn.target_system
            m.target_component = conn.target_component
            m.time_boot_ms = conn.live_telemetry.time_boot_ms
        else:
            m.time_boot_ms = 0
        m.type_mask = sp.type_mask()
        m.x = _or_zero(sp.north)
        m.y = _or_zero(sp.east)
        m.z = _or_zero(sp.down)
        m.vx = sp.vn
        m.vy = sp.ve
        m.vz = _or_zero(sp.vd)
        m.yaw = _or_zero(sp.yaw)
        m.yaw_rate = _or_zero(sp.yaw_rate)
        conn.send(m)
        if self.lockstep:
            self._owed += 1

    def wait_frame(self, after: int, timeout_s: float = 2.0) -> Telemetry:
        """Read until ``frame_count`` exceeds ``after`` (in lockstep, and every frame owed
        to a sent setpoint has come); return the snapshot then.

        Raises ``StepTimeout`` when no frame closes within ``timeout_s``.
        """
        conn = self.connection
        d = conn.require()
        receive = conn.receive_once
        deadline = 0.0
        while conn.frame_count <= after or self._owed:
            if not receive(0.0):
                now = time.monotonic()
                if deadline == 0.0:
                    deadline = now + timeout_s
                elif now >= deadline:
                    raise StepTimeout(
                        f"no telemetry frame within {timeout_s:g} s on {conn.endpoint}"
                    )
                receive(min(FRAME_POLL_S, deadline - now))
        return d.telemetry.copy()

    def settle(self, timeout_s: float = 2.0) -> None:
        """In lockstep, read until every frame owed to a sent setpoint has come."""
        if self._owed:
            self.wait_frame(self.connection.frame_count - 1, timeout_s)

    def step(self, sp: VelocitySetpoint, timeout_s: float | None = None) -> Telemetry:
        """Send one setpoint and return the telemetry frame that answers it.

        With ``lockstep`` set, the vehicle advances one control period per
        setpoint and answers each with one frame; the stepper counts the frames
        it is owed, so a setpoint sent with ``send_setpoint`` in between never
        shifts the answers. In real time this is the next frame after the send.
        In lockstep a GCS heartbeat also goes out once per second of vehicle
        time, so a vehicle running faster than real time still hears from its GCS.
        ``timeout_s`` defaults to ``step_timeout_s`` (2 s; in lockstep 30 s).
        """
        conn = self.connection
        d = conn.require()
        if timeout_s is None:
            timeout_s = self.step_timeout_s
        conn.poll(0.0)
        if self.lockstep:
            ms = d.telemetry.time_boot_ms
            last = self._sim_heartbeat_ms
            if ms - last >= GCS_HEARTBEAT_PERIOD_MS or ms < last:
                self._sim_heartbeat_ms = ms
                conn.send_heartbeat()
        before = conn.frame_count
        self.send_setpoint(sp)
        return self.wait_frame(before, timeout_s)

    def hold_tick(self) -> None:
        """One step holding still (zero velocity, the present yaw, 0 while it is unknown)."""
        yaw = self.connection.require().telemetry.yaw
        self.step(VelocitySetpoint(0.0, 0.0, 0.0, _or_zero(yaw)))
