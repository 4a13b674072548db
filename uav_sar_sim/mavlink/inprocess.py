"""A simulator and its MAVLink vehicle inside the caller's process, over an in-memory link.

The bytes are the same encoded MAVLink packets as over UDP, so a client sees
the same numbers either way. In lockstep the vehicle handles each write
synchronously: when ``client.write(setpoint)`` returns, the simulator has
stepped and the telemetry frame waits in ``client.read()``. In real time a
background thread runs the vehicle at wall-clock rate.
"""

from __future__ import annotations

import threading

from ..mission import Mission
from ..sim import Simulator
from .config import VehicleConfig
from .link import MemoryEndpoint, memory_link_pair
from .runner import run_realtime
from .vehicle import Vehicle


class InProcessVehicle(Vehicle):
    """A ``Vehicle`` on an in-memory link; ``close()`` also stops its real-time thread."""

    _stop: threading.Event | None = None
    _thread: threading.Thread | None = None

    def start_realtime(self) -> None:
        """Run the real-time loop on a daemon thread."""
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=run_realtime,
            args=(self, self.link, self._stop),
            name="uav-sar-sim-vehicle",
            daemon=True,
        )
        self._thread.start()

    def close(self) -> None:
        if self._stop is not None:
            self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        super().close()


def start_in_process(
    mission: Mission | str = "train",
    seed: int = 0,
    lockstep: bool = True,
    autopilot: str = "px4",
    *,
    airborne: bool = False,
    system_id: int | None = None,
    config: VehicleConfig | None = None,
    gui: bool = False,
) -> tuple[InProcessVehicle, MemoryEndpoint]:
    """Build a simulator and its vehicle; return (vehicle, the client's endpoint).

    The client writes MAVLink bytes to the endpoint and reads the vehicle's
    with its non-blocking ``read()``. The first telemetry frame (with a
    HEARTBEAT) is already waiting there. Call ``vehicle.close()`` when done.
    """
    vehicle_end, client_end = memory_link_pair()
    sim = Simulator(mission, seed=seed, gui=gui)
    try:
        vehicle = InProcessVehicle(
            sim,
            vehicle_end,
            autopilot=autopilot,
            lockstep=lockstep,
            config=config,
            system_id=system_id,
            seed=seed,
            airborne=airborne,
        )
    except BaseException:
        sim.close()
        raise
    if lockstep:
        vehicle_end.set_receiver(vehicle.receive)
    else:
        vehicle.start_realtime()
    return vehicle, client_end
