"""The world-control component: what only a simulator has, on standard common-dialect messages.

It is its own MAVLink component (``MAV_COMP_ID_USER1`` = 25 by default), so a
real autopilot would never answer it and a client flies without it:

- COMMAND_LONG to this component: MAV_CMD_USER_1 reset an episode, USER_2
  pause / resume, USER_3 step N control periods, USER_4 report the episode;
  each answered by COMMAND_ACK from this component.
- PARAM_EXT_SET "MISSION" (a string) chooses the mission the next reset loads,
  "HUMAN_PROFILE" the survivor's profile (a drone design of missions/humans.toml),
  "FAULTS" the failures every episode from the next reset on injects
  (``failures.parse_schedule``: "gps_off@5,motor_partial"); each PARAM_EXT_ACK
  answers with what the next reset runs.
- NAMED_VALUE_INT "fault" when a scheduled failure starts and "fs_ACTION" (fs_hold,
  fs_land, ...) when the vehicle takes a failsafe action, beside a STATUSTEXT.
- Events of the simulation (collision, arrival, human failure, battery empty,
  ...) go out as NAMED_VALUE_INT (machine-readable: name, value = control step,
  time_boot_ms = event time) and STATUSTEXT (for people) from this component.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from ..events import Event, EventKind
from ..mission import Mission, load_mission
from ..sim import Simulator
from ..survivor import load_profiles
from ..tomlconfig import ConfigError, missions_dir
from .command_reply import Command, Reply
from .failures import Failures, parse_schedule

RESET = mavlink.MAV_CMD_USER_1
PAUSE = mavlink.MAV_CMD_USER_2
STEP = mavlink.MAV_CMD_USER_3
STATUS = mavlink.MAV_CMD_USER_4

MAX_STEPS_PER_REQUEST = 10000
MAX_SEED = 1 << 24
"""Seeds go in a float32 parameter: integers up to 2**24 are exact."""

EVENT_NAMES = {
    EventKind.COLLISION: "collision",
    EventKind.ARRIVAL: "arrival",
    EventKind.HUMAN_FAILURE: "human_fail",
    EventKind.BATTERY_EMPTY: "batt_empty",
    EventKind.OUT_OF_AREA: "out_area",
    EventKind.UNSAFE_PROXIMITY: "unsafe",
    EventKind.SURVIVOR_FLEEING: "fleeing",
    EventKind.LANDED: "landed",
    EventKind.TAKEN_OFF: "taken_off",
}
"""NAMED_VALUE_INT.name (at most 10 characters) of each event kind."""

_SEVERITY = {
    EventKind.COLLISION: mavlink.MAV_SEVERITY_CRITICAL,
    EventKind.HUMAN_FAILURE: mavlink.MAV_SEVERITY_CRITICAL,
    EventKind.BATTERY_EMPTY: mavlink.MAV_SEVERITY_CRITICAL,
    EventKind.OUT_OF_AREA: mavlink.MAV_SEVERITY_WARNING,
    EventKind.ARRIVAL: mavlink.MAV_SEVERITY_NOTICE,
}

PARAM_MISSION = "MISSION"
PARAM_HUMAN_PROFILE = "HUMAN_PROFILE"
PARAM_FAULTS = "FAULTS"
_PARAMS = (PARAM_MISSION, PARAM_HUMAN_PROFILE, PARAM_FAULTS)

logger = logging.getLogger("uav_sar_sim.mavlink")


def _is_count(value: float, lo: int, hi: int) -> bool:
    return math.isfinite(value) and value == int(value) and lo <= value <= hi


class EpisodeClock(Protocol):
    """What world control drives of the vehicle: its episodes and its lockstep clock."""

    lockstep: bool
    paused: bool

    def reset_episode(
        self,
        seed: int | None = None,
        mission: Mission | None = None,
        airborne: bool = False,
        offboard: bool = False,
    ) -> None: ...

    def after_reset(self) -> None: ...

    def advance(self, steps: int = 1) -> None: ...


class WorldControl:
    """Reset, pause, step and event reports of the simulated world.

    ``episodes`` is the vehicle's episode clock, ``send(msg, component)`` and
    ``statustext(severity, text, component)`` queue messages on its links; the
    ``failures`` hold the FAULTS schedule.
    """

    def __init__(
        self,
        episodes: EpisodeClock,
        sim: Simulator,
        failures: Failures,
        send: Callable[[mavlink.MAVLink_message, int], None],
        statustext: Callable[[int, str, int], None],
        component: int,
        enabled: bool = True,
    ) -> None:
        """``enabled=False``: the component does not exist on the wire (a real autopilot);
        events are only logged."""
        self.episodes = episodes
        self.sim = sim
        self.failures = failures
        self.send = send
        self.statustext = statustext
        self.enabled = enabled
        self.component = component
        self.next_mission: Mission | None = None
        self._step_limit_reported = False

    # -- commands --------------------------------------------------------------------------
    def handle(self, cmd: Command) -> Reply:
        """A COMMAND_LONG / COMMAND_INT addressed to this component."""
        if cmd.command == RESET:
            return self._reset(cmd)
        if cmd.command == PAUSE:
            return self._pause(cmd)
        if cmd.command == STEP:
            return self._step(cmd)
        if cmd.command == STATUS:
            return Reply(mavlink.MAV_RESULT_ACCEPTED, after=self.send_status)
        return Reply(mavlink.MAV_RESULT_UNSUPPORTED, "unsupported world-control command")

    def _reset(self, cmd: Command) -> Reply:
        seed: int | None = None
        if not math.isnan(cmd.p1):
            if not _is_count(cmd.p1, 0, MAX_SEED):
                return Reply(mavlink.MAV_RESULT_DENIED, f"seed {cmd.p1!r} not an integer 0..2**24")
            seed = int(cmd.p1)
        airborne = cmd.p2 == 1.0
        offboard = cmd.p3 == 1.0
        if cmd.p2 not in (0.0, 1.0) or cmd.p3 not in (0.0, 1.0):
            return Reply(mavlink.MAV_RESULT_DENIED, "param2 and param3 must be 0 or 1")
        mission = self.next_mission
        self.next_mission = None
        self.episodes.reset_episode(
            seed=seed, mission=mission, airborne=airborne, offboard=offboard
        )
        self._step_limit_reported = False
        return Reply(mavlink.MAV_RESULT_ACCEPTED, after=self.episodes.after_reset)

    def _pause(self, cmd: Command) -> Reply:
        if cmd.p1 not in (0.0, 1.0):
            return Reply(mavlink.MAV_RESULT_DENIED, "param1 must be 1 (pause) or 0 (resume)")
        self.episodes.paused = cmd.p1 == 1.0
        return Reply(mavlink.MAV_RESULT_ACCEPTED)

    def _step(self, cmd: Command) -> Reply:
        n = cmd.p1 if cmd.p1 != 0.0 else 1.0
        if not _is_count(n, 1, MAX_STEPS_PER_REQUEST):
            return Reply(
                mavlink.MAV_RESULT_DENIED, f"steps {cmd.p1!r} not in 1..{MAX_STEPS_PER_REQUEST}"
            )
        v = self.episodes
        if not v.lockstep and not v.paused:
            return Reply(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "pause before stepping")
        count = int(n)
        return Reply(mavlink.MAV_RESULT_ACCEPTED, after=lambda: v.advance(count))

    # -- mission and profile choice (PARAM_EXT) -------------------------------------------
    def _upcoming(self) -> Mission:
        """The mission (with its survivor profile) the next reset runs."""
        return self.next_mission if self.next_mission is not None else self.sim.mission

    def _choose(self, mission: Mission) -> None:
        """Run ``mission`` from the next reset on; the running one stays as it is."""
        running = self.sim.mission
        same = dataclasses.replace(mission, path=running.path) == running
        self.next_mission = None if same else mission

    def _value_of(self, name: str) -> str:
        if name == PARAM_FAULTS:
            return ",".join(str(f) for f in self.failures.schedule) or "none"
        m = self._upcoming()
        return m.name if name == PARAM_MISSION else m.human.profile

    def _send_value(self, name: str, index: int) -> None:
        self.send(
            mavlink.MAVLink_param_ext_value_message(
                name.encode(),
                self._value_of(name).encode()[:128],
                mavlink.MAV_PARAM_EXT_TYPE_CUSTOM,
                len(_PARAMS),
                index,
            ),
            self.component,
        )

    def param_ext_request_list(self, msg: mavlink.MAVLink_message) -> str:
        for index, name in enumerate(_PARAMS):
            self._send_value(name, index)
        return ""

    def param_ext_request_read(self, msg: mavlink.MAVLink_message) -> str:
        name = _text(msg.param_id)
        if name in _PARAMS:
            self._send_value(name, _PARAMS.index(name))
        elif not name and 0 <= msg.param_index < len(_PARAMS):
            self._send_value(_PARAMS[msg.param_index], msg.param_index)
        else:
            return f"no world-control parameter {name!r}"
        return ""

    def param_ext_set(self, msg: mavlink.MAVLink_message) -> str:
        name = _text(msg.param_id)
        value = _text(msg.param_value)
        result = mavlink.PARAM_ACK_ACCEPTED
        why = ""
        if name not in _PARAMS:
            result, why = (
                mavlink.PARAM_ACK_VALUE_UNSUPPORTED,
                f"no world-control parameter {name!r}",
            )
        elif (
            not value
            or any(c in value for c in "/\\")
            or (name != PARAM_FAULTS and "." in value)  # a file name, not a path
            or not value.isprintable()
        ):
            result, why = mavlink.PARAM_ACK_VALUE_UNSUPPORTED, f"{name} {value!r} refused"
        else:
            try:
                if name == PARAM_MISSION:
                    self._choose(load_mission(value))
                elif name == PARAM_FAULTS:
                    self.failures.schedule = parse_schedule(value)
                else:
                    self._choose(self._with_profile(value))
            except (ValueError, OSError) as exc:
                result, why = mavlink.PARAM_ACK_FAILED, f"{name} {value!r}: {exc}"
        if why and name in _PARAMS:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, why[:200], self.component)
        answer = self._value_of(name) if result == mavlink.PARAM_ACK_ACCEPTED else value
        self.send(
            mavlink.MAVLink_param_ext_ack_message(
                name.encode()[:16],
                answer.encode()[:128],
                mavlink.MAV_PARAM_EXT_TYPE_CUSTOM,
                result,
            ),
            self.component,
        )
        return why

    def _with_profile(self, profile: str) -> Mission:
        """The upcoming mission with another survivor profile; an unknown one is refused."""
        profiles = load_profiles(missions_dir() / "humans.toml")
        if profile not in profiles:
            known = ", ".join(sorted(profiles))
            raise ConfigError(f"not a profile of humans.toml (known: {known})")
        return self._upcoming().with_human_profile(profile)

    # -- reports ---------------------------------------------------------------------------
    def _named_value(self, name: str, value: int, time_s: float) -> None:
        value = max(-(2**31), min(2**31 - 1, int(value)))
        time_ms = max(0, min(2**32 - 1, int(round(time_s * 1000.0))))
        msg = mavlink.MAVLink_named_value_int_message(time_ms, name.encode()[:10], value)
        self.send(msg, self.component)

    def report(self, events: tuple[Event, ...], control_step: int) -> None:
        """NAMED_VALUE_INT and STATUSTEXT for each event of the last control period."""
        if not self.enabled:
            for ev in events:
                logger.info("event at step %d: %s %s", control_step, ev.kind.value, ev.detail)
            return
        for ev in events:
            name = EVENT_NAMES.get(ev.kind, ev.kind.value[:10])
            self._named_value(name, control_step, ev.time_s)
            severity = _SEVERITY.get(ev.kind, mavlink.MAV_SEVERITY_INFO)
            text = f"{ev.kind.value}: {ev.detail}" if ev.detail else ev.kind.value
            self.statustext(severity, text, self.component)
        max_steps = self.sim.mission.episode.max_control_steps
        if control_step >= max_steps and not self._step_limit_reported:
            self._step_limit_reported = True
            self._named_value("step_limit", control_step, self.sim.time_s)
            self.statustext(
                mavlink.MAV_SEVERITY_NOTICE, f"step_limit: {max_steps} steps", self.component
            )

    def report_fault(self, kind: str) -> None:
        """A scheduled failure starts: NAMED_VALUE_INT "fault" (value = control step)."""
        sim = self.sim
        if not self.enabled:
            logger.info("fault at step %d: %s", sim.control_step, kind)
            return
        self._named_value("fault", sim.control_step, sim.time_s)
        self.statustext(mavlink.MAV_SEVERITY_WARNING, f"fault: {kind}", self.component)

    def report_failsafe(self, action: str, cause: str) -> None:
        """The vehicle took a failsafe action: NAMED_VALUE_INT "fs_ACTION"."""
        sim = self.sim
        if not self.enabled:
            logger.info("failsafe at step %d: %s (%s)", sim.control_step, action, cause)
            return
        self._named_value(f"fs_{action}"[:10], sim.control_step, sim.time_s)
        self.statustext(
            mavlink.MAV_SEVERITY_WARNING, f"failsafe: {action} ({cause})"[:200], self.component
        )

    def report_reset(self) -> None:
        """NAMED_VALUE_INT "reset" (value = seed) and a STATUSTEXT naming mission and seed."""
        sim = self.sim
        if not self.enabled:
            return
        self._named_value("reset", sim.seed, sim.time_s)
        self.statustext(
            mavlink.MAV_SEVERITY_INFO,
            f"reset: mission {sim.mission.name} seed {sim.seed}",
            self.component,
        )

    def send_status(self) -> None:
        """The episode as NAMED_VALUE_INT: seed, step, max_steps, paused."""
        sim = self.sim
        t = sim.time_s
        self._named_value("seed", sim.seed, t)
        self._named_value("step", sim.control_step, t)
        self._named_value("max_steps", sim.mission.episode.max_control_steps, t)
        self._named_value("paused", int(self.episodes.paused), t)
        self.statustext(
            mavlink.MAV_SEVERITY_INFO,
            f"episode: mission {sim.mission.name} seed {sim.seed} step {sim.control_step}",
            self.component,
        )


def _text(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", "replace")
    return raw.strip("\x00")
