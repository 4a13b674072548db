"""The parameter protocol: a small table of the flavour's real parameters behind the flight logic.

Every parameter is a MAV_PARAM_TYPE_REAL32, so byte-wise (PX4) and C-cast
(ArduPilot) encodings coincide. PARAM_SET changes the setting behind it at
once. Unknown names, read-only parameters and bad values get a PARAM_ERROR
and, for PARAM_SET, the unchanged PARAM_VALUE (so a client waiting for the
value learns it did not change).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from .flavour import Flavour, ParamSpec

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def _name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", "replace")
    return raw.strip("\x00")


class ParameterTable:
    """Parameter values (in the flavour's units) and the SI settings they drive."""

    def __init__(
        self,
        flavour: Flavour,
        configured: dict[str, float],
        mission_values: dict[str, float],
        fixed: dict[str, float],
    ) -> None:
        self.specs: tuple[ParamSpec, ...] = flavour.params
        self.settings: dict[str, float] = dict(fixed)
        self.values: dict[str, float] = {}
        unknown = set(configured) - {p.name for p in self.specs}
        if unknown:
            raise ValueError(f"unknown {flavour.name} parameter(s): {', '.join(sorted(unknown))}")
        for spec in self.specs:
            if spec.name in configured:
                value = configured[spec.name]
            elif spec.mission_default is not None:
                value = mission_values[spec.mission_default] / spec.scale
            elif spec.keys[0] in fixed:
                value = fixed[spec.keys[0]] / spec.scale
            else:
                raise ValueError(f"parameter {spec.name} has no value")
            self._apply(spec, float(value))
        self._index = {spec.name: i for i, spec in enumerate(self.specs)}

    def _apply(self, spec: ParamSpec, value: float) -> None:
        self.values[spec.name] = value
        for key in spec.keys:
            self.settings[key] = value * spec.scale

    def set_mission_defaults(
        self, mission_values: dict[str, float], fixed: dict[str, float]
    ) -> None:
        """A new mission: parameters that default to mission values take the new ones."""
        driven = {key for spec in self.specs for key in spec.keys}
        for key, value in fixed.items():
            if key not in driven:
                self.settings[key] = value
        for spec in self.specs:
            if spec.mission_default is not None:
                self._apply(spec, mission_values[spec.mission_default] / spec.scale)

    def index(self, name: str) -> int:
        """Index of a parameter, -1 if there is none of that name."""
        return self._index.get(name, -1)

    def set(self, name: str, value: float) -> int:
        """Change a parameter; MAV_PARAM_ERROR_NO_ERROR or the reason it was refused."""
        i = self._index.get(name, -1)
        if i < 0:
            return mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST
        spec = self.specs[i]
        if spec.read_only:
            return mavlink.MAV_PARAM_ERROR_READ_ONLY
        if not math.isfinite(value) or value < 0.0 or value > 1e6:
            return mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
        self._apply(spec, value)
        return mavlink.MAV_PARAM_ERROR_NO_ERROR


class ParameterServer:
    """Answers PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET for one component."""

    def __init__(self, table: ParameterTable, send: Callable[[object], None]) -> None:
        self.table = table
        self._send = send

    def _send_value(self, index: int) -> None:
        spec = self.table.specs[index]
        value = self.table.values[spec.name]
        count = len(self.table.specs)
        self._send(
            mavlink.MAVLink_param_value_message(spec.name.encode(), value, REAL32, count, index)
        )

    def _send_error(self, msg: mavlink.MAVLink_message, name: str, index: int, error: int) -> None:
        hdr = msg._header
        self._send(
            mavlink.MAVLink_param_error_message(
                hdr.srcSystem, hdr.srcComponent, name.encode()[:16], index, error
            )
        )

    def request_list(self, msg: mavlink.MAVLink_message) -> None:
        """PARAM_REQUEST_LIST: every parameter, in index order."""
        for i in range(len(self.table.specs)):
            self._send_value(i)

    def request_read(self, msg: mavlink.MAVLink_message) -> str:
        """PARAM_REQUEST_READ by index (>= 0) or by name (index -1); "" or why it failed."""
        index = msg.param_index
        name = _name(msg.param_id)
        if index < 0:
            index = self.table.index(name)
        if 0 <= index < len(self.table.specs):
            self._send_value(index)
            return ""
        self._send_error(msg, name, msg.param_index, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)
        return f"no parameter {name!r} / index {msg.param_index}"

    def set(self, msg: mavlink.MAVLink_message) -> str:
        """PARAM_SET: change and echo the value; "" or why it was refused."""
        name = _name(msg.param_id)
        error = self.table.set(name, float(msg.param_value))
        index = self.table.index(name)
        if error != mavlink.MAV_PARAM_ERROR_NO_ERROR:
            self._send_error(msg, name, index, error)
            if index >= 0:
                self._send_value(index)
            entry = mavlink.enums["MAV_PARAM_ERROR"].get(error)
            return f"PARAM_SET {name!r} refused: {entry.name if entry else error}"
        self._send_value(index)
        return ""
