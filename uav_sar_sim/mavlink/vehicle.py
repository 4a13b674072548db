"""The simulator as a MAVLink vehicle: message dispatch, the two clock modes, replies.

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
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from ..frames import enu_to_ned, yaw_enu_to_ned
from .autopilot import Autopilot
from .codec import FrameDecoder, Outbox
from .commands import Command, CommandHandler, Reply
from .config import EVERY_STEP, VehicleConfig, load_vehicle_config
from .flavour import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, flavour
from .geo import GeoOrigin
from .link import Link
from .mission_protocol import MissionProtocol
from .params import ParameterServer, ParameterTable
from .ratelog import RateLimitedLog
from .setpoints import SetpointError, SetpointLimits, decode_global_int, decode_local_ned
from .telemetry import Telemetry
from .world_control import WorldControl

if TYPE_CHECKING:
    from ..mission import Mission
    from ..recorder import EpisodeRecorder
    from ..sim import Simulator

logger = logging.getLogger("uav_sar_sim.mavlink")

AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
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
        self.tick = 0
        self.load_permille = 0.0
        self._text_id = 0
        self._status: tuple = ()
        self.log = RateLimitedLog(logger, cfg.log_interval_s)
        self.outbox = Outbox(link, cfg.system_id, cfg.max_datagram_bytes)
        self.decoder = FrameDecoder()
        self._decoder_errors = 0
        mission = sim.mission
        self.geo = GeoOrigin(mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m)
        self.table = ParameterTable(
            self.flavour,
            cfg.params.get(self.flavour.name, {}),
            self._mission_values(mission),
            {
                "max_speed_m_s": mission.uav.max_speed_mps,
                "max_yaw_rate_rad_s": math.radians(cfg.limits.max_yaw_rate_deg_s),
                "system_id": float(cfg.system_id),
            },
        )
        self.autopilot = Autopilot(
            sim, self.flavour, self.table.settings, cfg.limits, self._notify, mission.home.alt_m
        )
        self.telemetry = Telemetry(self, cfg.streams, mission.sim.control_hz, absent_streams)
        if lockstep:
            marker = self.telemetry.by_id[Telemetry.FRAME_MARKER]
            marker.default_hz = EVERY_STEP
            marker.set_rate(EVERY_STEP, mission.sim.control_hz)
        self.params = ParameterServer(self.table, self.send)
        self.missions = MissionProtocol(self.send)
        self.commands = CommandHandler(self)
        self.world = WorldControl(self, enabled=world_control)
        self._sp_limits = self._setpoint_limits()
        self._version = self._build_autopilot_version()
        m = mavlink
        self._handlers = {
            m.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            m.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            m.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_local_setpoint,
            m.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_global_setpoint,
            m.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            m.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_list,
            m.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_read,
            m.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_LIST: self._on_param_ext,
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_READ: self._on_param_ext,
            m.MAVLINK_MSG_ID_PARAM_EXT_SET: self._on_param_ext,
            m.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_COUNT: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_REQUEST: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_ITEM_INT: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_ITEM: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_ACK: self._ignore,
            m.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            m.MAVLINK_MSG_ID_PING: self._on_ping,
            m.MAVLINK_MSG_ID_SYSTEM_TIME: self._ignore,
        }
        self._mission_handlers = {
            m.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self.missions.request_list,
            m.MAVLINK_MSG_ID_MISSION_COUNT: self.missions.count,
            m.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self.missions.clear_all,
            m.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self.missions.request_item,
            m.MAVLINK_MSG_ID_MISSION_REQUEST: self.missions.request_item,
            m.MAVLINK_MSG_ID_MISSION_ITEM_INT: self.missions.item,
            m.MAVLINK_MSG_ID_MISSION_ITEM: self.missions.item,
        }
        self._param_ext_handlers = {
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_LIST: self.world.param_ext_request_list,
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_READ: self.world.param_ext_request_read,
            m.MAVLINK_MSG_ID_PARAM_EXT_SET: self.world.param_ext_set,
        }
        self._status_streams = (m.MAVLINK_MSG_ID_HEARTBEAT, m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
        self.reset_episode(seed=sim.seed if seed is None else seed, airborne=airborne)
        self.after_reset()
        self.outbox.flush()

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
        if mission is not None:
            m = self.sim.mission
            self.geo = GeoOrigin(m.home.lat_deg, m.home.lon_deg, m.home.alt_m)
            self.autopilot.origin_alt_m = m.home.alt_m
            self.table.set_mission_defaults(
                self._mission_values(m), {"max_speed_m_s": m.uav.max_speed_mps}
            )
            self.telemetry.set_control_rate(m.sim.control_hz)
            self._sp_limits = self._setpoint_limits()
        self.autopilot.on_reset(offboard=offboard)
        self.telemetry.restart(self.tick)
        self._status_changed()
        if self.recorder is not None:
            self.recorder.start(self.sim)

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
        recorder = self.recorder
        for _ in range(steps):
            ap.before_step()
            st = sim.step()
            self.tick += 1
            world.report(st.events, st.control_step)
            ap.after_step(st)
            if recorder is not None:
                recorder.step(st)
        if self._status_changed():
            self.telemetry.due_now(self._status_streams, self.tick)
        self.telemetry.emit(self.tick)

    def _status_changed(self) -> bool:
        ap = self.autopilot
        key = (ap.armed, ap.mode.custom_mode, ap.landed_state, ap.system_status)
        if key == self._status:
            return False
        self._status = key
        return True

    def realtime_tick(self) -> None:
        """One real-time control period: step (unless paused), send what is due, flush."""
        if self.paused:
            self.tick += 1
            self.telemetry.emit(self.tick)
        else:
            self.advance(1)
        self.outbox.flush()

    def beacon(self) -> None:
        """A HEARTBEAT now (lockstep discovery on an idle link), flushed."""
        self.telemetry.send_heartbeat()
        self.outbox.flush()

    # -- output ---------------------------------------------------------------------------
    def send(self, msg: mavlink.MAVLink_message, component: int = AUTOPILOT_COMPONENT) -> None:
        """Queue one message from one of the vehicle's components."""
        try:
            self.outbox.send(msg, component)
        except Exception as exc:
            self.outbox.pack_errors += 1
            self.log.warning(f"pack:{msg.get_type()}", "cannot pack %s: %r", msg.get_type(), exc)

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

    # -- input ----------------------------------------------------------------------------
    def receive(self, data: bytes) -> None:
        """Handle one chunk of bytes from the link (one datagram or one write)."""
        try:
            msgs = self.decoder.decode(data)
        except Exception as exc:
            self.log.warning("decode", "cannot decode %d bytes: %r", len(data), exc)
            return
        d = self.decoder
        errors = d.bad_crc + d.garbage_bytes + d.unknown_ids
        if errors != self._decoder_errors:
            self._decoder_errors = errors
            self.log.warning(
                "bad-input",
                "ignoring bad input: %d bad CRC, %d garbage bytes, %d unknown ids so far",
                d.bad_crc,
                d.garbage_bytes,
                d.unknown_ids,
            )
        for msg in msgs:
            try:
                self._dispatch(msg)
            except Exception as exc:
                name = msg.get_type()
                self.log.warning(f"error:{name}", "error handling %s: %r", name, exc)
                logger.debug("handler failure", exc_info=True)
        self.outbox.flush()

    def _dispatch(self, msg) -> None:
        hdr = msg._header
        if hdr.srcSystem == self.system_id:
            self.log.info(
                "own-sysid", "ignoring a message from our own system id %d", hdr.srcSystem
            )
            return
        handler = self._handlers.get(hdr.msgId)
        if handler is None:
            self.log.info(f"unhandled:{hdr.msgId}", "ignoring %s (not handled)", msg.get_type())
            return
        handler(msg)

    def _for_system(self, msg, target_system: int) -> bool:
        if target_system in (0, self.system_id):
            return True
        self.log.info(
            f"other-system:{msg.get_type()}",
            "ignoring %s for system %d",
            msg.get_type(),
            target_system,
        )
        return False

    def _ignore(self, msg) -> None:
        return None

    def _on_heartbeat(self, msg) -> None:
        if self.lockstep:
            self.telemetry.send_heartbeat()

    def _on_command_long(self, msg) -> None:
        if self._for_system(msg, msg.target_system):
            self._command(Command.from_long(msg))

    def _on_command_int(self, msg) -> None:
        if self._for_system(msg, msg.target_system):
            self._command(Command.from_int(msg))

    def _command(self, cmd: Command) -> None:
        comp = cmd.target_component
        if comp in (0, AUTOPILOT_COMPONENT):
            reply = self.commands.handle(cmd)
            source = AUTOPILOT_COMPONENT
        elif comp == self.world.component and self.world.enabled:
            reply = self.world.handle(cmd)
            source = self.world.component
        else:
            self.log.info(f"other-comp:{comp}", "ignoring a command for component %d", comp)
            return
        if reply.result != mavlink.MAV_RESULT_ACCEPTED:
            self.log.info(
                f"refused:{cmd.command}",
                "command %d refused (%d): %s",
                cmd.command,
                reply.result,
                reply.text,
            )
        self._ack(cmd.command, reply, cmd.src_system, cmd.src_component, source)
        if reply.after is not None:
            reply.after()
        self._publish_status()

    def _publish_status(self) -> None:
        """HEARTBEAT and EXTENDED_SYS_STATE at once when arming, mode or landed state changed."""
        if self._status_changed():
            self.telemetry.send_heartbeat()
            self.telemetry.send_extended_sys_state()

    def _on_set_mode(self, msg) -> None:
        if not self._for_system(msg, msg.target_system):
            return
        ap = self.autopilot
        if not msg.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            reply = Reply(mavlink.MAV_RESULT_DENIED, "only custom modes are supported")
        else:
            mode = self.flavour.mode_from_custom(msg.custom_mode)
            if mode is None:
                reply = Reply(mavlink.MAV_RESULT_DENIED, f"no mode 0x{msg.custom_mode:08x}")
            else:
                reply = Reply(*ap.set_mode(mode))
        hdr = msg._header
        self._ack(
            self.flavour.set_mode_ack_command,
            reply,
            hdr.srcSystem,
            hdr.srcComponent,
            AUTOPILOT_COMPONENT,
        )
        self._publish_status()

    def _setpoint_target_ok(self, msg) -> bool:
        if not self._for_system(msg, msg.target_system):
            return False
        if msg.target_component not in (0, AUTOPILOT_COMPONENT):
            self.log.info("sp-comp", "ignoring a setpoint for component %d", msg.target_component)
            return False
        return True

    def _take_setpoint(self, msg, decode) -> None:
        try:
            sp, velocity_only = decode()
        except SetpointError as exc:
            self.log.warning(f"setpoint:{exc}", "setpoint refused, keeping the last one: %s", exc)
        else:
            self.autopilot.offboard_setpoint(sp, velocity_only)
        if self.lockstep and not self.paused:
            self.advance(1)

    def _on_local_setpoint(self, msg) -> None:
        if not self._setpoint_target_ok(msg):
            return
        st = self.sim.state

        def decode():
            return decode_local_ned(
                msg, enu_to_ned(*st.position), yaw_enu_to_ned(st.euler[2]), self._sp_limits
            )

        self._take_setpoint(msg, decode)

    def _on_global_setpoint(self, msg) -> None:
        if not self._setpoint_target_ok(msg):
            return

        def decode():
            return decode_global_int(msg, self.geo, self.autopilot.home_ned[2], self._sp_limits)

        self._take_setpoint(msg, decode)

    def _param_target_ok(self, msg) -> bool:
        if not self._for_system(msg, msg.target_system):
            return False
        return msg.target_component in (0, AUTOPILOT_COMPONENT)

    def _on_param_list(self, msg) -> None:
        if self._param_target_ok(msg):
            self.params.request_list(msg)

    def _on_param_read(self, msg) -> None:
        if self._param_target_ok(msg):
            why = self.params.request_read(msg)
            if why:
                self.log.info("param-read", "PARAM_REQUEST_READ: %s", why)

    def _on_param_set(self, msg) -> None:
        if self._param_target_ok(msg):
            why = self.params.set(msg)
            if why:
                self.log.info("param-set", "%s", why)
            self._sp_limits = self._setpoint_limits()

    def _on_param_ext(self, msg) -> None:
        if not self._for_system(msg, msg.target_system):
            return
        if msg.target_component != self.world.component or not self.world.enabled:
            return
        why = self._param_ext_handlers[msg._header.msgId](msg)
        if why:
            self.log.info("param-ext", "%s", why)

    def _on_mission(self, msg) -> None:
        if not self._param_target_ok(msg):
            return
        why = self._mission_handlers[msg._header.msgId](msg)
        if why:
            self.log.info(f"mission:{msg.get_type()}", "%s: %s", msg.get_type(), why)

    def _on_timesync(self, msg) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.sim.time_s * 1e9)
            self.send(mavlink.MAVLink_timesync_message(now_ns, msg.ts1))

    def _on_ping(self, msg) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            hdr = msg._header
            self.send(
                mavlink.MAVLink_ping_message(
                    msg.time_usec, msg.seq, hdr.srcSystem, hdr.srcComponent
                )
            )

    # -- lifecycle ------------------------------------------------------------------------
    def close(self) -> None:
        """Close the link and the simulator."""
        try:
            self.link.close()
        finally:
            self.sim.close()
