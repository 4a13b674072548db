"""ArduCopter flavour with ArduPilot SITL's simulated RC: arm in STABILIZE, GUIDED takeoff, land.

The MAVSDK flow is MAVSDK's takeoff_and_land example (connect, wait for a
global position and home, arm, take off, land) on the native ``mavsdk`` 4.x
binding, against ``--autopilot ardupilot``.
"""

from __future__ import annotations

import pytest
from gcs_harness import memory_vehicle
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


@pytest.fixture
def copter():
    vehicle, gcs = memory_vehicle(seed=5, autopilot="ardupilot")
    yield vehicle, gcs
    vehicle.close()


def test_rc_channels_report_throttle_low_and_centred_sticks(copter) -> None:
    vehicle, gcs = copter
    gcs.step(1)
    rc = gcs.get("RC_CHANNELS")
    assert rc is not None and rc.chancount == 8
    assert (rc.chan1_raw, rc.chan2_raw, rc.chan3_raw, rc.chan4_raw) == (1500, 1500, 1000, 1500)
    status = gcs.get("SYS_STATUS")
    rx = mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    assert status.onboard_control_sensors_present & rx
    assert status.onboard_control_sensors_health & rx


def test_px4_flavour_has_no_rc() -> None:
    vehicle, gcs = memory_vehicle(seed=5)
    try:
        gcs.step(30)
        assert gcs.get("RC_CHANNELS") is None
    finally:
        vehicle.close()


def test_arms_in_stabilize_takes_off_in_guided_and_lands(copter) -> None:
    vehicle, gcs = copter
    gcs.step(1)
    assert gcs.mode() == apm.COPTER_MODE_STABILIZE
    assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    gcs.step(20)
    assert gcs.armed() and vehicle.sim.state.on_ground  # throttle low: it stays down
    takeoff = mavlink.MAV_CMD_NAV_TAKEOFF
    assert gcs.command(takeoff, 0, 0, 0, 0, 0, 0, 5.0).result == mavlink.MAV_RESULT_FAILED
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ack = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, custom, apm.COPTER_MODE_GUIDED)
    assert ack.result == ACCEPTED
    assert gcs.command(takeoff, 0, 0, 0, 0, 0, 0, 5.0).result == ACCEPTED
    gcs.step_until(lambda g: g.get("GLOBAL_POSITION_INT").relative_alt > 4500, 200)
    assert gcs.command(mavlink.MAV_CMD_NAV_LAND).result == ACCEPTED
    gcs.step_until(lambda g: not g.armed(), 400)
    assert gcs.mode() != apm.COPTER_MODE_LAND or not gcs.armed()


def test_stick_mode_is_refused_in_flight(copter) -> None:
    vehicle, gcs = copter
    gcs.reset(seed=5, airborne=True)
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ack = gcs.command(mavlink.MAV_CMD_DO_SET_MODE, custom, apm.COPTER_MODE_STABILIZE)
    assert ack.result == mavlink.MAV_RESULT_FAILED
