"""Search missions end to end: connect (in-process or to an endpoint), find the camera, run
episodes through the simulator's world control, or one flight on a vehicle without it."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from agents.env.mission_frame import MissionFrame
from agents.env.mission_info import load_mission_info
from agents.env.observation import observation_size
from agents.link.links import DEFAULT_LINK, open_link
from agents.link.mavlink_client import MavlinkClient, MavlinkError, VelocitySetpoint
from agents.link.vehicle_telemetry import Telemetry
from agents.sim.sim_world import SimWorldControl

from ..perception.stream import VideoReader, discover_camera
from .flight import SearchFlight, SearchResult, StepObserver
from .search_config import load_search_config

CONNECT_TIMEOUT_S = 30.0  # as ``fly``'s default: a simulator process can be slow to start


class SearchRunner:
    """One connection to a vehicle with a camera, and the policy for the approach.

    Without ``endpoint`` the simulator runs in this process behind the in-memory link
    (``link``, the registered one) and the frames come through memory; with one, the
    camera's URI says where they come. ``world_control`` (default: whenever the
    simulator answers it) resets episodes and reports their events; a vehicle without it
    (a real one, or ``uav-sar-sim --no-world-control``) flies one mission from the ground
    (``fly_vehicle``), ended by the agent alone.
    """

    def __init__(
        self,
        mission: str,
        policy: str | Path,
        endpoint: str | None = None,
        link: str = DEFAULT_LINK,
        say: Callable[[str], None] = print,
    ) -> None:
        from agents.learn.policy_io import card_periods, load_policy

        self.info = load_mission_info(mission)
        self.cfg = load_search_config(mission)
        self.agent, self.card = load_policy(policy)
        if self.agent.obs_dim != observation_size(self.info):
            raise ValueError(
                f"{policy}: the policy takes {self.agent.obs_dim} observations, "
                f"mission {self.info.name} gives {observation_size(self.info)}"
            )
        self.say = say
        self.frame = MissionFrame(*self.info.home)
        self.port = None
        if endpoint is None:
            self.port = open_link(link, mission=str(self.info.path), seed=0)
            self.client = MavlinkClient(self.port, lockstep=True)
        else:
            self.client = MavlinkClient(endpoint, lockstep=True)
        self.reader: VideoReader | None = None
        self.world: SimWorldControl | None = None
        try:
            self.client.connect(CONNECT_TIMEOUT_S)
            self.client.send(self.frame.origin_message(self.client.target_system))
            self.world = SimWorldControl(self.client)
            try:
                self.world.read_param("MISSION", 2.0)
            except MavlinkError:
                if endpoint is None:
                    raise
                self.world = None
            if self.world is not None:
                self.world.select(self.info.path.stem, self.info.name, self.info.human_profile)
            self.camera = discover_camera(self.client)
            self.reader = VideoReader(self.camera.uri, self.port, grey=self.camera.thermal)
        except BaseException:
            self.close()
            raise
        self.flight = SearchFlight(
            self.client,
            self.info,
            self.cfg,
            self.agent,
            self.camera,
            self.reader,
            convert=self.frame.convert,
            events=lambda: [ev.name for ev in self.world.pop_events()] if self.world else [],
            periods=card_periods(self.card),
        )
        say(
            f"search: mission {self.info.name}, camera {self.flight.camera.width}x"
            f"{self.flight.camera.height} {'thermal' if self.camera.thermal else 'colour'} "
            f"at {self.camera.rate_hz:g} Hz on {self.camera.uri}; survey at "
            f"{self.cfg.altitude_m:g} m, {self.cfg.speed_mps:g} m/s, footprint "
            f"{self.flight.footprint[0]:.0f} x {self.flight.footprint[1]:.0f} m"
        )

    def episode(
        self,
        seed: int,
        observer: StepObserver | None = None,
        truth: Callable[[], tuple[float, float]] | None = None,
    ) -> SearchResult:
        """Reset the world to ``seed`` (hovering in OFFBOARD) and fly the whole mission."""
        tel = self.world.reset(seed=seed, airborne=True, offboard=True)
        return self.fly_from(tel, seed, observer, truth)

    def fly_vehicle(self, observer: StepObserver | None = None) -> SearchResult:
        """One mission on a vehicle without world control: arm, take off to the approach
        altitude, enter OFFBOARD (GUIDED), fly it, then hold (PX4's HOLD, ArduCopter's
        BRAKE) where it ended."""
        c = self.client
        c.request_default_streams()
        c.takeoff(self.info.altitude_m)
        t = c.telemetry
        c.start_offboard(
            VelocitySetpoint(0.0, 0.0, vd=math.nan, yaw=t.yaw, down=-self.info.altitude_m)
        )
        try:
            return self.flight.fly(self.frame.convert(c.telemetry.copy()), 0, observer)
        finally:
            c.hold()

    def fly_from(
        self,
        tel: Telemetry,
        seed: int,
        observer: StepObserver | None = None,
        truth: Callable[[], tuple[float, float]] | None = None,
    ) -> SearchResult:
        """Fly the mission from the vehicle's state ``tel`` (hovering in OFFBOARD)."""
        self.world.pop_events()
        return self.flight.fly(self.frame.convert(tel.copy()), seed, observer, truth)

    def close(self) -> None:
        if self.reader is not None:
            self.reader.close()
        self.client.close()
