"""Mission files: the shipped ones load, bad ones fail with the file and field named."""

from __future__ import annotations

from pathlib import Path

import pytest

from uav_sar_sim.mission import load_mission
from uav_sar_sim.sim import Simulator
from uav_sar_sim.tomlconfig import ConfigError

SHIPPED = Path(__file__).resolve().parents[1] / "missions"


@pytest.mark.parametrize(
    ("name", "cylinders", "human", "placement"),
    [
        ("train", 12, True, "random"),
        ("e1", 15, False, "random"),
        ("e2", 15, True, "random"),
        ("e3", 15, True, "near_obstacle"),
        ("open", 0, False, "random"),
    ],
)
def test_shipped_missions(name: str, cylinders: int, human: bool, placement: str) -> None:
    m = load_mission(name)
    assert m.name == name
    assert m.world.cylinders == cylinders
    assert m.world.size_m == (200.0, 200.0)
    assert m.world.height_m == 50.0
    assert m.human.enabled is human
    assert m.placement.survivor == placement
    assert m.uav.max_speed_mps == 22.0 and m.uav.altitude_m == 10.0
    assert m.episode.max_steps == 300
    assert m.sim.physics_hz >= 240 and m.sim.control_hz == 10


def _write(tmp_path: Path, old: str, new: str, base: str = "e2") -> Path:
    text = (SHIPPED / f"{base}.toml").read_text()
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("cylinders = 15", "cylinders = -3", "[world] cylinders"),
        ("cylinders = 15", 'cylinders = "many"', "[world] cylinders"),
        ("cylinders = 15\n", "", "[world] cylinders: missing"),
        ("radius_m = [2.0, 6.0]", "radius_m = [6.0, 2.0]", "[world] radius_m"),
        ("max_speed_mps = 22.0", "max_speed_mps = 0", "[uav] max_speed_mps"),
        ("max_steps = 300", "max_steps = 300\nmax_stpes = 3", "unknown key(s): max_stpes"),
        ('survivor = "random"', 'survivor = "nearby"', "[placement] survivor"),
        ("physics_hz = 240", "physics_hz = 245", "[sim] physics_hz must be a multiple"),
        ('airframe = "iris"', 'airframe = "nope"', "[uav] airframe 'nope'"),
        ("enabled = true", "enabled = 1", "[human] enabled"),
        ("[lidar]", "[lidr]", "unknown table(s): lidr"),
        ("altitude_m = 10.0", "altitude_m = 60.0", "below the cylinders"),
        ("range_m = 30.0", "range_m = nan", "[lidar] range_m: must be finite"),
    ],
)
def test_bad_field_is_named(tmp_path: Path, old: str, new: str, field: str) -> None:
    path = _write(tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        load_mission(path)
    assert str(path) in str(err.value)
    assert field in str(err.value)


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_mission(tmp_path / "absent.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[world\ncylinders = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_mission(bad)


def test_unknown_human_profile_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path, 'profile = "survey"', 'profile = "Z9"')
    with pytest.raises(ConfigError, match="profile 'Z9' is not in"):
        Simulator(path)


def test_impossible_layout_is_a_clear_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "cylinders = 15", "cylinders = 150")
    path.write_text(path.read_text().replace("radius_m = [2.0, 6.0]", "radius_m = [8.0, 9.0]"))
    with pytest.raises(RuntimeError, match="cannot place 150 cylinders"):
        Simulator(path)
