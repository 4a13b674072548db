"""The whole search-and-rescue mission on one MAVLink vehicle, flown offboard by the agent.

Phases: climb over the launch point to the survey height (above the obstacles), fly the
lawnmower, reading the camera's frames as they come, detecting and geolocating the
survivor and fusing the fixes; on a confident estimate leave the survey and pick a descent
site: a point ``descent_standoff_m`` from the estimate where the camera, hovering above
it, sees no obstacle within ``descent_clear_m`` of the descent line (eight bearings tried,
nearest first; else, or with ``descent = "launch"``, the launch point, the one column known
to be free without a map); descend there to the approach altitude and hand over to the
trained approach policy, whose observation is the
one it was trained on with the survivor's position taken from the estimate (still updated
by every new detection), until the estimate says it is beside the survivor; then close in
slowly to the standoff. The survivor's true position is never on the wire in a search
mission (no FOLLOW_TARGET); with the simulator's world control the episode's events (a
collision, the survivor running off, an arrival) end the mission and score it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agents.env.mission_info import MissionInfo
from agents.env.observation import lidar_ranges, observe
from agents.link.mavlink_client import VelocitySetpoint
from agents.link.vehicle_telemetry import Telemetry

from ..perception.camera_model import CameraModel
from ..perception.descent_site import clear_below
from ..perception.detector import Detection, detector_for
from ..perception.estimate import SurvivorEstimate, Track
from ..perception.geolocate import GroundFix, geolocate
from ..perception.stream import CameraStream, Frame, VideoReader
from .pattern import lawnmower, path_length_m
from .search_config import SearchConfig

WAYPOINT_RADIUS_M = 3.0
TRANSIT_SPEED_MPS = 12.0
HOLD_RADIUS_M = 1.5
ALTITUDE_TOLERANCE_M = 0.7
STANDOFF_M = 2.5
CLOSE_IN_MPS = 1.5
CLOSE_IN_S = 8.0
SITE_MARGIN_M = 10.0  # a descent site this far inside the area's edge
MAX_PERSON_M = 2.5  # a blob larger than this on the ground is no person
MAX_TURN_DEG = 45.0  # the approach's steering, as the environment has it
TERMINAL = {"collision", "human_fail", "batt_empty", "out_area", "arrival"}


@dataclass
class SearchResult:
    """One mission: how it ended and what it took."""

    seed: int
    outcome: str
    found: bool = False
    detection_time_s: float = math.nan
    handover_time_s: float = math.nan
    mission_time_s: float = 0.0
    fixes: int = 0
    sigma_m: float = math.nan
    estimate_ne: tuple[float, float] = (math.nan, math.nan)
    estimate_error_m: float = math.nan
    frames: int = 0
    detections: int = 0
    path_m: float = 0.0
    survey_m: float = 0.0
    events: list[str] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.outcome == "arrival"

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["estimate_ne"] = list(self.estimate_ne)
        d["success"] = self.success
        return d


@dataclass(frozen=True, slots=True)
class StepView:
    """What the agent knows after one control period, for a recorder (``uav-sar-demo
    --search``): telemetry, phase, the frame that came (if one did) and its detections,
    the estimate and the pattern."""

    tel: Telemetry
    phase: str
    frame: Frame | None
    detections: list[Detection]
    estimate: Track | None
    waypoints: list[tuple[float, float]]


StepObserver = Callable[[StepView], None]


class SearchFlight:
    """The search mission on a connected client (lockstep or real time)."""

    def __init__(
        self,
        client,
        info: MissionInfo,
        cfg: SearchConfig,
        agent,
        camera: CameraStream,
        reader: VideoReader,
        convert: Callable[[Telemetry], Telemetry] = lambda t: t,
        events: Callable[[], list[str]] = list,
        periods: int = 1,
    ) -> None:
        if isinstance(periods, bool) or not isinstance(periods, int) or periods < 1:
            raise ValueError(f"periods must be a positive integer, got {periods!r}")
        self.client = client
        self.periods = periods
        """Control periods each approach action is held for, as the policy was trained (its
        card's ``periods_per_step``); the setpoint streams every period between actions."""
        self.info = info
        self.cfg = cfg
        self.agent = agent
        self.camera = CameraModel.from_camera_information(
            camera.info, cfg.camera_pitch_deg, cfg.camera_stabilised
        )
        self.detector = detector_for(camera.thermal)
        self.reader = reader
        self.convert = convert
        self.events = events
        self.dt = 1.0 / info.control_hz
        self.max_turn = math.radians(MAX_TURN_DEG)
        self.footprint = self.camera.footprint_m(cfg.altitude_m)

    # -- the vehicle ---------------------------------------------------------------------
    def _step(self, sp: VelocitySetpoint) -> Telemetry:
        c = self.client
        if c.lockstep:
            return self.convert(c.step(sp))
        c.send_setpoint(sp)
        after = c.live_telemetry.time_s + self.dt
        while c.live_telemetry.time_s < after - 1e-3:
            c.poll(0.02)
        return self.convert(c.telemetry)

    def _goto(self, tel: Telemetry, n: float, e: float, down: float, speed: float, yaw=None):
        pn, pe, _ = tel.position_ned
        dn, de = n - pn, e - pe
        dist = math.hypot(dn, de)
        v = min(speed, 0.9 * dist)
        vn, ve = (v * dn / dist, v * de / dist) if dist > 1e-6 else (0.0, 0.0)
        if yaw is None:
            yaw = math.atan2(de, dn) if dist > 2.0 else tel.yaw
        return VelocitySetpoint(vn, ve, vd=math.nan, yaw=yaw, down=down), dist

    # -- the camera ----------------------------------------------------------------------
    def _fixes(self, frame: Frame, poses: deque) -> tuple[list[Detection], list[GroundFix]]:
        pose = min(poses, key=lambda p: abs(p[0] - frame.time_s), default=None)
        if pose is None or abs(pose[0] - frame.time_s) > 0.06:
            return [], []
        t, position, attitude = pose
        height = -position[2]
        area = (MAX_PERSON_M * self.camera.fx / max(height, 1.0)) ** 2
        dets = self.detector.detect(frame.image, area)
        fixes = []
        hx, hy = self.info.half_size_m
        for d in dets:
            fix = geolocate(
                self.camera,
                d.u,
                d.v,
                position,
                attitude,
                height,
                t,
                target_height_m=self.cfg.target_height_m,
            )
            if fix is not None and abs(fix.north) <= hy and abs(fix.east) <= hx:
                fixes.append(fix)
        return dets, fixes

    # -- the mission ---------------------------------------------------------------------
    def fly(
        self,
        tel: Telemetry,
        seed: int = 0,
        observer: StepObserver | None = None,
        truth: Callable[[], tuple[float, float]] | None = None,
    ) -> SearchResult:
        """Fly one mission from a vehicle hovering in OFFBOARD at ``tel``; the result."""
        cfg, info = self.cfg, self.info
        start = tel.time_s
        launch = tel.position_ned[:2]
        waypoints = lawnmower(info.half_size_m, self.footprint, cfg.overlap, launch)
        res = SearchResult(seed, "time_limit", survey_m=path_length_m(waypoints))
        estimate = SurvivorEstimate(cfg.min_fixes, cfg.max_sigma_m)
        poses: deque = deque(maxlen=64)
        self.reader.read()  # frames of an earlier episode
        phase, wp, approach_steps, held, close_in_s = "climb", 0, 0, 0, 0.0
        sites: list[tuple[float, float]] = []
        site, settled_s, last = launch, math.inf, None
        survey_alt, approach_alt = -cfg.altitude_m, -info.altitude_m
        prev = tel.position_ned
        while True:
            poses.append((tel.time_s, tel.position_ned, tel.attitude))
            shown: Frame | None = None
            shown_dets: list[Detection] = []
            for frame in self.reader.read():
                res.frames += 1
                dets, fixes = self._fixes(frame, poses)
                res.detections += len(fixes)
                for fix in fixes:
                    estimate.add(fix)
                shown, shown_dets = frame, dets
                last = frame
            best = estimate.best
            if phase == "survey" and estimate.confident:
                res.found = True
                res.detection_time_s = tel.time_s - start
                sites = self._sites(best.mean, tel.position_ned) if cfg.descent == "near" else []
                phase = "site" if sites else "return"
            if observer is not None:
                observer(StepView(tel, phase, shown, shown_dets, best, waypoints))
            ended = [e for e in self.events() if e in TERMINAL]
            res.events += ended
            if ended:
                res.outcome = ended[0]
                if ended[0] == "arrival" and phase not in ("approach", "close_in"):
                    res.outcome = "arrival_before_approach"  # the 2-D check at survey height
                break
            if tel.time_s - start >= cfg.max_time_s:
                break
            if phase == "climb":
                sp, _ = self._goto(tel, *launch, survey_alt, 0.0, yaw=tel.yaw)
                if -tel.position_ned[2] >= cfg.altitude_m - ALTITUDE_TOLERANCE_M:
                    phase = "survey"
            if phase == "survey":
                sp, dist = self._goto(tel, *waypoints[wp], survey_alt, cfg.speed_mps)
                if dist < WAYPOINT_RADIUS_M:
                    wp += 1
                    if wp == len(waypoints):
                        res.outcome = "not_found"
                        break
            if phase == "site":
                speed = min(TRANSIT_SPEED_MPS, info.max_speed_mps)
                sp, dist = self._goto(tel, *sites[0], survey_alt, speed)
                if dist < HOLD_RADIUS_M and tel.horizontal_speed < 0.5:
                    settled_s = min(settled_s, tel.time_s)
                    if last is not None and last.time_s >= settled_s:
                        radius = self.camera.fx * cfg.descent_clear_m / cfg.altitude_m
                        if clear_below(last.image, radius):
                            site, phase = sites[0], "descend"
                            res.handover_time_s = tel.time_s - start
                        else:
                            sites.pop(0)
                            settled_s = math.inf
                            phase = "site" if sites else "return"
            if phase == "return":
                speed = min(TRANSIT_SPEED_MPS, info.max_speed_mps)
                sp, dist = self._goto(tel, *launch, survey_alt, speed)
                if dist < HOLD_RADIUS_M and tel.horizontal_speed < 1.0:
                    site, phase = launch, "descend"
                    res.handover_time_s = tel.time_s - start
            if phase == "descend":
                sp, _ = self._goto(tel, *site, approach_alt, 1.0, yaw=tel.yaw)
                if abs(tel.position_ned[2] - approach_alt) < ALTITUDE_TOLERANCE_M:
                    phase = "approach"
            if phase == "approach":
                arrived = self._beside(tel, best)
                if arrived:
                    sp = VelocitySetpoint(0.0, 0.0, vd=math.nan, yaw=tel.yaw, down=approach_alt)
                    phase = "close_in"
                elif held == 0:  # a new action; between, the last setpoint streams on
                    if approach_steps == cfg.approach_steps:
                        res.outcome = "approach_limit"
                        break
                    sp = self._approach(tel, best)
                    approach_steps += 1
                if not arrived:
                    held = (held + 1) % self.periods
            if phase == "close_in":
                sn, se = best.mean
                pn, pe, _ = tel.position_ned
                r = math.hypot(pn - sn, pe - se)
                k = STANDOFF_M / r if r > 1e-6 else 0.0
                goal = (sn + (pn - sn) * k, se + (pe - se) * k)
                sp, _ = self._goto(
                    tel, *goal, approach_alt, CLOSE_IN_MPS, yaw=math.atan2(se - pe, sn - pn)
                )
                close_in_s += self.dt
                if close_in_s > CLOSE_IN_S:
                    res.outcome = "beside_estimate"
                    break
            tel = self._step(sp)
            res.path_m += math.hypot(tel.position_ned[0] - prev[0], tel.position_ned[1] - prev[1])
            prev = tel.position_ned
        res.mission_time_s = tel.time_s - start
        best = estimate.best
        if best is not None:
            res.fixes = best.fixes
            res.sigma_m = best.sigma_m
            res.estimate_ne = (float(best.mean[0]), float(best.mean[1]))
            if truth is not None:
                tn, te = truth()
                res.estimate_error_m = math.hypot(best.mean[0] - tn, best.mean[1] - te)
        return res

    def _sites(
        self, estimate: np.ndarray, position: tuple[float, float, float]
    ) -> list[tuple[float, float]]:
        """Descent candidates about the estimate, the bearing toward the vehicle first, then
        45 degrees either side in turn; only those inside the area by the lane margin."""
        d = self.cfg.descent_standoff_m
        a0 = math.atan2(position[1] - estimate[1], position[0] - estimate[0])
        hx, hy = self.info.half_size_m
        out = []
        for k in (0, 1, -1, 2, -2, 3, -3, 4):
            a = a0 + k * math.pi / 4.0
            n, e = estimate[0] + d * math.cos(a), estimate[1] + d * math.sin(a)
            if abs(n) <= hy - SITE_MARGIN_M and abs(e) <= hx - SITE_MARGIN_M:
                out.append((float(n), float(e)))
        return out

    def _beside(self, tel: Telemetry, best: Track) -> bool:
        """Whether the estimate says the vehicle has arrived (inside the safe distance, slow),
        as the environment tests it, every control period."""
        info = self.info
        dn = float(best.mean[0]) - tel.position_ned[0]
        de = float(best.mean[1]) - tel.position_ned[1]
        return (
            math.hypot(dn, de) <= info.arrival_radius_m
            and tel.horizontal_speed < info.arrival_speed_mps
        )

    def _approach(self, tel: Telemetry, best: Track) -> VelocitySetpoint:
        """The trained policy's setpoint toward the estimate: its observation is the one it
        was trained on, with the survivor at the estimate."""
        info = self.info
        view = tel.copy()
        view.survivor_position_ned = (float(best.mean[0]), float(best.mean[1]), 0.0)
        view.survivor_velocity_ned = (0.0, 0.0, 0.0)
        ranges = lidar_ranges(tel, info)
        a = np.clip(self.agent.act(observe(view, info, ranges), explore=False), -1.0, 1.0)
        speed = info.max_speed_mps * float(a[0])
        yaw = tel.yaw + float(a[1]) * self.max_turn
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        return VelocitySetpoint(
            speed * math.cos(yaw),
            speed * math.sin(yaw),
            vd=math.nan,
            yaw=yaw,
            down=-info.altitude_m,
        )
