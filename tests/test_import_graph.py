"""tools/import_graph.py: the simulator's packages have no import cycle and no class built
from bases in other files; the agent side imports nothing of the simulator."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import ROOT, load_tool

import_graph = load_tool("import_graph")


@pytest.fixture(scope="module")
def report() -> dict:
    return import_graph.analyse(ROOT)


def test_no_cycle_in_the_simulator(report: dict) -> None:
    assert report["cycles_by_package"]["uav_sar_sim"] == []
    assert report["cycles_by_package"]["sar_common"] == []


def test_no_class_of_the_vehicle_side_takes_a_base_from_another_file(report: dict) -> None:
    assert report["cross_file_bases"]["uav_sar_sim"] == []
    assert report["cross_file_bases"]["sar_common"] == []


def test_the_agent_side_imports_nothing_of_the_simulator(report: dict) -> None:
    assert report["agents_imports_uav_sar_sim"] is False
    assert "uav_sar_sim.mavlink.vehicle" in report["modules"]
    edges = {(e["from"], e["to"]) for e in report["subpackage_edges"]}
    assert ("uav_sar_sim.mavlink", "sar_common") in edges


def test_a_cycle_and_a_cross_file_base_are_found(tmp_path: Path) -> None:
    for package in import_graph.PACKAGES:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    sim = tmp_path / "uav_sar_sim"
    (sim / "a.py").write_text("from .b import B\n\nclass A(B):\n    pass\n")
    (sim / "b.py").write_text(
        "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from .a import A\n\n"
        "class B:\n    pass\n\nclass Fails(ValueError):\n    pass\n"
    )
    (sim / "c.py").write_text("from .b import Fails\n\nclass Worse(Fails):\n    pass\n")
    found = import_graph.analyse(tmp_path)
    assert found["cycles_by_package"]["uav_sar_sim"] == [["uav_sar_sim.a", "uav_sar_sim.b"]]
    assert found["cross_file_bases"]["uav_sar_sim"] == [
        {"class": "uav_sar_sim.a.A", "base": "uav_sar_sim.b.B"}
    ]


def test_a_missing_package_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        import_graph.main(["--root", str(tmp_path)])
    assert "uav_sar_sim" in capsys.readouterr().err
