"""A MAVLink vehicle's input: decoding what a client sent and dispatching each message.

``MessageDispatch`` is the part of ``vehicle.Vehicle`` that receives (composed, over the
``DispatchVehicle`` protocol): it decodes a chunk of bytes, drops what is not for this
system or component, and hands each message to its handler (commands, setpoints, mode changes,
parameters, missions, time sync, ping). Any exception raised while handling
one message is logged and the next message is handled.
"""

from __future__ import annotations

import logging
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from sar_common.mavlink_wire import PacketScanner

from ..frames import LocalFrame, yaw_enu_to_ned
from ..sim import Simulator
from . import ftp
from .attitude import decode_attitude_target
from .camera_component import CameraComponent
from .command_reply import Command, Reply
from .commander import Commander
from .commands import CommandHandler
from .failures import Failures
from .flavour import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Flavour
from .geo import GeoOrigin
from .mission_protocol import MissionProtocol
from .params import ParameterServer, ParameterTable
from .ratelog import RateLimitedLog
from .resends import CommandResends
from .setpoints import SetpointError, SetpointLimits, decode_global_int, decode_local_ned
from .telemetry_streams import TelemetryStreams
from .world_control import WorldControl

logger = logging.getLogger("uav_sar_sim.mavlink")

AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1


class DispatchVehicle(Protocol):
    """The vehicle as its message input sees it: the parts messages go to, the links the
    replies go out on, and the lockstep clock a setpoint moves."""

    system_id: int
    lockstep: bool
    paused: bool
    input_channel: int
    decoder: PacketScanner
    log: RateLimitedLog
    flavour: Flavour
    sim: Simulator
    autopilot: Commander
    commands: CommandHandler
    world: WorldControl
    camera: CameraComponent | None
    resends: CommandResends
    failures: Failures
    telemetry: TelemetryStreams
    table: ParameterTable
    params: ParameterServer
    missions: MissionProtocol
    geo: GeoOrigin
    _decoder_errors: int
    _sp_limits: SetpointLimits

    @property
    def frame(self) -> LocalFrame: ...

    def advance(self, steps: int = 1) -> None: ...

    def send(self, msg: mavlink.MAVLink_message, component: int = ...) -> None: ...

    def flush(self) -> None: ...

    def only_channel(self, index: int | None) -> int | None: ...

    def set_global_origin(self, lat_e7: int, lon_e7: int) -> str: ...

    def _ack(
        self, cmd_id: int, reply: Reply, src_sys: int, src_comp: int, component: int
    ) -> None: ...

    def _status_changed(self) -> bool: ...

    def _setpoint_limits(self) -> SetpointLimits: ...


class MessageDispatch:
    """Message input of a vehicle: decodes chunks and hands each message to the part that
    handles it (the vehicle's parts must exist when it is built)."""

    def __init__(self, vehicle: DispatchVehicle) -> None:
        self.v = vehicle
        m = mavlink
        self._handlers = {
            m.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            m.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            m.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_local_setpoint,
            m.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_global_setpoint,
            m.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: self._on_attitude_target,
            m.MAVLINK_MSG_ID_MANUAL_CONTROL: self._on_manual_control,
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
            m.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_mission,
            m.MAVLINK_MSG_ID_MISSION_ACK: self._ignore,
            m.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            m.MAVLINK_MSG_ID_PING: self._on_ping,
            m.MAVLINK_MSG_ID_SYSTEM_TIME: self._ignore,
            m.MAVLINK_MSG_ID_SET_GPS_GLOBAL_ORIGIN: self._on_set_gps_global_origin,
            m.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_ftp,
            m.MAVLINK_MSG_ID_FOLLOW_TARGET: self._on_follow_target,
        }
        self._setpoint_ids = frozenset(
            {
                m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
                m.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT,
                m.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
            }
        )
        self._mission_handlers = {
            m.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self.v.missions.request_list,
            m.MAVLINK_MSG_ID_MISSION_COUNT: self.v.missions.count,
            m.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self.v.missions.clear_all,
            m.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self.v.missions.request_item,
            m.MAVLINK_MSG_ID_MISSION_REQUEST: self.v.missions.request_item,
            m.MAVLINK_MSG_ID_MISSION_ITEM_INT: self.v.missions.item,
            m.MAVLINK_MSG_ID_MISSION_ITEM: self.v.missions.item,
            m.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self.v.missions.set_current,
        }
        self._reply_only = {
            m.MAVLINK_MSG_ID_HEARTBEAT,
            m.MAVLINK_MSG_ID_TIMESYNC,
            m.MAVLINK_MSG_ID_PING,
            *self._mission_handlers,
            m.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
            m.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_LIST,
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_READ,
            m.MAVLINK_MSG_ID_PARAM_EXT_SET,
        }
        """Messages answered on the link they came on only (a PARAM_SET's PARAM_VALUE goes
        to every link, as the parameter protocol announces a change)."""
        self._param_ext_handlers = {
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_LIST: self.v.world.param_ext_request_list,
            m.MAVLINK_MSG_ID_PARAM_EXT_REQUEST_READ: self.v.world.param_ext_request_read,
            m.MAVLINK_MSG_ID_PARAM_EXT_SET: self.v.world.param_ext_set,
        }

    # -- input ----------------------------------------------------------------------------
    def receive(self, data: bytes, channel: int = 0) -> None:
        """Handle one chunk of bytes from link ``channel`` (one datagram or one write)."""
        self.v.input_channel = channel
        try:
            self._receive(data)
        finally:
            self.v.input_channel = 0
        self.v.flush()

    def _receive(self, data: bytes) -> None:
        try:
            msgs = self.v.decoder.decode(data)
        except Exception as exc:
            self.v.log.warning("decode", "cannot decode %d bytes: %r", len(data), exc)
            return
        d = self.v.decoder
        errors = d.bad_crc + d.garbage_bytes + d.unknown_ids
        if errors != self.v._decoder_errors:
            self.v._decoder_errors = errors
            self.v.log.warning(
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
                self.v.log.warning(f"error:{name}", "error handling %s: %r", name, exc)
                logger.debug("handler failure", exc_info=True)

    def _dispatch(self, msg) -> None:
        hdr = msg._header
        if hdr.srcSystem == self.v.system_id:
            self.v.log.info(
                "own-sysid", "ignoring a message from our own system id %d", hdr.srcSystem
            )
            return
        if self.v.failures.link_lost and not self.v.failures.passes(msg):
            if self.v.lockstep and not self.v.paused and hdr.msgId in self._setpoint_ids:
                self.v.advance(1)  # the lost setpoint's control period passes all the same
            return
        handler = self._handlers.get(hdr.msgId)
        if handler is None:
            self.v.log.info(f"unhandled:{hdr.msgId}", "ignoring %s (not handled)", msg.get_type())
            return
        if hdr.msgId not in self._reply_only:
            handler(msg)
            return
        before = self.v.only_channel(self.v.input_channel)
        try:
            handler(msg)
        finally:
            self.v.only_channel(before)

    def _for_system(self, msg, target_system: int) -> bool:
        if target_system in (0, self.v.system_id):
            return True
        self.v.log.info(
            f"other-system:{msg.get_type()}",
            "ignoring %s for system %d",
            msg.get_type(),
            target_system,
        )
        return False

    def _ignore(self, msg) -> None:
        return None

    def _on_heartbeat(self, msg) -> None:
        if self.v.lockstep:
            self.v.telemetry.send_heartbeat()

    def _on_command_long(self, msg) -> None:
        if self._for_system(msg, msg.target_system):
            self._command(Command.from_long(msg))

    def _on_command_int(self, msg) -> None:
        if self._for_system(msg, msg.target_system):
            self._command(Command.from_int(msg))

    def _command(self, cmd: Command) -> None:
        comp = cmd.target_component
        if comp in (0, AUTOPILOT_COMPONENT):
            source, handle = AUTOPILOT_COMPONENT, self.v.commands.handle
        elif comp == self.v.world.component and self.v.world.enabled:
            source, handle = self.v.world.component, self.v.world.handle
        elif self.v.camera is not None and comp == self.v.camera.component:
            source, handle = self.v.camera.component, self.v.camera.handle
        else:
            self.v.log.info(f"other-comp:{comp}", "ignoring a command for component %d", comp)
            return
        reply = self.v.resends.first_answer(cmd, source)
        if reply is not None:
            self.v.log.info(
                f"resend:{cmd.command}",
                "command %d from %d/%d resent: answered as the first time, not run again",
                cmd.command,
                cmd.src_system,
                cmd.src_component,
            )
        else:
            reply = handle(cmd)
        if reply.result != mavlink.MAV_RESULT_ACCEPTED:
            self.v.log.info(
                f"refused:{cmd.command}",
                "command %d refused (%d): %s",
                cmd.command,
                reply.result,
                reply.text,
            )
        before = self.v.only_channel(self.v.input_channel)
        try:
            self.v._ack(cmd.command, reply, cmd.src_system, cmd.src_component, source)
            if reply.after is not None and source != self.v.world.component:
                reply.after()  # a requested message: for the requester
        finally:
            self.v.only_channel(before)
        if reply.after is not None and source == self.v.world.component:
            reply.after()  # a world-control reset or step: the frame goes to every link
        self.v.resends.answered(cmd, source, reply)
        self._publish_status()

    def _publish_status(self) -> None:
        """HEARTBEAT and EXTENDED_SYS_STATE at once when arming, mode or landed state changed."""
        if self.v._status_changed():
            self.v.telemetry.send_heartbeat()
            self.v.telemetry.send_extended_sys_state()

    def _on_set_mode(self, msg) -> None:
        if not self._for_system(msg, msg.target_system):
            return
        ap = self.v.autopilot
        if not msg.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            reply = Reply(mavlink.MAV_RESULT_DENIED, "only custom modes are supported")
        else:
            mode = self.v.flavour.mode_from_custom(msg.custom_mode)
            if mode is None:
                reply = Reply(mavlink.MAV_RESULT_DENIED, f"no mode 0x{msg.custom_mode:08x}")
            else:
                reply = Reply(*ap.set_mode(mode))
        hdr = msg._header
        before = self.v.only_channel(self.v.input_channel)
        try:
            self.v._ack(
                self.v.flavour.set_mode_ack_command,
                reply,
                hdr.srcSystem,
                hdr.srcComponent,
                AUTOPILOT_COMPONENT,
            )
        finally:
            self.v.only_channel(before)
        self._publish_status()

    def _setpoint_target_ok(self, msg) -> bool:
        if not self._for_system(msg, msg.target_system):
            return False
        if msg.target_component not in (0, AUTOPILOT_COMPONENT):
            self.v.log.info("sp-comp", "ignoring a setpoint for component %d", msg.target_component)
            return False
        return True

    def _take_setpoint(self, msg, decode) -> None:
        try:
            sp, velocity_only = decode()
        except SetpointError as exc:
            self.v.log.warning(f"setpoint:{exc}", "setpoint refused, keeping the last one: %s", exc)
        else:
            self.v.autopilot.offboard_setpoint(sp, velocity_only)
        if self.v.lockstep and not self.v.paused:
            self.v.advance(1)

    def _on_local_setpoint(self, msg) -> None:
        if not self._setpoint_target_ok(msg):
            return
        st = self.v.sim.state

        def decode():
            frame = self.v.frame
            return decode_local_ned(
                msg, frame.ned(*st.position), yaw_enu_to_ned(st.euler[2]), self.v._sp_limits, frame
            )

        self._take_setpoint(msg, decode)

    def _on_global_setpoint(self, msg) -> None:
        if not self._setpoint_target_ok(msg):
            return

        def decode():
            return decode_global_int(
                msg, self.v.geo, self.v.autopilot.home_ned[2], self.v._sp_limits
            )

        self._take_setpoint(msg, decode)

    def _on_attitude_target(self, msg) -> None:
        if not self._setpoint_target_ok(msg):
            return
        s = self.v.table.settings
        max_rate, model = s["max_yaw_rate_rad_s"], s.get("thrust_model_factor", 0.0)
        self._take_setpoint(msg, lambda: (decode_attitude_target(msg, max_rate, model), False))

    def _on_manual_control(self, msg) -> None:
        if self._for_system(msg, msg.target):
            self.v.autopilot.manual_control(msg.x, msg.y, msg.z, msg.r)

    def _param_target_ok(self, msg) -> bool:
        if not self._for_system(msg, msg.target_system):
            return False
        return msg.target_component in (0, AUTOPILOT_COMPONENT)

    def _on_param_list(self, msg) -> None:
        if self._param_target_ok(msg):
            self.v.params.request_list(msg)

    def _on_param_read(self, msg) -> None:
        if self._param_target_ok(msg):
            why = self.v.params.request_read(msg)
            if why:
                self.v.log.info("param-read", "PARAM_REQUEST_READ: %s", why)

    def _on_param_set(self, msg) -> None:
        if self._param_target_ok(msg):
            why = self.v.params.set(msg)
            if why:
                self.v.log.info("param-set", "%s", why)
            self.v._sp_limits = self.v._setpoint_limits()

    def _on_param_ext(self, msg) -> None:
        if not self._for_system(msg, msg.target_system):
            return
        if msg.target_component != self.v.world.component or not self.v.world.enabled:
            return
        why = self._param_ext_handlers[msg._header.msgId](msg)
        if why:
            self.v.log.info("param-ext", "%s", why)

    def _on_mission(self, msg) -> None:
        if not self._param_target_ok(msg):
            return
        why = self._mission_handlers[msg._header.msgId](msg)
        if why:
            self.v.log.info(f"mission:{msg.get_type()}", "%s: %s", msg.get_type(), why)

    def _on_set_gps_global_origin(self, msg) -> None:
        if self._for_system(msg, msg.target_system):
            why = self.v.set_global_origin(msg.latitude, msg.longitude)
            if why:
                self.v.log.warning("set-origin", "SET_GPS_GLOBAL_ORIGIN refused: %s", why)

    def _on_ftp(self, msg) -> None:
        if self._param_target_ok(msg):
            self.v.send(ftp.reply_message(msg))

    def _on_follow_target(self, msg) -> None:
        """A target to follow (PX4's follow-target mode), from any source but ourselves."""
        if not msg.est_capabilities & 1 or (msg.lat == 0 and msg.lon == 0):
            return
        n, e, _ = self.v.geo.to_local(msg.lat * 1e-7, msg.lon * 1e-7, self.v.geo.alt_m)
        vn, ve = (msg.vel[0], msg.vel[1]) if msg.est_capabilities & 2 else (0.0, 0.0)
        s = self.v.table.settings
        nav = self.v.autopilot.nav
        nav.follow.update(
            n, e, msg.alt, vn, ve, self.v.sim.time_s, s.get("follow_responsiveness", 0.1)
        )

    def _on_timesync(self, msg) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.v.sim.time_s * 1e9)
            self.v.send(mavlink.MAVLink_timesync_message(now_ns, msg.ts1))

    def _on_ping(self, msg) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            hdr = msg._header
            self.v.send(
                mavlink.MAVLink_ping_message(
                    msg.time_usec, msg.seq, hdr.srcSystem, hdr.srcComponent
                )
            )
