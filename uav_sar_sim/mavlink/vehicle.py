"""The simulator as a MAVLink vehicle: episodes, the two clock modes, replies.

``Vehicle`` sits between a byte link and a ``Simulator``. ``receive(chunk)``
parses and handles what a client sent; in lockstep a setpoint (or a
world-control STEP) advances the simulator and the answer is one telemetry
frame. In real time a runner calls ``realtime_tick()`` once per control period.
Any exception raised while handling one message is logged and the next
message is handled: nothing a client sends stops the vehicle.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sar_common.mavlink_wire import PacketScanner

from ..events import EventKind
from ..frames import LocalFrame, enu_to_ned
from .camera_component import CameraComponent, VideoSink
from .codec import Outbox
from .command_reply import Reply
from .commander import Commander
from .commands import CommandHandler
from .dispatch import AUTOPILOT_COMPONENT, MessageDispatch
from .failures import Failures
from .flavour import Behaviour, flavour
from .geo import GeoOrigin
from .geofence import Geofence
from .link import Link
from .mission_flight import MissionFlight
from .mission_items import FENCE, MISSION
from .mission_protocol import MissionProtocol
from .params import ParameterServer, ParameterTable
from .ratelog import RateLimitedLog
from .resends import CommandResends
from .setpoints import SetpointLimits
from .telemetry_streams import TelemetryStreams
from .vehicle_config import EVERY_STEP, VehicleConfig, load_vehicle_config
from .world_control import WorldControl

if TYPE_CHECKING:
    from ..mission import Mission
    from ..recorder import EpisodeRecorder
    from ..sim import Simulator

logger = logging.getLogger("uav_sar_sim.mavlink")

__all__ = ["AUTOPILOT_COMPONENT", "Vehicle"]

_UID_BASE = 0x5541_5653_4152_0000  # "UAVSAR" followed by the system id


class Vehicle:
    """A PX4-like (or ArduCopter-like) MAVLink vehicle around one simulator.

    ``sim`` is a ``uav_sar_sim.sim.Simulator`` (or anything with its public
    API); ``link`` a ``Link`` (``UdpLink`` or ``MemoryEndpoint``). The vehicle
    owns both and closes them in ``close()``. It starts a new episode from
    ``seed`` (the simulator's own seed when None), on the ground and disarmed
    unless ``airborne``. A ``recorder`` (``uav_sar_sim.recorder.EpisodeRecorder``)
    is told of every reset and control period; its owner closes it.
    ``world_control=False`` leaves out the simulator-only world-control component
    (as a real autopilot has none); ``absent_streams`` names optional streams
    (``OBSTACLE_DISTANCE``, ``FOLLOW_TARGET``) the vehicle does not have.
    ``links`` are more links (a ground station beside the offboard link, as
    PX4 SITL serves 14540 and 14550): each has its own streams and message
    intervals, input from any is handled, and replies go to the link the
    request came on. ``link`` is link 0. ``video`` is where the camera's frames go
    (``camera_component``); without one the vehicle has no camera component.
    """

    def __init__(
        self,
        sim: Simulator,
        link: Link,
        *,
        autopilot: str = "px4",
        lockstep: bool = True,
        config: VehicleConfig | None = None,
        system_id: int | None = None,
        seed: int | None = None,
        airborne: bool = False,
        recorder: EpisodeRecorder | None = None,
        world_control: bool = True,
        absent_streams: frozenset[str] = frozenset(),
        links: Sequence[Link] = (),
        video: VideoSink | None = None,
    ) -> None:
        cfg = config if config is not None else load_vehicle_config()
        if system_id is not None:
            cfg = cfg.with_system_id(system_id)
        self.cfg = cfg
        self.sim = sim
        self.link = link
        self.recorder = recorder
        self.flavour = flavour(autopilot)
        self.lockstep = lockstep
        self.system_id = cfg.system_id
        self.paused = False
        self.on_close: list[Callable[[], None]] = []
        """Called first by ``close()`` (a real-time thread's stop)."""
        self.tick = 0
        self.load_permille = 0.0
        self._text_id = 0
        self._status: tuple = ()
        self.log = RateLimitedLog(logger, cfg.log_interval_s)
        self.links: list[Link] = [link, *links]
        self.outboxes = [Outbox(lk, cfg.system_id, cfg.max_datagram_bytes) for lk in self.links]
        self.outbox = self.outboxes[0]
        self.input_channel = 0
        self._only: int | None = None
        self.decoder = PacketScanner()
        self._decoder_errors = 0
        mission = sim.mission
        self.world_geo = GeoOrigin(mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m)
        self.geo = self.world_geo
        self.table = ParameterTable(
            self.flavour,
            cfg.params.get(self.flavour.name, {}),
            self._mission_values(mission),
            {
                "max_speed_m_s": mission.uav.max_speed_mps,
                "max_yaw_rate_rad_s": math.radians(cfg.limits.max_yaw_rate_deg_s),
                "system_id": float(cfg.system_id),
                "arming_checks": 1.0,
            },
        )
        self.autopilot = Commander(
            sim, self.flavour, self.table.settings, cfg.limits, self._notify, mission.home.alt_m
        )
        if self.flavour.rc is None:
            absent_streams = absent_streams | {"RC_CHANNELS"}
        self.telemetry = TelemetryStreams(self, cfg.streams, mission.sim.control_hz, absent_streams)
        for _ in links:
            self.telemetry.add_schedule()
        if lockstep:
            for sched in self.telemetry.schedules:
                marker = sched.by_id[TelemetryStreams.FRAME_MARKER]
                marker.default_hz = EVERY_STEP
                marker.set_rate(EVERY_STEP, mission.sim.control_hz)
        self.params = ParameterServer(self.table, self.send, self._notify)
        self.missions = MissionProtocol(
            self.send, self._missions_changed, lambda seq: self.mission_flight.set_current(seq)
        )
        self.mission_flight = MissionFlight(
            self.autopilot,
            self.missions,
            self.table.settings,
            lambda: self.geo,
            lambda: self.sim.state,
            self.send,
        )
        self.autopilot.nav.mission = self.mission_flight
        self.fence = Geofence(self.autopilot, lambda: self.missions.items(FENCE), lambda: self.geo)
        world_component = cfg.world_control_component
        self.failures = Failures(
            self.autopilot,
            sim,
            lambda: self.geo.frame,
            cfg.faults,
            lambda kind: self.world.report_fault(kind),
            world_component,
        )
        self.world = WorldControl(
            self, sim, self.failures, self.send, self.statustext, world_component, world_control
        )
        self.commands = CommandHandler(
            self.autopilot,
            self.mission_flight,
            self.failures,
            self.telemetry,
            lambda: self.geo,
            self.send_autopilot_version,
            lockstep,
        )
        self.resends = CommandResends(cfg.command_resend_window_s)
        self.autopilot.failsafe_hook = self.world.report_failsafe
        self.camera = (
            CameraComponent(sim, self.send, video, cfg.max_datagram_bytes)
            if video is not None
            else None
        )
        self._sp_limits = self._setpoint_limits()
        self._version = self._build_autopilot_version()
        self.dispatch = MessageDispatch(self)
        self._status_streams = (
            mavlink.MAVLINK_MSG_ID_HEARTBEAT,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        )
        self._set_origin: tuple[int, int] | None = None
        self.reset_episode(seed=sim.seed if seed is None else seed, airborne=airborne)
        self.after_reset()
        self.flush()

    @property
    def frame(self) -> LocalFrame:
        """The local NED frame everything on the wire is in (origin at the boot point)."""
        return self.geo.frame

    # -- configuration ------------------------------------------------------------------
    @staticmethod
    def _mission_values(mission: Mission) -> dict[str, float]:
        return {"altitude": mission.uav.altitude_m, "max_speed": mission.uav.max_speed_mps}

    @property
    def max_rotor_speed(self) -> float:
        return self.sim.mission.uav.airframe.max_rotor_speed

    def _setpoint_limits(self) -> SetpointLimits:
        s = self.table.settings
        lim = self.cfg.limits
        return SetpointLimits(
            max_speed_m_s=s["max_speed_m_s"],
            max_climb_m_s=s["max_climb_m_s"],
            max_descent_m_s=s["max_descent_m_s"],
            max_yaw_rate_rad_s=s["max_yaw_rate_rad_s"],
            max_position_m=lim.max_position_m,
            max_altitude_m=lim.max_altitude_m,
        )

    def _build_autopilot_version(self) -> mavlink.MAVLink_autopilot_version_message:
        f = self.flavour
        return mavlink.MAVLink_autopilot_version_message(
            f.capabilities,
            f.flight_sw_version,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            _UID_BASE | self.system_id,
            [0] * 18,
        )

    # -- episodes -----------------------------------------------------------------------
    def reset_episode(
        self,
        seed: int | None = None,
        mission: Mission | None = None,
        airborne: bool = False,
        offboard: bool = False,
    ) -> None:
        """New episode: the simulator resets, the autopilot starts over, all streams fall due."""
        self.sim.reset(seed=seed, mission=mission, airborne=airborne)
        self.failures.start_episode(self.sim.seed)
        if mission is not None:
            m = self.sim.mission
            self.world_geo = GeoOrigin(m.home.lat_deg, m.home.lon_deg, m.home.alt_m)
            self.autopilot.origin_alt_m = m.home.alt_m
            self.table.set_mission_defaults(
                self._mission_values(m), {"max_speed_m_s": m.uav.max_speed_mps}
            )
            self.telemetry.set_control_rate(m.sim.control_hz)
            self._sp_limits = self._setpoint_limits()
        if self._set_origin is not None:
            self.geo = self.world_geo.at_e7(*self._set_origin)
        else:
            north, east, _ = enu_to_ned(*self.sim.state.position)
            self.geo = self.world_geo.at_boot_point(north, east)
        self.autopilot.nav.frame = self.geo.frame
        self.autopilot.nav.origin_alt_m = self.geo.alt_m
        self.autopilot.on_reset(offboard=offboard)
        self.telemetry.restart(self.tick)
        if self.camera is not None:
            self.camera.restart()
        self._status_changed()
        if self.recorder is not None:
            self.recorder.start(self.sim)

    def set_global_origin(self, lat_e7: int, lon_e7: int) -> str:
        """SET_GPS_GLOBAL_ORIGIN: the local origin moves to that point on the ground.

        It stays there for the following episodes too (a reset restarts the
        clock, not the estimator's origin). Home keeps its place in the world;
        GPS_GLOBAL_ORIGIN and HOME_POSITION go out at once. Returns "" or why
        the origin was refused.
        """
        if not (
            -900_000_000 <= lat_e7 <= 900_000_000 and -1_800_000_000 <= lon_e7 <= 1_800_000_000
        ):
            return "latitude or longitude out of range"
        geo = self.world_geo.at_e7(lat_e7, lon_e7)
        n0, e0, _ = geo.frame.origin_ned
        if not self.autopilot.nav.in_range(n0, e0, 0.0):
            return "origin farther than max_position_m from the mission"
        ap = self.autopilot
        home = self.frame.to_world_ned(*ap.home_ned)
        self._set_origin = (lat_e7, lon_e7)
        self.geo = geo
        ap.nav.frame = geo.frame
        ap.home_ned = (home[0] - n0, home[1] - e0, home[2])
        self.telemetry.send_gps_global_origin()
        self.telemetry.send_home_position()
        return ""

    def after_reset(self) -> None:
        """What follows a reset on the wire: the reset report and a full telemetry frame."""
        self.world.report_reset()
        self.telemetry.emit(self.tick)

    # -- the clock ----------------------------------------------------------------------
    def advance(self, steps: int = 1) -> None:
        """Run ``steps`` control periods, then send the telemetry that is due (one frame)."""
        ap = self.autopilot
        sim = self.sim
        world = self.world
        failures = self.failures
        recorder = self.recorder
        camera = self.camera
        for _ in range(steps):
            ap.before_step()
            st = sim.step()
            self.tick += 1
            world.report(st.events, st.control_step)
            if st.events and not self.lockstep:
                self._crash_check(st)
            ap.after_step(st)
            failures.after_step(st)
            self._mission_step(st)
            if recorder is not None:
                recorder.step(st)
            if camera is not None:
                camera.step()
        if self._status_changed():
            self.telemetry.due_now(self._status_streams, self.tick)
        self.telemetry.emit(self.tick)

    def _crash_check(self, st) -> None:
        """Real time: a collision ends the flight as a crash (lockstep episodes end there)."""
        for ev in st.events:
            if ev.kind is EventKind.COLLISION:
                self.autopilot.crash(ev.detail)

    def _status_changed(self) -> bool:
        ap = self.autopilot
        key = (ap.armed, ap.mode.custom_mode, ap.landed_state, ap.system_status)
        if key == self._status:
            return False
        self._status = key
        return True

    def _mission_step(self, st) -> None:
        """After the autopilot's own checks: mission progress, then the geofence."""
        ap = self.autopilot
        if ap.armed and ap.mode.behaviour is Behaviour.MISSION:
            self.mission_flight.progress(st)
        self.fence.check(st)

    def _missions_changed(self, mission_type: int) -> None:
        if mission_type == MISSION:
            self.mission_flight.on_change()
        elif mission_type == FENCE:
            self.fence.on_change()

    def poll_missions(self) -> None:
        """The mission protocol's timers (an upload's retries and timeout)."""
        why = self.missions.poll()
        if why:
            self.log.info("mission-timeout", "%s", why)

    def realtime_tick(self) -> None:
        """One real-time control period: step (unless paused), send what is due, flush."""
        self.poll_missions()
        if self.paused:
            self.tick += 1
            self.telemetry.emit(self.tick)
        else:
            self.advance(1)
        self.flush()

    def beacon(self) -> None:
        """A HEARTBEAT now (lockstep discovery on an idle link), flushed."""
        self.poll_missions()
        self.telemetry.send_heartbeat()
        self.flush()

    # -- input ----------------------------------------------------------------------------
    def receive(self, data: bytes, channel: int = 0) -> None:
        """Handle one chunk of bytes from link ``channel`` (one datagram or one write)."""
        self.dispatch.receive(data, channel)

    # -- output ---------------------------------------------------------------------------
    def send(self, msg: mavlink.MAVLink_message, component: int = AUTOPILOT_COMPONENT) -> None:
        """Queue one message from one of the vehicle's components, on every link (or the one
        ``only_channel`` chose)."""
        only = self._only
        for box in self.outboxes if only is None else (self.outboxes[only],):
            try:
                box.send(msg, component)
            except Exception as exc:
                box.pack_errors += 1
                name = msg.get_type()
                self.log.warning(f"pack:{name}", "cannot pack %s: %r", name, exc)

    def only_channel(self, index: int | None) -> int | None:
        """Send on link ``index`` only from now (None: on every link); returns the previous."""
        before, self._only = self._only, index
        return before

    def flush(self) -> None:
        """Write what is queued on every link."""
        for box in self.outboxes:
            box.flush()

    def statustext(self, severity: int, text: str, component: int = AUTOPILOT_COMPONENT) -> None:
        """STATUSTEXT, split into 50-byte chunks sharing an id when longer."""
        raw = text.encode("ascii", "replace")
        if len(raw) <= 50:
            self.send(mavlink.MAVLink_statustext_message(severity, raw, 0, 0), component)
            return
        self._text_id = self._text_id % 0xFFFF + 1
        if len(raw) % 50 == 0:
            raw += b"\x00"  # a last, empty chunk tells the receiver the text is complete
        for seq, start in enumerate(range(0, len(raw), 50)):
            chunk = raw[start : start + 50]
            self.send(
                mavlink.MAVLink_statustext_message(severity, chunk, self._text_id, seq), component
            )

    def _notify(self, severity: int, text: str) -> None:
        logger.log(
            logging.WARNING if severity <= mavlink.MAV_SEVERITY_WARNING else logging.INFO,
            "%s",
            text,
        )
        self.statustext(severity, text)

    def send_autopilot_version(self) -> None:
        self.send(self._version)

    def _ack(self, cmd_id: int, reply: Reply, src_sys: int, src_comp: int, component: int) -> None:
        self.send(
            mavlink.MAVLink_command_ack_message(cmd_id, reply.result, 0, 0, src_sys, src_comp),
            component,
        )

    # -- lifecycle ------------------------------------------------------------------------
    def close(self) -> None:
        """Stop what runs the vehicle (``on_close``), then close the links and the simulator."""
        for stop in self.on_close:
            stop()
        try:
            for link in self.links:
                link.close()
            if self.camera is not None:
                self.camera.sink.close()
        finally:
            self.sim.close()
