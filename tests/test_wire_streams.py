"""tools/wire_streams.py: the scripted session is deterministic and reaches every segment."""

from __future__ import annotations

import pytest
from conftest import load_tool

wire_streams = load_tool("wire_streams")

SEGMENTS = [
    "boot",
    "connect",
    "params",
    "arm_takeoff",
    "setpoint_loss_failsafe",
    "reposition",
    "mission",
    "orbit",
    "rtl",
    "world_reset",
    "takeoff_land",
]


@pytest.mark.slow
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_session_is_deterministic_and_reaches_every_segment(flavour: str) -> None:
    first = wire_streams.run_session(flavour)
    second = wire_streams.run_session(flavour)
    assert list(first) == SEGMENTS
    for name in SEGMENTS:
        a, b = first[name], second[name]
        assert (a["tx_sha256"], a["rx_sha256"]) == (b["tx_sha256"], b["rx_sha256"]), name
        assert a["rx_bytes"] > 0, name
    reached = {name: first[name]["reached"] for name in SEGMENTS}
    orbit = reached["orbit"].pop("orbit_refused" if flavour == "px4" else "orbit")
    assert not orbit  # PX4 flies the orbit; ArduCopter refuses DO_ORBIT
    for name, flags in reached.items():
        assert flags and all(flags.values()), (name, flags)
    rx = first["mission"]["rx_messages"]
    assert rx["MISSION_ITEM_REACHED"] >= 3
    assert first["world_reset"]["rx_messages"]["NAMED_VALUE_INT"] >= 1


def test_unknown_flavour_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        wire_streams.main(["--flavours", "px4,inav"])
    assert "inav" in capsys.readouterr().err
