"""The telemetry streams a flying policy needs: asked for, measured before flight, watched in it.

Each stream has the rate the agent asks for (MAV_CMD_SET_MESSAGE_INTERVAL),
the least rate it must measure before arming, and how long it may go silent in
flight before the agent holds the vehicle. Times are read from a clock the
caller gives: the wall clock against a real vehicle, the vehicle's own clock
against a lockstep simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from agents.link.mavlink_client import MavlinkClient


@dataclass(frozen=True)
class StreamNeed:
    """What the agent needs of one message.

    ``request_hz`` 0 asks for nothing (a message the vehicle sends on its own
    or that comes from another component); ``min_hz`` 0 makes it optional
    before flight; ``stale_s`` None never holds for it.
    """

    msg_id: int
    request_hz: float
    min_hz: float
    stale_s: float | None
    why: str
    component: int | None = None

    @property
    def name(self) -> str:
        return mavlink.mavlink_map[self.msg_id].msgname


def message_name(msg_id: int) -> str:
    """The MAVLink name of a message id (``OBSTACLE_DISTANCE``)."""
    cls = mavlink.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else f"message {msg_id}"


class StreamWatch:
    """Counts every needed message as it arrives and remembers when it last came."""

    def __init__(
        self,
        client: MavlinkClient,
        needs: Iterable[StreamNeed],
        clock: Callable[[], float],
    ) -> None:
        self.client = client
        self.needs = {n.msg_id: n for n in needs}
        self.clock = clock
        self.counts = dict.fromkeys(self.needs, 0)
        self.last: dict[int, float] = {}
        for msg_id in self.needs:
            client.add_listener(msg_id, self._listener(msg_id))

    def _listener(self, msg_id: int) -> Callable[[object], None]:
        need = self.needs[msg_id]
        component = need.component if need.component is not None else self.client.target_component

        def seen(msg) -> None:
            if msg._header.srcComponent == component:
                self.counts[msg_id] += 1
                self.last[msg_id] = self.clock()

        return seen

    def request(self) -> dict[str, str]:
        """SET_MESSAGE_INTERVAL for every stream with a ``request_hz``; each result by name."""
        rates = {n.msg_id: n.request_hz for n in self.needs.values() if n.request_hz > 0}
        results = self.client.request_message_intervals(rates)
        return {message_name(k): v for k, v in results.items()}

    def measure(self, window_s: float, tick: Callable[[], None] | None = None) -> dict[int, float]:
        """Rates (Hz on ``clock``) of every needed message over ``window_s``."""
        before = dict(self.counts)
        start = self.clock()
        self.client.wait_until(
            lambda t: self.clock() - start >= window_s,
            max(10.0, 5.0 * window_s),
            f"{window_s:g} s of telemetry",
            tick,
        )
        elapsed = max(self.clock() - start, 1e-9)
        return {k: (self.counts[k] - before[k]) / elapsed for k in self.needs}

    def shortfalls(self, rates: dict[int, float]) -> list[tuple[StreamNeed, float]]:
        """The needs whose measured rate is below their ``min_hz``."""
        return [
            (n, rates.get(n.msg_id, 0.0))
            for n in self.needs.values()
            if n.min_hz > 0 and rates.get(n.msg_id, 0.0) < n.min_hz
        ]

    def stale(self, now: float | None = None) -> list[tuple[StreamNeed, float]]:
        """Needs with a ``stale_s`` whose last message is older than that (age in s)."""
        now = self.clock() if now is None else now
        out = []
        for n in self.needs.values():
            if n.stale_s is None:
                continue
            last = self.last.get(n.msg_id)
            age = float("inf") if last is None else now - last
            if age > n.stale_s:
                out.append((n, age))
        return out
