"""Simulator-only world control: reset an episode, pause, step, read events.

Only this project's simulator has these. They travel as standard
common-dialect messages to and from a separate component (25,
MAV_COMP_ID_USER1), which a real autopilot does not have; a client flies
without them. See docs/PROTOCOL.md for the vehicle's side:

- COMMAND_LONG MAV_CMD_USER_1 reset (param1 seed or NaN, param2 airborne,
  param3 start in OFFBOARD), USER_2 pause / resume, USER_3 step N control
  periods, USER_4 report the episode; each answered by COMMAND_ACK.
- PARAM_EXT_SET "MISSION" chooses the mission the next reset loads,
  "HUMAN_PROFILE" the survivor's profile; PARAM_EXT_ACK answers with what the
  next reset runs, PARAM_EXT_REQUEST_READ asks for it.
- Events arrive as NAMED_VALUE_INT (name, value = control step,
  time_boot_ms = event time).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_client import MavlinkClient, MavlinkError
from agents.link.vehicle_telemetry import Telemetry

WORLD_CONTROL_COMPONENT = mavlink.MAV_COMP_ID_USER1
MAV_CMD_USER_1 = mavlink.MAV_CMD_USER_1
MAV_CMD_USER_2 = mavlink.MAV_CMD_USER_2
MAV_CMD_USER_3 = mavlink.MAV_CMD_USER_3
MAV_CMD_USER_4 = mavlink.MAV_CMD_USER_4
MSG_NAMED_VALUE_INT = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT
MSG_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT
MSG_PARAM_EXT_VALUE = mavlink.MAVLINK_MSG_ID_PARAM_EXT_VALUE
MSG_PARAM_EXT_ACK = mavlink.MAVLINK_MSG_ID_PARAM_EXT_ACK
PARAM_ACK_ACCEPTED = mavlink.PARAM_ACK_ACCEPTED
MAV_PARAM_EXT_TYPE_CUSTOM = mavlink.MAV_PARAM_EXT_TYPE_CUSTOM

TERMINAL_EVENTS = frozenset({"collision", "arrival", "human_fail", "batt_empty", "out_area"})
"""NAMED_VALUE_INT names of the events that end an episode."""


@dataclass(frozen=True, slots=True)
class WorldEvent:
    """One simulation event: its name, the control step and the time it happened."""

    name: str
    step: int
    time_boot_ms: int

    @property
    def terminal(self) -> bool:
        return self.name in TERMINAL_EVENTS


class WorldMismatch(MavlinkError):
    """The simulator runs another mission or profile than the agent's and cannot switch."""


class SimWorldControl:
    """Simulator-only calls on a connected ``MavlinkClient``; events collect in ``events``."""

    def __init__(self, client: MavlinkClient, component: int = WORLD_CONTROL_COMPONENT) -> None:
        self.client = client
        self.component = component
        self.events: list[WorldEvent] = []
        self.texts: list[str] = []
        self.values: dict[str, int] = {}
        self._param_ack = None
        self._param_values: dict[str, str] = {}
        self._texts_before = 0
        client.add_listener(MSG_NAMED_VALUE_INT, self._on_named_value)
        client.add_listener(MSG_STATUSTEXT, self._on_statustext)
        client.add_listener(MSG_PARAM_EXT_ACK, self._on_param_ext_ack)
        client.add_listener(MSG_PARAM_EXT_VALUE, self._on_param_ext_value)

    def _on_named_value(self, msg) -> None:
        if msg._header.srcComponent != self.component:
            return
        name = _text(msg.name)
        self.values[name] = msg.value
        if name not in ("seed", "step", "max_steps", "paused"):
            self.events.append(WorldEvent(name, msg.value, msg.time_boot_ms))

    def _on_statustext(self, msg) -> None:
        if msg._header.srcComponent == self.component:
            self.texts.append(_text(msg.text))

    def _on_param_ext_ack(self, msg) -> None:
        if msg._header.srcComponent == self.component:
            self._param_ack = msg

    def _on_param_ext_value(self, msg) -> None:
        if msg._header.srcComponent == self.component:
            self._param_values[_text(msg.param_id)] = _text(msg.param_value)

    def pop_events(self) -> list[WorldEvent]:
        """The events received since the last call."""
        out, self.events = self.events, []
        return out

    def terminal_event(self) -> WorldEvent | None:
        """The first episode-ending event received and not yet popped, if any."""
        for ev in self.events:
            if ev.terminal:
                return ev
        return None

    def _command_then_frame(self, command: int, p1: float, p2: float, p3: float, timeout_s: float):
        """Send a reset or step and return the frame that follows it.

        The command may take the simulator seconds (a reset writes the last episode's
        video), so the client keeps resending at its pace (0.5 s) for all of ``timeout_s``
        instead of giving up after four attempts: a resend is answered, not run again
        (docs/PROTOCOL.md), while a client that gave up after 2 s would end the run."""
        c = self.client
        c.settle(timeout_s)
        before = c.frame_count
        retries = min(255, max(c.command_retries, math.ceil(timeout_s / c.command_timeout_s) - 1))
        c.command_long(command, p1, p2, p3, component=self.component, retries=retries)
        c.wait_frame(before, timeout_s)
        return c.live_telemetry.copy()

    def _set_param(self, name: str, value: str, timeout_s: float):
        c = self.client
        self._param_ack = None
        self._texts_before = len(self.texts)
        msg = mavlink.MAVLink_param_ext_set_message(
            c.target_system,
            self.component,
            name.encode(),
            value.encode(),
            MAV_PARAM_EXT_TYPE_CUSTOM,
        )
        deadline = time.monotonic() + timeout_s
        c.send(msg)
        while self._param_ack is None:
            if time.monotonic() >= deadline:
                raise MavlinkError(f"no PARAM_EXT_ACK for {name}={value!r} on {c.endpoint}")
            c.poll(0.05)
        return self._param_ack

    def read_param(self, name: str, timeout_s: float = 5.0) -> str:
        """A world-control string parameter (MISSION, HUMAN_PROFILE): what the next reset runs."""
        c = self.client
        self._param_values.pop(name, None)
        c.send(
            mavlink.MAVLink_param_ext_request_read_message(
                c.target_system, self.component, name.encode(), -1
            )
        )
        deadline = time.monotonic() + timeout_s
        while name not in self._param_values:
            if time.monotonic() >= deadline:
                raise MavlinkError(
                    f"no world-control answer for {name} on {c.endpoint} within {timeout_s:g} s"
                )
            c.poll(0.05)
        return self._param_values[name]

    def set_mission(self, mission: str, timeout_s: float = 5.0) -> str:
        """Choose the mission (name in the simulator's missions folder) the next reset loads;
        returns the mission's name as the simulator answers it."""
        ack = self._set_param("MISSION", mission, timeout_s)
        if ack.param_result != PARAM_ACK_ACCEPTED:
            raise MavlinkError(f"mission {mission!r} refused by the simulator: {self.texts[-1:]}")
        return _text(ack.param_value)

    def select(
        self, file_name: str, mission: str, human_profile: str, timeout_s: float = 5.0
    ) -> tuple[str, str]:
        """Make the next reset run ``mission`` with the survivor ``human_profile``.

        Asks what the simulator runs and switches only what differs: the
        mission by ``file_name`` (a name in the simulator's missions folder),
        then the profile. Returns (mission, profile) as the simulator answers;
        raises ``WorldMismatch`` naming both when it cannot switch.
        """
        try:
            running = self.read_param("MISSION", timeout_s)
        except MavlinkError:
            raise WorldMismatch(
                f"the simulator on {self.client.endpoint} does not say which mission it runs "
                f"(no world control on component {self.component}?), so it cannot be asked "
                f"for {mission!r}"
            ) from None
        if running != mission:
            ack = self._set_param("MISSION", file_name, timeout_s)
            if ack.param_result != PARAM_ACK_ACCEPTED or _text(ack.param_value) != mission:
                raise WorldMismatch(
                    f"the simulator on {self.client.endpoint} runs mission {running!r} and "
                    f"cannot switch to {mission!r} ({file_name!r}: {self._refusal(ack)})"
                )
            running = mission
        profile = self.read_param("HUMAN_PROFILE", timeout_s)
        if profile != human_profile:
            ack = self._set_param("HUMAN_PROFILE", human_profile, timeout_s)
            if ack.param_result != PARAM_ACK_ACCEPTED or _text(ack.param_value) != human_profile:
                raise WorldMismatch(
                    f"the simulator on {self.client.endpoint} runs mission {running!r} with "
                    f"survivor profile {profile!r} and cannot switch to {human_profile!r} "
                    f"({self._refusal(ack)})"
                )
            profile = human_profile
        return running, profile

    def set_faults(self, schedule: str, timeout_s: float = 5.0) -> str:
        """Inject these failures in every episode from the next reset on (world control's
        FAULTS: "gps_off@5,motor_partial", "none"); returns the schedule as the simulator
        answers it, or raises ``MavlinkError`` with its reason."""
        ack = self._set_param("FAULTS", schedule, timeout_s)
        if ack.param_result != PARAM_ACK_ACCEPTED:
            raise MavlinkError(f"fault schedule {schedule!r} refused: {self._refusal(ack)}")
        return _text(ack.param_value)

    def _refusal(self, ack) -> str:
        if ack.param_result == PARAM_ACK_ACCEPTED:
            return f"it answered {_text(ack.param_value)!r}"
        said = self.texts[self._texts_before :]
        return "; ".join(said) if said else f"PARAM_EXT_ACK result {ack.param_result}"

    def reset(
        self,
        seed: int | None = None,
        mission: str | None = None,
        airborne: bool = True,
        offboard: bool = False,
        timeout_s: float = 30.0,
    ) -> Telemetry:
        """New episode (seed ``None``: the simulator's next); returns its first telemetry frame.

        ``airborne`` starts armed and hovering at the mission altitude,
        ``offboard`` already in OFFBOARD (GUIDED) holding there.
        """
        if mission is not None:
            self.set_mission(mission, timeout_s)
        self.events.clear()
        p1 = math.nan if seed is None else float(seed)
        return self._command_then_frame(
            MAV_CMD_USER_1, p1, float(airborne), float(offboard), timeout_s
        )

    def pause(self, paused: bool = True) -> None:
        """Pause (or resume) the clock: real time stops; in lockstep setpoints stop
        advancing it, and only ``step`` does."""
        self.client.command_long(MAV_CMD_USER_2, float(paused), component=self.component)

    def step(self, steps: int = 1, timeout_s: float = 30.0) -> Telemetry:
        """Advance ``steps`` control periods (lockstep, or paused real time); returns the frame."""
        return self._command_then_frame(MAV_CMD_USER_3, float(steps), 0.0, 0.0, timeout_s)

    def status(self, timeout_s: float = 2.0) -> dict[str, int]:
        """The episode as the simulator reports it: seed, step, max_steps, paused."""
        c = self.client
        for key in ("seed", "step", "max_steps", "paused"):
            self.values.pop(key, None)
        c.command_long(MAV_CMD_USER_4, component=self.component)
        deadline = time.monotonic() + timeout_s
        while "paused" not in self.values:
            if time.monotonic() >= deadline:
                raise MavlinkError(f"no episode report from the simulator on {c.endpoint}")
            c.poll(0.05)
        return {k: self.values[k] for k in ("seed", "step", "max_steps", "paused")}


def _text(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", "replace")
    return raw.split("\x00", 1)[0]
