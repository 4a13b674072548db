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

The client is four parts, each an object of its own: the connection
(``mavlink_connection``: link, heartbeats, dispatch, telemetry), the command
channel (``mavlink_commands``: acks and retries), the frame stepper
(``lockstep``: setpoints and the frames owed to them) and the flight actions
(``flight``: modes, arming, takeoff, offboard, landing). ``MavlinkClient``
composes them and forwards their public calls.
"""

from __future__ import annotations

from collections import deque

from agents.link.flight_actions import (
    DEFAULT_STREAM_RATES_HZ,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    FlightActions,
)
from agents.link.lockstep import FrameStepper
from agents.link.mavlink_commands import COMMAND_RETRIES, COMMAND_TIMEOUT_S, CommandChannel
from agents.link.mavlink_connection import (
    MAV_COMP_ID_AUTOPILOT1,
    MAV_COMP_ID_MISSIONPLANNER,
    SURVIVOR_COMPONENT,
    MavlinkConnection,
)
from agents.link.mavlink_errors import (
    CommandRejected,
    CommandTimeout,
    ConditionTimeout,
    HeartbeatTimeout,
    MavlinkError,
    StepTimeout,
    command_name,
    result_name,
)
from agents.link.mavlink_modes import Autopilot
from agents.link.mavlink_transport import ByteEndpoint
from agents.link.setpoint import TYPE_MASK_VELOCITY_YAW, VelocitySetpoint
from agents.link.vehicle_telemetry import MSG_LOCAL_POSITION_NED, Telemetry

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


class MavlinkClient:
    """One autopilot on one endpoint: a connection, its command channel, its frame
    stepper and the flight actions on them (``connection``, ``commands``, ``frames``,
    ``flight``), with their public calls forwarded.

    ``endpoint`` and the component arguments as ``MavlinkConnection``;
    ``command_timeout_s`` and ``command_retries`` as ``CommandChannel``;
    ``lockstep`` as ``FrameStepper``.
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
        command_timeout_s: float = COMMAND_TIMEOUT_S,
        command_retries: int = COMMAND_RETRIES,
        heartbeat_period_s: float = 1.0,
        frame_marker: int = MSG_LOCAL_POSITION_NED,
        lockstep: bool = False,
    ) -> None:
        self.connection = MavlinkConnection(
            endpoint,
            system_id=system_id,
            component_id=component_id,
            autopilot_component=autopilot_component,
            survivor_component=survivor_component,
            obstacle_component=obstacle_component,
            heartbeat_period_s=heartbeat_period_s,
            frame_marker=frame_marker,
        )
        self.commands = CommandChannel(self.connection, command_timeout_s, command_retries)
        self.frames = FrameStepper(self.connection, lockstep)
        self.flight = FlightActions(self.connection, self.commands, self.frames)
        conn, cmd, frames, flight = self.connection, self.commands, self.frames, self.flight
        self.connect = conn.connect
        self.close = conn.close
        self.send = conn.send
        self.poll = conn.poll
        self.listen = conn.listen
        self.add_listener = conn.add_listener
        self.command_long = cmd.command_long
        self.command_int = cmd.command_int
        self.request_message = cmd.request_message
        self.step = frames.step
        self.send_setpoint = frames.send_setpoint
        self.wait_frame = frames.wait_frame
        self.settle = frames.settle
        self.request_message_intervals = flight.request_message_intervals
        self.request_default_streams = flight.request_default_streams
        self.set_mode = flight.set_mode
        self.in_mode = flight.in_mode
        self.arm = flight.arm
        self.disarm = flight.disarm
        self.takeoff = flight.takeoff
        self.home_altitude_amsl = flight.home_altitude_amsl
        self.wait_until = flight.wait_until
        self.start_offboard = flight.start_offboard
        self.hold = flight.hold
        self.return_to_launch = flight.return_to_launch
        self.land = flight.land

    def __enter__(self) -> MavlinkClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.connection.close()

    # -- what the connection knows -----------------------------------------------------

    @property
    def endpoint(self) -> str:
        """The endpoint string (or "in-memory link")."""
        return self.connection.endpoint

    @property
    def connected(self) -> bool:
        """Whether ``connect`` has found an autopilot."""
        return self.connection.connected

    @property
    def target_system(self) -> int:
        """The autopilot's system id (0 before ``connect``)."""
        return self.connection.target_system

    @property
    def target_component(self) -> int:
        """The autopilot's component id."""
        return self.connection.target_component

    @property
    def autopilot_component(self) -> int:
        """The component whose HEARTBEAT ``connect`` waits for."""
        return self.connection.autopilot_component

    @property
    def survivor_component(self) -> int | None:
        """The component whose FOLLOW_TARGET is the survivor."""
        return self.connection.survivor_component

    @property
    def obstacle_component(self) -> int | None:
        """A component besides the autopilot whose OBSTACLE_DISTANCE is taken."""
        return self.connection.obstacle_component

    @property
    def autopilot(self) -> Autopilot | None:
        """The autopilot's flavour, learnt by ``connect``."""
        return self.connection.autopilot

    @property
    def vehicle_type(self) -> int:
        """MAV_TYPE of the autopilot's HEARTBEAT."""
        return self.connection.vehicle_type

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The (host, port) this client's socket is bound to (None for other links)."""
        return self.connection.local_address

    @property
    def statustexts(self) -> deque[tuple[int, str]]:
        """The latest STATUSTEXT lines as (severity, text)."""
        return self.connection.statustexts

    @property
    def statustext_count(self) -> int:
        """STATUSTEXT lines seen so far (chunks of one line count once)."""
        return self.connection.statustext_count

    @property
    def telemetry(self) -> Telemetry:
        """A snapshot of the latest telemetry (after reading what is waiting)."""
        return self.connection.telemetry

    @property
    def live_telemetry(self) -> Telemetry:
        """The client's own telemetry object, updated in place as messages arrive."""
        return self.connection.live_telemetry

    # -- commands and frames -----------------------------------------------------------

    @property
    def command_timeout_s(self) -> float:
        """Default wait for one COMMAND_ACK (settable)."""
        return self.commands.timeout_s

    @command_timeout_s.setter
    def command_timeout_s(self, value: float) -> None:
        self.commands.timeout_s = value

    @property
    def command_retries(self) -> int:
        """Default resends of an unanswered command (settable)."""
        return self.commands.retries

    @command_retries.setter
    def command_retries(self, value: int) -> None:
        self.commands.retries = value

    @property
    def lockstep(self) -> bool:
        """Whether the vehicle advances one control period per setpoint."""
        return self.frames.lockstep

    @property
    def frame_count(self) -> int:
        """Telemetry frames seen so far."""
        return self.connection.frame_count
