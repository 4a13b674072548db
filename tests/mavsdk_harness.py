"""MAVSDK (the native ``mavsdk`` 4.x binding) against the vehicle as it would be PX4 SITL.

``mavsdk_vehicle`` runs the vehicle in real time in its own process, sending to a
UDP port on which MAVSDK listens (``udpin://0.0.0.0:PORT``), as PX4 SITL does to
14540. Import this after ``pytest.importorskip("mavsdk", minversion="4.0")``.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from collections.abc import Callable, Iterator
from typing import Any

from conftest import stop_process
from gcs_harness import ROOT, free_udp_port
from mavsdk import ComponentType, Configuration, Mavsdk, System

from agents.sim.sim_process import simulator_command, start_simulator


@contextlib.contextmanager
def mavsdk_vehicle(*args: str) -> Iterator[System]:
    """A real-time vehicle process and a MAVSDK instance listening for it; yields the system."""
    port = free_udp_port()
    log = tempfile.TemporaryFile(mode="w+")
    command = simulator_command(port, "--realtime", *args, log_level="INFO")
    proc = start_simulator(command, log, cwd=ROOT)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://0.0.0.0:{port}")
        system = sdk.first_autopilot(30.0)
        assert system is not None, "MAVSDK found no autopilot"
        yield system
    except BaseException:
        log.seek(0)
        print(log.read()[-4000:])
        raise
    finally:
        sdk.destroy()
        stop_process(proc)
        log.close()


def wait_for(condition: Callable[[], Any], timeout: float, what: str) -> Any:
    """The first true value of ``condition()``, polled every 0.1 s for ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"{what}: not within {timeout} s")
