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

from .flight import (
    DEFAULT_STREAM_RATES_HZ,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    FlightActions,
)
from .lockstep import LockstepFrames
from .mavlink_commands import CommandProtocol
from .mavlink_connection import SURVIVOR_COMPONENT, MavlinkConnection
from .mavlink_errors import (
    CommandRejected,
    CommandTimeout,
    ConditionTimeout,
    HeartbeatTimeout,
    MavlinkError,
    StepTimeout,
    command_name,
    result_name,
)
from .setpoint import TYPE_MASK_VELOCITY_YAW, VelocitySetpoint

__all__ = [
    "DEFAULT_STREAM_RATES_HZ",
    "MAV_CMD_COMPONENT_ARM_DISARM",
    "MAV_CMD_DO_SET_MODE",
    "MAV_CMD_NAV_TAKEOFF",
    "SURVIVOR_COMPONENT",
    "TYPE_MASK_VELOCITY_YAW",
    "CommandRejected",
    "CommandTimeout",
    "ConditionTimeout",
    "HeartbeatTimeout",
    "MavlinkClient",
    "MavlinkError",
    "StepTimeout",
    "VelocitySetpoint",
    "command_name",
    "result_name",
]


class MavlinkClient(FlightActions, LockstepFrames, CommandProtocol, MavlinkConnection):
    """One autopilot on one endpoint: connection, commands, flight actions and lockstep
    frames (see ``MavlinkConnection`` for the arguments)."""

    def __enter__(self) -> MavlinkClient:
        return self
