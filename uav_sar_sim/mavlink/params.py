"""The parameter protocol over the autopilot's parameters (``missions/params.toml``).

Each flavour has the parameters common setup scripts and ground stations read
and set, with the autopilot's own types and defaults. Those with an effect
drive a setting of the flight logic (``ParamSpec.keys``); the others are
stored and echoed. Encodings: PX4 sends INT32 values byte-wise in
PARAM_VALUE's float field and refuses a PARAM_SET of the other type; ArduPilot
sends every value as a float (C cast) and casts what it is sent. Neither
enforces a parameter's range onboard: a value outside it is stored as sent,
and the setting behind it takes the value clamped into the range.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from ..tomlconfig import ConfigError, Table, missions_dir, read_toml
from .flavour import Flavour, ParamSpec

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
TYPES = {
    "INT8": mavlink.MAV_PARAM_TYPE_INT8,
    "INT16": mavlink.MAV_PARAM_TYPE_INT16,
    "INT32": mavlink.MAV_PARAM_TYPE_INT32,
    "REAL32": REAL32,
}
_INT_RANGE = {
    mavlink.MAV_PARAM_TYPE_INT8: (-(2**7), 2**7 - 1),
    mavlink.MAV_PARAM_TYPE_INT16: (-(2**15), 2**15 - 1),
    mavlink.MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}
_KEYS = ("type", "default", "min", "max", "drives", "scale", "read_only", "mission")
MISSION_QUANTITIES = ("altitude", "max_speed")


def default_catalogue_path() -> Path:
    """``params.toml`` in the missions folder."""
    return missions_dir() / "params.toml"


def _spec(path: Path, flavour: str, name: str, raw: object) -> ParamSpec:
    t = Table(path, raw, f"{flavour}.{name}")  # type: ignore[arg-type]
    type_name = t.string("type", choices=tuple(TYPES))
    if flavour == "px4" and type_name not in ("INT32", "REAL32"):
        raise ConfigError(f"{path}: [{flavour}.{name}] type: PX4 has only INT32 and REAL32")
    lo, hi = t.number("min"), t.number("max")
    default = t.number("default", lo=lo, hi=hi)
    drives = t.raw("drives") if "drives" in raw else []  # type: ignore[operator]
    if not isinstance(drives, list) or not all(isinstance(k, str) for k in drives):
        raise ConfigError(f"{path}: [{flavour}.{name}] drives: expected a list of setting names")
    mission = t.string("mission", "") or None
    if mission is not None and mission not in MISSION_QUANTITIES:
        raise ConfigError(f"{path}: [{flavour}.{name}] mission: one of {MISSION_QUANTITIES}")
    spec = ParamSpec(
        name=name,
        type=TYPES[type_name],
        default=default,
        lo=lo,
        hi=hi,
        keys=tuple(drives),
        scale=t.number("scale", 1.0, lo=0.0, lo_open=True),
        read_only=t.boolean("read_only", False),
        mission_default=mission,
    )
    t.done()
    if len(name) > 16:
        raise ConfigError(f"{path}: [{flavour}.{name}]: a parameter name has at most 16 characters")
    return spec


@lru_cache(maxsize=4)
def load_catalogue(path: str | os.PathLike[str] | None = None) -> dict[str, tuple[ParamSpec, ...]]:
    """Every flavour's parameters, in file order (``missions/params.toml`` by default)."""
    path = Path(path) if path is not None else default_catalogue_path()
    data = read_toml(path)
    out: dict[str, tuple[ParamSpec, ...]] = {}
    for flavour, table in data.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: [{flavour}] must be a table")
        out[flavour] = tuple(_spec(path, flavour, name, raw) for name, raw in table.items())
    return out


def _name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", "replace")
    return raw.strip("\x00")


def _float_bits_to_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def _int_to_float_bits(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


class ParameterTable:
    """Parameter values (in the flavour's units) and the SI settings they drive.

    ``configured`` overrides defaults (``vehicle.toml``); ``mission_values`` are
    the mission quantities some defaults follow; ``fixed`` the settings no
    parameter of this flavour drives (and read-only values such as the system id).
    """

    def __init__(
        self,
        flavour: Flavour,
        configured: dict[str, float],
        mission_values: dict[str, float],
        fixed: dict[str, float],
        catalogue: dict[str, tuple[ParamSpec, ...]] | None = None,
    ) -> None:
        specs = (catalogue if catalogue is not None else load_catalogue())[flavour.name]
        self.flavour = flavour
        self.specs: tuple[ParamSpec, ...] = specs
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
            elif spec.read_only and spec.keys and spec.keys[0] in fixed:
                value = fixed[spec.keys[0]] / spec.scale
            else:
                value = spec.default
            self._apply(spec, float(value))
        self._index = {spec.name: i for i, spec in enumerate(self.specs)}

    def _apply(self, spec: ParamSpec, value: float) -> None:
        self.values[spec.name] = value
        effective = min(max(value, spec.lo), spec.hi) * spec.scale
        for key in spec.keys:
            self.settings[key] = effective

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

    def encode(self, spec: ParamSpec) -> float:
        """PARAM_VALUE.param_value of a parameter in the flavour's encoding."""
        value = self.values[spec.name]
        if spec.type != REAL32 and self.flavour.params_bytewise:
            return _int_to_float_bits(int(value))
        return value

    def decode(self, spec: ParamSpec, wire: float, wire_type: int) -> float | None:
        """The value a PARAM_SET carries, or None when its type does not fit (PX4)."""
        if self.flavour.params_bytewise:
            if wire_type != spec.type:
                return None
            if spec.type != REAL32:
                return float(_float_bits_to_int(wire))
            return wire
        if spec.type != REAL32 and math.isfinite(wire):
            lo, hi = _INT_RANGE[spec.type]
            return float(min(max(round(wire), lo), hi))
        return wire

    def set(self, name: str, wire: float, wire_type: int = REAL32) -> tuple[int, str]:
        """Change a parameter: (MAV_PARAM_ERROR, why) — NO_ERROR and "" when it changed.

        A type that does not fit is refused with NO_ERROR as its code (this
        dialect has no error code for it; PX4 answers with a STATUSTEXT only).
        """
        i = self._index.get(name, -1)
        if i < 0:
            return mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST, f"unknown param: {name}"
        spec = self.specs[i]
        if spec.read_only:
            return mavlink.MAV_PARAM_ERROR_READ_ONLY, f"read-only param: {name}"
        value = self.decode(spec, wire, wire_type)
        if value is None:
            return mavlink.MAV_PARAM_ERROR_NO_ERROR, f"param types mismatch param: {name}"
        if not math.isfinite(value):
            return mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE, f"param value not finite: {name}"
        self._apply(spec, value)
        return mavlink.MAV_PARAM_ERROR_NO_ERROR, ""


class ParameterServer:
    """Answers PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET for one component.

    ``notify(severity, text)`` says why a PARAM_SET was refused, as PX4 does
    ("[pm] unknown param: NAME").
    """

    def __init__(
        self,
        table: ParameterTable,
        send: Callable[[object], None],
        notify: Callable[[int, str], None] | None = None,
    ) -> None:
        self.table = table
        self._send = send
        self._notify = notify

    def _send_value(self, index: int) -> None:
        spec = self.table.specs[index]
        count = len(self.table.specs)
        self._send(
            mavlink.MAVLink_param_value_message(
                spec.name.encode(), self.table.encode(spec), spec.type, count, index
            )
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
        """PARAM_SET: change and echo the value; "" or why it was refused.

        Refused: PARAM_ERROR (when the dialect has a code for the reason), a
        STATUSTEXT in the PX4 flavour, and the unchanged PARAM_VALUE if the
        parameter exists (so a client waiting for the value learns it did not change).
        """
        name = _name(msg.param_id)
        error, why = self.table.set(name, float(msg.param_value), msg.param_type)
        index = self.table.index(name)
        if not why:
            self._send_value(index)
            return ""
        if error != mavlink.MAV_PARAM_ERROR_NO_ERROR:
            self._send_error(msg, name, index, error)
        if self._notify is not None and self.table.flavour.params_bytewise:
            self._notify(mavlink.MAV_SEVERITY_INFO, f"[pm] {why}")
        if index >= 0:
            self._send_value(index)
        return f"PARAM_SET {name!r} refused: {why}"
