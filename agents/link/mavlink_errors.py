"""The MAVLink client's errors, and readable names of command ids and results."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink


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
