"""Simulator-only world control: reset an episode, pause, step, read events.

Only this project's simulator has these. They travel as standard
common-dialect messages to and from a separate component (25,
MAV_COMP_ID_USER1), which a real autopilot does not have; a client flies
without them. See docs/PROTOCOL.md for the vehicle's side:

- COMMAND_LONG MAV_CMD_USER_1 reset (param1 seed or NaN, param2 airborne,
  param3 start in OFFBOARD), USER_2 pause / resume, USER_3 step N control
  periods, USER_4 report the episode; each answered by COMMAND_ACK.
- PARAM_EXT_SET "MISSION" chooses the mission the next reset loads.
- Events arrive as NAMED_VALUE_INT (name, value = control step,
  time_boot_ms = event time).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from .mavlink_client import MavlinkClient, MavlinkError
from .telemetry import Telemetry

WORLD_CONTROL_COMPONENT = 25
MAV_CMD_USER_1 = 31010
MAV_CMD_USER_2 = 31011
MAV_CMD_USER_3 = 31012
MAV_CMD_USER_4 = 31013
MSG_NAMED_VALUE_INT = 252
MSG_STATUSTEXT = 253
MSG_PARAM_EXT_ACK = 324
PARAM_ACK_ACCEPTED = 0
MAV_PARAM_EXT_TYPE_CUSTOM = 11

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


class SimWorldControl:
    """Simulator-only calls on a connected ``MavlinkClient``; events collect in ``events``."""

    def __init__(self, client: MavlinkClient, component: int = WORLD_CONTROL_COMPONENT) -> None:
        self.client = client
        self.component = component
        self.events: list[WorldEvent] = []
        self.texts: list[str] = []
        self.values: dict[str, int] = {}
        self._param_ack = None
        client.add_listener(MSG_NAMED_VALUE_INT, self._on_named_value)
        client.add_listener(MSG_STATUSTEXT, self._on_statustext)
        client.add_listener(MSG_PARAM_EXT_ACK, self._on_param_ext_ack)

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
        c = self.client
        c.settle(timeout_s)
        before = c.frame_count
        c.command_long(command, p1, p2, p3, component=self.component)
        c.wait_frame(before, timeout_s)
        return c.live_telemetry.copy()

    def set_mission(self, mission: str, timeout_s: float = 5.0) -> None:
        """Choose the mission (name in the simulator's missions folder) the next reset loads."""
        c = self.client
        self._param_ack = None
        msg = mavlink.MAVLink_param_ext_set_message(
            c.target_system,
            self.component,
            b"MISSION",
            mission.encode(),
            MAV_PARAM_EXT_TYPE_CUSTOM,
        )
        deadline = time.monotonic() + timeout_s
        c.send(msg)
        while self._param_ack is None:
            if time.monotonic() >= deadline:
                raise MavlinkError(f"no PARAM_EXT_ACK for MISSION={mission!r} on {c.endpoint}")
            c.poll(0.05)
        if self._param_ack.param_result != PARAM_ACK_ACCEPTED:
            raise MavlinkError(f"mission {mission!r} refused by the simulator: {self.texts[-1:]}")

    def reset(
        self,
        seed: int | None = None,
        mission: str | None = None,
        airborne: bool = True,
        offboard: bool = False,
        timeout_s: float = 10.0,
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

    def step(self, steps: int = 1, timeout_s: float = 10.0) -> Telemetry:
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
