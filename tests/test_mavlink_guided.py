"""Orbit, ROI, flight termination, takeoff while disarmed, attitude and acceleration targets.

An in-process lockstep vehicle (PX4 flavour unless noted) driven by the
pymavlink ground station of gcs_harness.py; every test is deterministic.
"""

from __future__ import annotations

import math
import struct

import pytest
from gcs_harness import ARMED, HOLD, NAN, TAKEOFF, memory_vehicle
from pymavlink.dialects.v20 import common as mavlink

from uav_sar_sim.mavlink.flavour import px4_custom_mode
from uav_sar_sim.mavlink.setpoints import SetpointLimits, decode_local_ned

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
ORBIT = px4_custom_mode(3, 1)
TERMINATION = px4_custom_mode(1)  # PX4 reports termination as MANUAL
MASK_ATTITUDE_THRUST = 0x07  # body rates ignored: attitude + thrust
MASK_RATES_THRUST = 0x80  # attitude ignored: body rates + thrust


@pytest.fixture
def airborne():
    vehicle, gcs = memory_vehicle(seed=4, airborne=True)
    yield vehicle, gcs
    vehicle.close()


def _ned(gcs):
    m = gcs.get("LOCAL_POSITION_NED")
    return m.x, m.y, m.z


def _yaw(gcs) -> float:
    return gcs.get("ATTITUDE").yaw


def _angle(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def test_orbit_settles_on_its_radius_and_reports_it(airborne):
    vehicle, gcs = airborne
    gcs.step(1)
    n0, e0, d0 = _ned(gcs)
    lat, lon = vehicle.geo.to_global_e7(n0 + 20.0, e0)
    ack = gcs.command_int(
        mavlink.MAV_CMD_DO_ORBIT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        -15.0,  # counter-clockwise
        4.0,
        0.0,  # face the centre
        NAN,
        x=lat,
        y=lon,
        z=NAN,
    )
    assert ack.result == ACCEPTED
    gcs.step(1)
    assert gcs.mode() == ORBIT
    cn, ce = n0 + 20.0, e0
    radii, yaw_errors, angles = [], [], []
    for _ in range(90):  # 90 s: a lap at 4 m/s on 15 m is 24 s, so over three laps
        gcs.step(10)
        n, e, d = _ned(gcs)
        radii.append(math.hypot(n - cn, e - ce))
        yaw_errors.append(_angle(_yaw(gcs), math.atan2(ce - e, cn - n)))
        angles.append(math.atan2(e - ce, n - cn))
        assert abs(d - d0) < 1.0
    settled = radii[15:]  # after 15 s: the approach and the first half lap
    # measured: within 0.03 m once settled (lockstep, deterministic); 0.25 m is the margin
    assert max(abs(r - 15.0) for r in settled) < 0.25, settled
    assert max(yaw_errors[15:]) < math.radians(10)
    turned = sum(
        (b - a + math.pi) % (2 * math.pi) - math.pi
        for a, b in zip(angles, angles[1:], strict=False)
    )
    assert turned < -1.2 * math.pi  # counter-clockwise from above: the bearing decreases
    status = gcs.get("ORBIT_EXECUTION_STATUS")
    assert status is not None and status.radius == pytest.approx(-15.0)
    assert (status.x, status.y) == (lat, lon)
    assert status.frame == mavlink.MAV_FRAME_GLOBAL


def test_orbit_refused_on_the_ground_and_by_mode_change():
    vehicle, gcs = memory_vehicle(seed=4)
    try:
        ack = gcs.command(mavlink.MAV_CMD_DO_ORBIT, 10.0, 2.0, 0.0, NAN, NAN, NAN, NAN)
        assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert gcs.set_mode(3, 1).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    finally:
        vehicle.close()


@pytest.mark.parametrize("behaviour", [1, 3])
def test_orbit_yaw_behaviours(airborne, behaviour):
    vehicle, gcs = airborne
    gcs.step(1)
    yaw0 = _yaw(gcs)
    ack = gcs.command(mavlink.MAV_CMD_DO_ORBIT, 8.0, 2.0, behaviour, NAN, NAN, NAN, NAN)
    assert ack.result == ACCEPTED  # centre NaN: around where it is now
    gcs.step(150)
    for _ in range(5):
        gcs.step(10)
        if behaviour == 1:  # hold the initial heading
            assert _angle(_yaw(gcs), yaw0) < math.radians(5)
        else:  # front along the tangent: the heading is the course over ground
            lp = gcs.get("LOCAL_POSITION_NED")
            assert _angle(_yaw(gcs), math.atan2(lp.vy, lp.vx)) < math.radians(10)


def test_roi_turns_a_holding_vehicle_to_face_it(airborne):
    vehicle, gcs = airborne
    gcs.step(1)
    n0, e0, _ = _ned(gcs)
    lat, lon = vehicle.geo.to_global_e7(n0, e0 + 30.0)  # due east
    ack = gcs.command(
        mavlink.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, lat * 1e-7, lon * 1e-7, vehicle.geo.alt_m
    )
    assert ack.result == ACCEPTED
    gcs.step(40)
    assert gcs.mode() == HOLD
    assert _angle(_yaw(gcs), math.pi / 2) < math.radians(5)
    assert gcs.command(mavlink.MAV_CMD_DO_SET_ROI_NONE).result == ACCEPTED
    assert vehicle.autopilot.nav.roi is None
    assert gcs.command(mavlink.MAV_CMD_DO_SET_ROI, 4).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_flight_termination_stops_the_motors_and_disarms_on_the_ground(airborne):
    vehicle, gcs = airborne
    assert gcs.command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 0).result == DENIED
    assert gcs.command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1).result == ACCEPTED
    gcs.step(1)
    assert gcs.mode() == TERMINATION
    assert gcs.heartbeat_msg.system_status == mavlink.MAV_STATE_FLIGHT_TERMINATION
    gcs.step(6)
    assert gcs.get("VFR_HUD").throttle == 0
    assert gcs.get("LOCAL_POSITION_NED").vz > 4.0  # falling
    gcs.step_until(lambda g: not g.armed(), 60, chunk=5)
    assert vehicle.sim.state.on_ground
    ack = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("termination" in t for _, _, t in gcs.texts)
    gcs.reset(seed=4)  # a new episode is a reboot: termination is over
    assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED


def test_px4_takeoff_while_disarmed_climbs_when_armed():
    vehicle, gcs = memory_vehicle(seed=4)
    try:
        ack = gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN)
        assert ack.result == ACCEPTED
        gcs.step(1)
        assert gcs.mode() == TAKEOFF and not gcs.armed()
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        gcs.step_until(lambda g: g.mode() == HOLD, 200)
        assert gcs.heartbeat_msg.base_mode & ARMED
        assert -_ned(gcs)[2] == pytest.approx(2.5, abs=0.5)  # MIS_TAKEOFF_ALT's default
    finally:
        vehicle.close()


def test_ardupilot_refuses_takeoff_while_disarmed_and_has_no_orbit():
    vehicle, gcs = memory_vehicle(seed=4, autopilot="ardupilot")
    try:
        ack = gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
        assert ack.result == mavlink.MAV_RESULT_FAILED
        ack = gcs.command(mavlink.MAV_CMD_DO_ORBIT, 10.0, 2.0, 0.0, NAN, NAN, NAN, NAN)
        assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    finally:
        vehicle.close()


def _attitude_target(gcs, mask: int, q, rates=(0.0, 0.0, 0.0), thrust: float = 0.5):
    return mavlink.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, *rates, thrust)


def _offboard(gcs, first) -> None:
    gcs.step_setpoint(first)
    assert gcs.set_mode(6).result == ACCEPTED


def test_attitude_target_tilts_and_accelerates(airborne):
    vehicle, gcs = airborne
    hover = vehicle.sim.mission.uav.airframe.mass_kg * 9.81
    share = hover / (4 * vehicle.sim.mission.uav.airframe.max_rotor_thrust_n) / math.cos(0.1)
    thrust = math.sqrt(share)  # THR_MDL_FAC 0: the rotors give the command squared
    pitch = -0.1  # nose down: accelerate north (yaw 0)
    q = (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0)
    msg = _attitude_target(gcs, MASK_ATTITUDE_THRUST, q, thrust=thrust)
    _offboard(gcs, msg)
    for _ in range(20):
        gcs.step_setpoint(msg)
    att = gcs.get("ATTITUDE")
    assert att.pitch == pytest.approx(pitch, abs=0.02)
    assert abs(att.roll) < 0.02
    assert gcs.get("LOCAL_POSITION_NED").vx > 1.0
    rates = _attitude_target(gcs, MASK_RATES_THRUST, (1, 0, 0, 0), (0.0, 0.0, 0.5), thrust)
    for _ in range(10):
        gcs.step_setpoint(rates)
    assert gcs.get("ATTITUDE").yawspeed == pytest.approx(0.5, abs=0.1)


def test_acceleration_setpoint(airborne):
    vehicle, gcs = airborne
    gcs.step(1)
    z = _ned(gcs)[2]
    mask = 0x09BB  # z, north acceleration and yaw; everything else ignored
    msg = mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, z, 0, 0, 0, 1.0, 0, 0, 0, 0
    )
    _offboard(gcs, msg)
    for _ in range(30):
        gcs.step_setpoint(msg)
    lp = gcs.get("LOCAL_POSITION_NED")
    assert lp.vx == pytest.approx(3.0, abs=0.6)  # 1 m/s^2 for 3 s
    assert abs(lp.z - z) < 0.5


def test_requested_messages(airborne):
    vehicle, gcs = airborne
    for msg_id, name in (
        (31, "ATTITUDE_QUATERNION"),
        (2, "SYSTEM_TIME"),
        (242, "HOME_POSITION"),
    ):
        assert gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id).result == ACCEPTED
        got = gcs.wait_type(name)
        if name == "ATTITUDE_QUATERNION":
            att = gcs.get("ATTITUDE")
            w, x, y, z = got.q1, got.q2, got.q3, got.q4
            assert w * w + x * x + y * y + z * z == pytest.approx(1.0)
            yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
            assert _angle(yaw, att.yaw) < 1e-3
        elif name == "SYSTEM_TIME":
            assert got.time_unix_usec > 1.6e15
    assert gcs.command(mavlink.MAV_CMD_GET_HOME_POSITION).result == ACCEPTED
    home = gcs.wait_type("HOME_POSITION")
    assert home.altitude == round(vehicle.autopilot.home_amsl_m() * 1000)
    gcs.poll()
    gcs.send(
        mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 0, 1, 0, 0, 0, 0, 0, 0
        )
    )
    raw = gcs.t.read(1.0)  # pymavlink's common dialect has no PROTOCOL_VERSION: read bytes
    at = next(
        i for i in range(len(raw) - 10) if raw[i] == 0xFD and raw[i + 7 : i + 10] == b"\x2c\x01\x00"
    )
    payload = raw[at + 10 : at + 10 + raw[at + 1]].ljust(22, b"\0")  # MAVLink 2 trims zeros
    version, lo, hi = struct.unpack_from("<HHH", payload)
    assert (version, lo, hi) == (200, 100, 200)
    ack = gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 31, 200_000)
    assert ack.result == ACCEPTED
    before = gcs.count.get("ATTITUDE_QUATERNION", 0)
    for _ in range(10):  # 1 s, one frame a control period
        gcs.step(1)
    assert gcs.count["ATTITUDE_QUATERNION"] - before in (5, 6)  # phase of the first


def _sticks(x: int = 0, y: int = 0, z: int = 500, r: int = 0):
    return mavlink.MAVLink_manual_control_message(1, x, y, z, r, 0)


def test_manual_control_flies_posctl_as_velocity_and_holds_when_centred():
    vehicle, gcs = memory_vehicle(seed=4)
    try:
        assert gcs.set_mode(3).result == ACCEPTED  # POSCTL
        arm = gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert arm.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # no sticks yet
        gcs.send(_sticks(z=500))
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        for _ in range(40):  # throttle full up for 4 s: climb at MPC_Z_VEL_MAX_UP
            gcs.send(_sticks(z=1000))
            gcs.step(1)
        assert gcs.get("LOCAL_POSITION_NED").vz == pytest.approx(-3.0, abs=0.3)
        yaw = gcs.get("ATTITUDE").yaw
        for _ in range(40):  # full forward stick: 10 m/s along the heading
            gcs.send(_sticks(x=1000))
            gcs.step(1)
        lp = gcs.get("LOCAL_POSITION_NED")
        forward = lp.vx * math.cos(yaw) + lp.vy * math.sin(yaw)
        assert forward == pytest.approx(10.0, abs=1.0) and abs(lp.vz) < 0.5
        for _ in range(60):  # centred: brake and hold
            gcs.send(_sticks())
            gcs.step(1)
        lp = gcs.get("LOCAL_POSITION_NED")
        assert math.hypot(lp.vx, lp.vy) < 0.3
        gcs.step(10)  # sticks lost for 1 s (COM_RC_LOSS_T 0.5 s): hold
        assert gcs.mode() == HOLD
        assert any("manual control lost" in t for _, _, t in gcs.texts)
    finally:
        vehicle.close()


@pytest.mark.parametrize(
    ("mask", "given"),
    [
        (0x0DF8, {"x", "y", "z"}),  # position only: heading kept (yaw rate 0)
        (0x09F8, {"x", "y", "z", "yaw"}),  # position + yaw (MAVSDK set_position_ned)
        (0x09C0, {"x", "y", "z", "vx", "vy", "vz", "yaw"}),  # position + velocity + yaw
        (0x0C07, {"vx", "vy", "vz", "ax", "ay", "az"}),  # velocity + acceleration
        (0x0C3F, {"ax", "ay", "az"}),  # acceleration only (MAVSDK set_acceleration_ned)
        (0x05C7, {"vx", "vy", "vz", "yaw_rate"}),  # velocity + yaw rate
    ],
)
def test_type_masks_select_the_fields(mask, given):
    limits = SetpointLimits(22.0, 3.0, 1.5, 3.0, 1e4, 500.0)
    msg = mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, mask, 1.0, 2.0, -3.0, 0.5, 0.6, 0.7, 0.1, 0.2, 0.3, 0.4, 0.5
    )
    sp, _ = decode_local_ned(msg, (0.0, 0.0, 0.0), 0.0, limits)
    finite = {name for name in given if math.isfinite(getattr(sp, name))}
    assert finite == given
    for name in {"x", "y", "z", "ax", "ay", "az", "yaw"} - given:
        assert math.isnan(getattr(sp, name)), name
    if "yaw" not in given and "yaw_rate" not in given:
        assert sp.yaw_rate == 0.0  # neither: keep the heading


def test_simulator_texts_come_from_world_control_only():
    vehicle, gcs = memory_vehicle(seed=4)
    try:
        gcs.reset(seed=4)
        gcs.step(vehicle.sim.mission.episode.max_control_steps)
        world = [t for comp, _, t in gcs.texts if comp == 25]
        autopilot = [t for comp, _, t in gcs.texts if comp == 1]
        assert "reset: mission train seed 4" in world
        assert any(t.startswith("step_limit") for t in world)
        assert not [t for t in autopilot if t.startswith(("reset", "step_limit"))]
    finally:
        vehicle.close()
