"""The vehicle's main loops: real time (wall-clock paced) and lockstep (driven by the client).

Real time: ``realtime_tick()`` once per control period on a monotonic clock;
between ticks the loop waits on the link and handles at most
``max_datagrams_per_wake`` chunks before it looks at the clock again, so a
flood of packets delays the physics by one batch at most and the rest waits in
the socket buffer (or is dropped by the kernel). Lockstep: wait for input and
handle it; the clock moves only when the input asks (and an idle link gets a
HEARTBEAT each second, for discovery). A vehicle with several links waits on
all of them and tells the vehicle which link each chunk came on.
"""

from __future__ import annotations

import logging
import select
import threading
import time

from .link import Link
from .vehicle import Vehicle

logger = logging.getLogger("uav_sar_sim.mavlink")

_MAX_LAG_PERIODS = 5
_POLL_S = 0.1
BEACON_S = 1.0


def _drain(vehicle: Vehicle, links: list[Link], budget: int) -> None:
    for channel, link in enumerate(links):
        for _ in range(budget):
            data = link.read()
            if not data:
                break
            vehicle.receive(data, channel)


def _wait(links: list[Link], timeout: float) -> bool:
    """Block up to ``timeout`` s until one of the links has something to read."""
    if len(links) == 1:
        return links[0].wait(timeout)
    try:
        readable, _, _ = select.select(links, [], [], max(0.0, timeout))
    except (OSError, ValueError, TypeError):
        return False
    return bool(readable)


def _links(vehicle: Vehicle, link: Link) -> list[Link]:
    """``link`` and the vehicle's other links (several only for sockets, which select)."""
    return [link, *vehicle.links[1:]]


def run_realtime(vehicle: Vehicle, link: Link, stop: threading.Event) -> None:
    """Run the vehicle at wall-clock rate until ``stop`` is set."""
    period = vehicle.sim.control_period_s
    budget = vehicle.cfg.max_datagrams_per_wake
    links = _links(vehicle, link)
    next_t = time.monotonic()
    busy = 0.0
    window_start = next_t
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_t:
            t0 = now
            try:
                vehicle.realtime_tick()
            except Exception as exc:
                vehicle.log.warning("tick", "control tick failed: %r", exc)
                logger.debug("tick failure", exc_info=True)
            next_t += period
            after = time.monotonic()
            busy += after - t0
            if after - next_t > _MAX_LAG_PERIODS * period:
                vehicle.log.warning(
                    "overrun", "real time overrun by %.2f s, resyncing", after - next_t
                )
                next_t = after + period
            if after - window_start >= 1.0:
                vehicle.load_permille = 1000.0 * busy / (after - window_start)
                busy = 0.0
                window_start = after
            continue
        if _wait(links, min(next_t - now, _POLL_S)):
            t0 = time.monotonic()
            try:
                _drain(vehicle, links, budget)
            except Exception as exc:
                vehicle.log.warning("drain", "input handling failed: %r", exc)
            busy += time.monotonic() - t0


def run_lockstep(vehicle: Vehicle, link: Link, stop: threading.Event) -> None:
    """Handle input as it comes until ``stop`` is set; only the input moves the clock.

    While nothing arrives for ``BEACON_S`` of wall time, a HEARTBEAT goes out
    every ``BEACON_S`` so that a listening client can find the vehicle (a
    heartbeat carries no time stamp: the simulation is untouched by it).
    """
    budget = vehicle.cfg.max_datagrams_per_wake
    links = _links(vehicle, link)
    last_input = time.monotonic() - BEACON_S
    next_beacon = 0.0
    while not stop.is_set():
        if _wait(links, _POLL_S):
            try:
                _drain(vehicle, links, budget)
            except Exception as exc:
                vehicle.log.warning("drain", "input handling failed: %r", exc)
            last_input = time.monotonic()
            continue
        now = time.monotonic()
        if now - last_input >= BEACON_S and now >= next_beacon:
            next_beacon = now + BEACON_S
            try:
                vehicle.beacon()
            except Exception as exc:
                vehicle.log.warning("beacon", "heartbeat failed: %r", exc)


def run(vehicle: Vehicle, stop: threading.Event) -> None:
    """The loop of the vehicle's clock mode over its own link."""
    if vehicle.lockstep:
        run_lockstep(vehicle, vehicle.link, stop)
    else:
        run_realtime(vehicle, vehicle.link, stop)
