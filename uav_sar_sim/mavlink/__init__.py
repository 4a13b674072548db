"""The simulator as a MAVLink vehicle (PX4-like or ArduCopter-like); see docs/PROTOCOL.md.

Public API: ``memory_link_pair`` / ``MemoryEndpoint`` and ``UdpLink`` (the
transports), ``start_in_process`` (a simulator and its vehicle in this
process), ``Vehicle`` (the MAVLink node over any link) and ``load_vehicle_config``.
"""

from .config import VehicleConfig, load_vehicle_config
from .inprocess import InProcessVehicle, start_in_process
from .link import MemoryEndpoint, UdpLink, memory_link_pair
from .vehicle import Vehicle

__all__ = [
    "InProcessVehicle",
    "MemoryEndpoint",
    "UdpLink",
    "Vehicle",
    "VehicleConfig",
    "load_vehicle_config",
    "memory_link_pair",
    "start_in_process",
]
