"""A simulator and its MAVLink vehicle inside the caller's process, over an in-memory link.

The bytes are the same encoded MAVLink packets as over UDP, so a client sees
the same numbers either way. In lockstep the vehicle handles each write
synchronously: when ``client.write(setpoint)`` returns, the simulator has
stepped and the telemetry frame waits in ``client.read()``. In real time a
background thread runs the vehicle at wall-clock rate.

``open_link`` is what the package registers under the ``mavlink_links``
entry-point group (name ``uav-sar-sim``): the agent side looks it up by name
and gets only a MAVLink link, never the simulator.
"""

from __future__ import annotations

import threading

from ..mission import Mission, load_mission
from ..sim import Simulator
from .camera_component import MemoryVideoSink
from .link import MemoryEndpoint, memory_link_pair
from .runner import run_realtime
from .vehicle import Vehicle
from .vehicle_config import VehicleConfig


class RealtimeThread:
    """A vehicle's real-time loop on a daemon thread; the vehicle's ``close()`` stops it."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=run_realtime,
            args=(vehicle, vehicle.link, self._stop),
            name="uav-sar-sim-vehicle",
            daemon=True,
        )
        vehicle.on_close.append(self.stop)

    def start(self) -> None:
        """Run the loop."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the loop and wait for it (up to 5 s)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)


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
    client_type: type[MemoryEndpoint] = MemoryEndpoint,
    video: MemoryVideoSink | None = None,
) -> tuple[Vehicle, MemoryEndpoint]:
    """Build a simulator and its vehicle; return (vehicle, the client's endpoint).

    The client writes MAVLink bytes to the endpoint and reads the vehicle's
    with its non-blocking ``read()``. The first telemetry frame (with a
    HEARTBEAT) is already waiting there. Call ``vehicle.close()`` when done.
    ``video`` receives the camera's frames (a mission with a ``[camera]``).
    """
    vehicle_end, client_end = memory_link_pair(client_type)
    sim = Simulator(mission, seed=seed, gui=gui)
    try:
        vehicle = Vehicle(
            sim,
            vehicle_end,
            autopilot=autopilot,
            lockstep=lockstep,
            config=config,
            system_id=system_id,
            seed=seed,
            airborne=airborne,
            video=video,
        )
    except BaseException:
        sim.close()
        raise
    if lockstep:
        vehicle_end.set_receiver(vehicle.receive)
    else:
        RealtimeThread(vehicle).start()
    return vehicle, client_end


class InProcessLink:
    """The client's end of an in-memory link whose ``close()`` also closes the vehicle.

    With a camera on the vehicle, ``read_video()`` hands over the video link's datagrams
    (the stream VIDEO_STREAM_INFORMATION announces as ``mem://uav-sar-sim/1``).
    """

    def __init__(
        self, endpoint: MemoryEndpoint, vehicle: Vehicle, video: MemoryVideoSink | None
    ) -> None:
        self.endpoint = endpoint
        self.vehicle: Vehicle | None = vehicle
        self.video = video
        self.name = endpoint.name

    @property
    def closed(self) -> bool:
        return self.endpoint.closed

    def write(self, data: bytes) -> None:
        """Send bytes to the vehicle (in lockstep, handled when this returns)."""
        self.endpoint.write(data)

    def read(self) -> bytes:
        """Everything the vehicle sent since the last call, or ``b""``; never blocks."""
        return self.endpoint.read()

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` seconds until there is something to read."""
        return self.endpoint.wait(timeout)

    def read_video(self) -> list[bytes]:
        """The camera's datagrams sent since the last call (none without a camera)."""
        return self.video.read() if self.video is not None else []

    def close(self) -> None:
        self.endpoint.close()
        vehicle, self.vehicle = self.vehicle, None
        if vehicle is not None:
            vehicle.close()

    def describe(self) -> str:
        return f"in-memory link to uav-sar-sim ({self.name})"


def open_link(
    mission: str = "train",
    *,
    human_profile: str | None = None,
    seed: int = 0,
    lockstep: bool = True,
    airborne: bool = True,
    autopilot: str = "px4",
) -> InProcessLink:
    """A simulator and its vehicle in this process; return only the client's link end.

    ``mission`` is a name or a mission file, ``human_profile`` a survivor
    profile of missions/humans.toml instead of the mission's. The link has
    ``write(bytes)``, a non-blocking ``read()``, ``wait(timeout)`` and
    ``close()``, which also closes the simulator, and ``read_video()`` when the
    mission has a camera.
    """
    m = load_mission(mission)
    if human_profile is not None:
        m = m.with_human_profile(human_profile)
    video = MemoryVideoSink() if m.camera is not None else None
    vehicle, end = start_in_process(
        m, seed=seed, lockstep=lockstep, autopilot=autopilot, airborne=airborne, video=video
    )
    return InProcessLink(end, vehicle, video)
