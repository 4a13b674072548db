"""The simulator as a MAVLink vehicle (PX4-like or ArduCopter-like); see docs/PROTOCOL.md.

Public API: ``memory_link_pair`` / ``MemoryEndpoint`` and ``UdpLink`` (the
transports), ``start_in_process`` (a simulator and its vehicle in this
process), ``open_link`` (the same, handing back only the client's link end: the
``uav-sar-sim`` entry point of the ``mavlink_links`` group), ``Vehicle`` (the
MAVLink node over any link) and ``load_vehicle_config``.
"""

from .inprocess import InProcessLink, RealtimeThread, open_link, start_in_process
from .link import MemoryEndpoint, UdpLink, memory_link_pair
from .vehicle import Vehicle
from .vehicle_config import VehicleConfig, load_vehicle_config

__all__ = [
    "InProcessLink",
    "RealtimeThread",
    "MemoryEndpoint",
    "UdpLink",
    "Vehicle",
    "VehicleConfig",
    "load_vehicle_config",
    "memory_link_pair",
    "open_link",
    "start_in_process",
]
