"""A command resent because its COMMAND_ACK was lost acts once: the vehicle answers the copy
with the first answer (docs/protocol/flight.md, Commands). Real vehicle and client, in memory."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_client import MavlinkClient
from agents.sim.sim_world import SimWorldControl
from uav_sar_sim.mavlink import start_in_process
from uav_sar_sim.mavlink.command_reply import Command, Reply
from uav_sar_sim.mavlink.resends import CommandResends

WORLD = mavlink.MAV_COMP_ID_USER1
RESET = mavlink.MAV_CMD_USER_1
STEP = mavlink.MAV_CMD_USER_3


class DropFirstAck:
    """The client's end of a link that loses the first COMMAND_ACK of ``command`` on its way."""

    def __init__(self, end, command: int) -> None:
        self.end = end
        self.command = command
        self.dropped = 0
        self.sent: list = []
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self._tx = mavlink.MAVLink(None)
        self._tx.robust_parsing = True

    def write(self, data: bytes) -> None:
        self.sent.extend(self._tx.parse_buffer(data) or [])
        self.end.write(data)

    def read(self) -> bytes:
        data = self.end.read()
        if not data or self.dropped:
            return data
        kept = bytearray()
        for msg in self._rx.parse_buffer(data) or []:
            if not self.dropped and msg.get_type() == "COMMAND_ACK":
                if msg.command == self.command:
                    self.dropped += 1
                    continue
            kept += msg.get_msgbuf()
        return bytes(kept)

    def wait(self, timeout: float) -> bool:
        return self.end.wait(timeout)

    def close(self) -> None:
        self.end.close()


@pytest.fixture
def lossy():
    vehicle, end = start_in_process("e2", seed=3, lockstep=True, airborne=True)
    link = DropFirstAck(end, RESET)
    client = MavlinkClient(link, lockstep=True, command_timeout_s=0.2)
    client.connect(timeout_s=5.0)
    world = SimWorldControl(client)
    yield vehicle, link, client, world
    client.close()
    vehicle.close()


def _resets_seen(world: SimWorldControl) -> list[int]:
    return [ev.step for ev in world.events if ev.name == "reset"]


def test_a_reset_whose_ack_is_lost_resets_the_world_once(lossy) -> None:
    vehicle, link, client, world = lossy
    world.step(5)
    tel = world.reset(seed=None, airborne=True, offboard=True)  # the simulator draws the seed
    assert link.dropped == 1  # the first ACK never reached the client ...
    resets = [m for m in link.sent if m.get_type() == "COMMAND_LONG" and m.command == RESET]
    assert [m.confirmation for m in resets] == [0, 1]  # ... so it resent, counting the resend
    seeds = _resets_seen(world)
    assert len(seeds) == 1, f"the world was reset {len(seeds)} times (seeds {seeds})"
    status = world.status()
    assert status["seed"] == seeds[0]  # a second reset would have drawn another seed
    assert status["step"] == 0 and tel.time_boot_ms == 0
    world.step(2)
    assert world.status()["step"] == 2  # the resend shifted no frame: steps count from the reset
    assert vehicle.resends.resends == 1


def test_commands_sent_anew_run_again(lossy) -> None:
    """confirmation 0 is a new command, even with the same parameters: two STEPs step twice."""
    vehicle, link, client, world = lossy
    world.step(1)
    world.step(1)
    assert world.status()["step"] == 2
    assert vehicle.resends.resends == 0


def _cmd(command: int = STEP, confirmation: int = 0, is_int: bool = False, p1: float = 1.0):
    return Command(command, p1, math.nan, 0, 0, 0, 0, 0, 0, is_int, 255, 190, WORLD, confirmation)


def test_a_resend_matches_only_the_same_command_from_the_same_sender() -> None:
    now = [0.0]
    resends = CommandResends(window_s=3.0, clock=lambda: now[0])
    first = _cmd()
    assert resends.first_answer(first, WORLD) is None
    resends.answered(first, WORLD, Reply(mavlink.MAV_RESULT_ACCEPTED, after=lambda: None))
    again = resends.first_answer(_cmd(confirmation=1), WORLD)
    assert again is not None and again.result == mavlink.MAV_RESULT_ACCEPTED
    assert again.after is None  # answered, nothing runs again
    now[0] = 100.0  # a busy vehicle reads the resend late: still a resend
    assert resends.first_answer(_cmd(confirmation=2), WORLD) is not None
    assert resends.first_answer(_cmd(confirmation=0), WORLD) is None
    assert resends.first_answer(_cmd(confirmation=1, p1=2.0), WORLD) is None
    other = Command(STEP, 1.0, math.nan, 0, 0, 0, 0, 0, 0, False, 255, 191, WORLD, 1)
    assert resends.first_answer(other, WORLD) is None  # another sender's
    assert resends.first_answer(_cmd(confirmation=1), 1) is None  # to another component


def test_an_equal_command_int_is_a_resend_only_soon_and_with_nothing_between() -> None:
    now = [0.0]
    resends = CommandResends(window_s=3.0, clock=lambda: now[0])
    cmd = _cmd(is_int=True)
    resends.answered(cmd, WORLD, Reply(mavlink.MAV_RESULT_DENIED, "no"))
    now[0] = 2.0
    again = resends.first_answer(_cmd(is_int=True), WORLD)
    assert again is not None and (again.result, again.text) == (mavlink.MAV_RESULT_DENIED, "no")
    now[0] = 3.5
    assert resends.first_answer(_cmd(is_int=True), WORLD) is None  # past the window
    resends.answered(cmd, WORLD, Reply(mavlink.MAV_RESULT_ACCEPTED))
    resends.answered(_cmd(RESET, is_int=True), WORLD, Reply(mavlink.MAV_RESULT_ACCEPTED))
    assert resends.first_answer(_cmd(is_int=True), WORLD) is None  # another came between
