"""Command retransmissions: a command resent because its COMMAND_ACK was late or lost acts once.

A client that hears no COMMAND_ACK sends the command again (MAVSDK after 0.5 s,
three times). When the first copy did arrive, and only its answer was slow (the
simulator writing the last episode's video) or lost, a vehicle that runs the
copy too acts twice: a second world reset, a second STEP. ``CommandResends``
recognises a copy and gives back the answer of the first, so the vehicle sends
that COMMAND_ACK again and does nothing else:

- COMMAND_LONG counts its transmissions in ``confirmation`` (0 the first, 1..255
  the resends, as the MAVLink command protocol asks of a sender). A command with
  ``confirmation`` > 0 whose command id and seven parameters equal the one the
  same sender (system and component) last sent with that id to that component is
  a copy, however late it is read: a vehicle busy with the first copy reads the
  resends only when it is done.
- COMMAND_INT has no such field. It is taken for a copy when it equals (id,
  frame, parameters) the command the same sender sent last to that component and
  arrives within ``window_s`` of wall time after that one was answered. An
  identical COMMAND_INT sent again on purpose within the window is answered, not
  run: a client that means to repeat a command at once sends COMMAND_LONG, whose
  ``confirmation`` 0 marks a new command.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from .command_reply import Command, Reply

MAX_REMEMBERED = 64
"""Commands remembered at most (the oldest is forgotten first)."""


@dataclass(frozen=True, slots=True)
class _Answered:
    content: tuple
    reply: Reply
    serial: int
    answered_at: float


def _content(cmd: Command) -> tuple:
    return (cmd.frame, cmd.is_int, cmd.p1, cmd.p2, cmd.p3, cmd.p4, cmd.p5, cmd.p6, cmd.p7)


def _same(a: tuple, b: tuple) -> bool:
    """Equal field by field, NaN equal to NaN (a resend carries the same bits)."""
    return all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))


class CommandResends:
    """The answers of the last commands per sender, to give again to their resends."""

    def __init__(self, window_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.window_s = window_s
        self.clock = clock
        self._answered: OrderedDict[tuple[int, int, int, int], _Answered] = OrderedDict()
        self._latest: dict[tuple[int, int, int], int] = {}
        self._serial = 0
        self.resends = 0
        """Copies recognised so far."""

    @staticmethod
    def _sender(cmd: Command, component: int) -> tuple[int, int, int]:
        return (cmd.src_system, cmd.src_component, component)

    def first_answer(self, cmd: Command, component: int) -> Reply | None:
        """The reply already given when ``cmd`` (to ``component``) is a resend, else None.

        The reply returned has no ``after``: a resend is answered, nothing runs again."""
        sender = self._sender(cmd, component)
        seen = self._answered.get((*sender, cmd.command))
        if seen is None or not _same(seen.content, _content(cmd)):
            return None
        if cmd.is_int:
            latest = self._latest.get(sender) == seen.serial
            if not latest or self.clock() - seen.answered_at > self.window_s:
                return None
        elif cmd.confirmation == 0:
            return None
        self.resends += 1
        return seen.reply

    def answered(self, cmd: Command, component: int, reply: Reply) -> None:
        """Remember the reply given to ``cmd`` (after the command has run)."""
        sender = self._sender(cmd, component)
        self._serial += 1
        self._latest.pop(sender, None)
        self._latest[sender] = self._serial
        key = (*sender, cmd.command)
        self._answered.pop(key, None)
        first = Reply(reply.result, reply.text)
        self._answered[key] = _Answered(_content(cmd), first, self._serial, self.clock())
        while len(self._answered) > MAX_REMEMBERED:
            self._answered.popitem(last=False)
        while len(self._latest) > MAX_REMEMBERED:
            del self._latest[next(iter(self._latest))]
