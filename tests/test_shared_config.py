"""One config reader and one mission-name resolution for the simulator and the agent side."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import agents.env.mission_info
import agents.learn.algorithm_config
import sar_common.config as sar_config
import uav_sar_sim.tomlconfig
from agents.env.ahp import AHPError
from uav_sar_sim.mission import load_mission
from uav_sar_sim.survivor import ProfileError, load_profiles

ROOT = Path(__file__).resolve().parents[1]


def test_both_sides_share_the_error_the_folder_and_the_names() -> None:
    assert agents.learn.algorithm_config.ConfigError is uav_sar_sim.tomlconfig.ConfigError
    assert issubclass(AHPError, sar_config.ConfigError)
    assert issubclass(ProfileError, sar_config.ConfigError)
    assert agents.learn.algorithm_config.missions_dir is uav_sar_sim.tomlconfig.missions_dir
    for name in ("train", "e1", "e2", "e3"):
        assert agents.env.mission_info.mission_path(name) == load_mission(name).path


def test_profiles_come_from_the_missions_folder(tmp_path: Path, monkeypatch) -> None:
    text = (ROOT / "missions" / "humans.toml").read_text()
    (tmp_path / "humans.toml").write_text(text.replace("[profiles.D2]", "[profiles.Z7]"))
    shutil.copy(ROOT / "missions" / "e2.toml", tmp_path / "e2.toml")
    monkeypatch.setenv(sar_config.MISSIONS_ENV_VAR, str(tmp_path))
    assert "Z7" in load_profiles() and "D2" not in load_profiles()
    assert agents.env.mission_info.mission_path("e2") == tmp_path / "e2.toml"


def test_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[x\n")
    with pytest.raises(sar_config.ConfigError, match=r"bad\.toml: not valid TOML"):
        sar_config.read_toml(bad)
    with pytest.raises(ProfileError, match=r"absent\.toml: file not found"):
        load_profiles(tmp_path / "absent.toml")
