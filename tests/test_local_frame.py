"""The local frame: origin at the boot point (PX4 SITL's), SET_GPS_GLOBAL_ORIGIN, the agent's view.

The fixed flight policy must fly as it did when the local frame was the mission's:
``tests/data/shipped_e2_episodes.json`` was recorded from that code
(``tests/frame_episodes.py``). Across machines only the episodes' first steps carry
(see ``CROSS_MACHINE_STEPS``); on one machine the in-memory and UDP links fly them
bit for bit alike.
"""

from __future__ import annotations

import json
import math
import shutil

import pytest
from frame_episodes import FIXTURE, fly_episodes
from gcs_harness import MASK_POSITION_YAW, free_udp_port, memory_vehicle
from pymavlink.dialects.v20 import common as mavlink

from agents.env.mission_frame import MissionFrame
from agents.link.vehicle_telemetry import Telemetry
from agents.sim.sim_process import SimProcess
from sar_common.config import MISSIONS_ENV_VAR, missions_dir
from uav_sar_sim.frames import LocalFrame, enu_to_ned
from uav_sar_sim.mavlink.geo import GeoOrigin

#: Steps of a recorded episode whose observations carry across machines. The fixture
#: was recorded on a CPU with AVX-512; numpy and torch pick other kernels elsewhere, and
#: the closed loop grows last-bit differences to metres by step 50-75 (measured on an
#: AMD EPYC without AVX-512: 3.8e-6 at step 25, 3e-4 at 50, 0.13 at 75, and one episode
#: 19 steps shorter). So outcomes, lengths and returns are compared run to run on one
#: machine (``test_udp_flies_the_in_memory_episodes_bit_for_bit``), and the recording only
#: over its first steps.
CROSS_MACHINE_STEPS = 25
#: The largest observation difference allowed there: 25x the measured cross-machine gap,
#: 80x below what a 0.2 % heavier airframe does to step 25 (8e-3 and more, in
#: ``test_the_recording_catches_a_heavier_airframe``).
CROSS_MACHINE_TOLERANCE = 1e-4


def _early_gap(episodes: list[dict]) -> float:
    """The largest observation difference to the recording over its first steps."""
    recorded = json.loads(FIXTURE.read_text())["episodes"]
    assert [e["seed"] for e in episodes] == [e["seed"] for e in recorded]
    gap = 0.0
    for new, old in zip(episodes, recorded, strict=True):
        early = [k for k in old["obs"] if int(k) <= CROSS_MACHINE_STEPS]
        assert early == ["0", str(CROSS_MACHINE_STEPS)]
        for k in early:
            diffs = (abs(a - b) for a, b in zip(new["obs"][k], old["obs"][k], strict=True))
            gap = max(gap, *diffs)
    return gap


def test_the_fixed_policy_flies_as_recorded_in_memory() -> None:
    assert _early_gap(fly_episodes()) <= CROSS_MACHINE_TOLERANCE


def test_the_recording_catches_a_heavier_airframe(tmp_path, monkeypatch) -> None:
    missions = tmp_path / "missions"
    shutil.copytree(missions_dir(), missions)
    iris = missions / "airframes" / "iris.toml"
    text = iris.read_text()
    assert "\nmass_kg = 1.5\n" in text
    iris.write_text(text.replace("\nmass_kg = 1.5\n", "\nmass_kg = 1.503\n"))
    monkeypatch.setenv(MISSIONS_ENV_VAR, str(missions))
    assert _early_gap(fly_episodes()) > 10 * CROSS_MACHINE_TOLERANCE


@pytest.mark.timeout(240)
def test_udp_flies_the_in_memory_episodes_bit_for_bit(tmp_path) -> None:
    in_memory = fly_episodes()
    with SimProcess(free_udp_port(), mission="e2", log_path=tmp_path / "sim.log") as sim:
        over_udp = fly_episodes(sim.client_endpoint)
    assert over_udp == in_memory
    assert _early_gap(over_udp) <= CROSS_MACHINE_TOLERANCE


def test_local_origin_is_the_boot_point_and_home_is_there() -> None:
    vehicle, gcs = memory_vehicle(seed=0)
    try:
        gcs.reset(seed=0)
        st = vehicle.sim.state
        boot = enu_to_ned(*st.position)
        assert math.hypot(boot[0], boot[1]) > 20.0  # the boot point is far from the mission centre
        lp = gcs.get("LOCAL_POSITION_NED")
        assert math.hypot(lp.x, lp.y) < 0.02 and abs(lp.z) < 0.2
        home = gcs.get("HOME_POSITION")
        assert math.hypot(home.x, home.y) < 0.02 and home.z == 0.0
        origin = gcs.get("GPS_GLOBAL_ORIGIN")
        assert (origin.latitude, origin.longitude) == (home.latitude, home.longitude)
        m = vehicle.sim.mission
        world = GeoOrigin(m.home.lat_deg, m.home.lon_deg, m.home.alt_m)
        n0, e0, _ = world.to_local(origin.latitude * 1e-7, origin.longitude * 1e-7, 0.0)
        assert (n0, e0) == pytest.approx(boot[:2], abs=0.02)
        assert origin.altitude == round(m.home.alt_m * 1000)
        ack = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 49)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert gcs.wait_type("GPS_GLOBAL_ORIGIN").latitude == origin.latitude
    finally:
        vehicle.close()


def test_position_setpoints_are_relative_to_the_boot_origin() -> None:
    vehicle, gcs = memory_vehicle(seed=0)
    try:
        gcs.reset(seed=2, airborne=True, offboard=True)
        boot = enu_to_ned(*vehicle.sim.state.position)
        sp = gcs.setpoint_msg(MASK_POSITION_YAW, x=6.0, y=-4.0, z=-12.0)
        for _ in range(150):
            lp = gcs.step_setpoint(sp)
        assert (lp.x, lp.y, lp.z) == pytest.approx((6.0, -4.0, -12.0), abs=0.3)
        world = enu_to_ned(*vehicle.sim.state.position)
        assert (world[0] - boot[0], world[1] - boot[1]) == pytest.approx((6.0, -4.0), abs=0.3)
    finally:
        vehicle.close()


def test_set_gps_global_origin_moves_the_frame_and_keeps_it_over_resets() -> None:
    vehicle, gcs = memory_vehicle(seed=0)
    try:
        m = vehicle.sim.mission
        lat_e7, lon_e7 = round(m.home.lat_deg * 1e7), round(m.home.lon_deg * 1e7)
        gcs.send(mavlink.MAVLink_set_gps_global_origin_message(1, lat_e7, lon_e7, 300_000, 0))
        origin = gcs.wait_type("GPS_GLOBAL_ORIGIN")
        assert (origin.latitude, origin.longitude) == (lat_e7, lon_e7)
        assert vehicle.frame.origin_ned == (0.0, 0.0, 0.0)
        home = gcs.wait_type("HOME_POSITION")
        assert (home.x, home.y) == pytest.approx(
            enu_to_ned(*vehicle.sim.state.position)[:2], abs=1e-6
        )
        gcs.reset(seed=7, airborne=True)
        lp = gcs.get("LOCAL_POSITION_NED")
        x, y, z = enu_to_ned(*vehicle.sim.state.position)
        assert (lp.x, lp.y, lp.z) == (
            pytest.approx(x, abs=1e-5),
            pytest.approx(y, abs=1e-5),
            pytest.approx(z, abs=1e-5),
        )
    finally:
        vehicle.close()


def test_local_frame_round_trips_points() -> None:
    f = LocalFrame((12.5, -3.25, 0.0))
    assert f.ned(1.0, 2.0, 3.0) == (2.0 - 12.5, 1.0 + 3.25, -3.0)
    assert f.enu(*f.ned(1.0, 2.0, 3.0)) == pytest.approx((1.0, 2.0, 3.0))
    assert all(math.isnan(v) for v in f.enu(math.nan, math.nan, math.nan))


def test_the_agent_views_a_boot_frame_in_the_mission_frame() -> None:
    world = GeoOrigin(49.6116, 6.1319, 300.0)
    local = world.at_boot_point(67.8, -46.9)
    tel = Telemetry()
    tel.origin_lat_deg = local.lat_e7 * 1e-7
    tel.origin_lon_deg = local.lon_e7 * 1e-7
    tel.origin_alt_m = local.alt_mm * 1e-3
    tel.position_ned = local.frame.ned(-40.0, 60.0, 10.0)  # world ENU (-40, 60, 10)
    slat, slon, salt = world.to_global(-20.0, 30.0, 0.0)
    tel.survivor_lat_deg, tel.survivor_lon_deg, tel.survivor_alt_m = slat, slon, salt
    view = MissionFrame(49.6116, 6.1319, 300.0).view(tel)
    assert view.position_ned == pytest.approx((60.0, -40.0, -10.0), abs=1e-6)
    assert view.survivor_position_ned == pytest.approx((-20.0, 30.0, 0.0), abs=0.02)
    no_origin = MissionFrame(49.6116, 6.1319, 300.0).view(Telemetry())
    assert math.isnan(no_origin.position_ned[0])


def test_fly_centres_the_area_on_the_mission_when_the_vehicle_is_in_it() -> None:
    from agents.fly.fly_area import area_frame

    world = GeoOrigin(49.6116, 6.1319, 300.0)
    tel = Telemetry()
    local = world.at_boot_point(67.8, -46.9)
    tel.origin_lat_deg, tel.origin_lon_deg = local.lat_e7 * 1e-7, local.lon_e7 * 1e-7
    frame = area_frame(tel, (100.0, 100.0), None, (49.6116, 6.1319))
    assert frame.source == "the mission's [home]"
    assert frame.centre_ne == pytest.approx((-67.8, 46.9), abs=0.02)
    far = area_frame(tel, (100.0, 100.0), None, (47.0, 8.0))  # a vehicle elsewhere
    assert far.source == "GPS_GLOBAL_ORIGIN" and far.centre_ne == (0.0, 0.0)
