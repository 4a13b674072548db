"""A gymnasium environment that flies the simulator through the MAVLink client.

Inside one process (the default, for headless training) the simulator runs
behind an in-memory link carrying the same encoded MAVLink bytes as UDP: the
link is the one an installed package registers under the ``mavlink_links``
entry points (``link``, default ``uav-sar-sim``), so nothing of the simulator
is imported here. Given an ``endpoint`` it talks to a simulator in another
process (``uav-sar-sim --lockstep``). Either way everything the agent knows
arrives as telemetry and everything it does leaves as a
SET_POSITION_TARGET_LOCAL_NED setpoint; the mission and the survivor's
profile are chosen, and the episodes reset, through the simulator's
world-control component, and events come from it.

Action (paper section III-A): ``u1`` in [-1, 1] is the ratio of speed to the
maximum speed along the commanded heading (negative flies backwards, 0 stops);
``u2`` in [-1, 1] steers, turning the commanded heading by up to ``max_turn_deg``
from the current heading. The vehicle holds the mission altitude.

One step holds its setpoint for the mission's ``periods_per_step`` control periods
(``[episode]``; 5, i.e. 0.5 s, in the paper's worlds), sending it every period as an
autopilot wants it streamed, and ends early at the period an episode ends in. Its
reward is the mean over those periods of eq. 2's weighted objectives (each still in
[-1, 0]), plus the progress potential's difference over the step and the terminal
reward (docs/ENVIRONMENT.md, "Decision period").
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from agents.env.ahp import load_ahp
from agents.env.mission_frame import MissionFrame
from agents.env.mission_info import MissionInfo, load_mission_info
from agents.env.observation import lidar_ranges, observation_size, observe, survivor_offset
from agents.env.outcome import Outcome, classify
from agents.env.picture import lidar_hits, top_down
from agents.env.reward import (
    Reward,
    RewardTerms,
    StepOutcome,
    combine_periods,
    load_reward_config,
)
from agents.link.links import DEFAULT_LINK, open_link
from agents.link.mavlink_client import MavlinkClient, VelocitySetpoint
from agents.sim.sim_world import SimWorldControl

DISCOMFORT_EVENTS = frozenset({"unsafe", "fleeing"})
WORLD_SEEDS = 2**24


class SarEnv(gym.Env):
    """Search-and-rescue trajectory planning: reach the survivor safely, gently, soon."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        mission: str = "train",
        endpoint: str | None = None,
        ahp: bool = True,
        l4_variant: str = "table1",
        drone_profile: str | None = None,
        max_turn_deg: float = 45.0,
        render_mode: str | None = None,
        link: str = DEFAULT_LINK,
        periods_per_step: int | None = None,
    ) -> None:
        """``drone_profile`` is the survivor's profile (missions/humans.toml) instead
        of the mission's; ``link`` the registered in-memory link used without an
        ``endpoint``.
        """
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if not 0.0 < max_turn_deg <= 180.0:
            raise ValueError(f"max_turn_deg must be in (0, 180], got {max_turn_deg}")
        self.info: MissionInfo = load_mission_info(mission)
        if periods_per_step is None:
            periods_per_step = self.info.periods_per_step
        if isinstance(periods_per_step, bool) or not isinstance(periods_per_step, int):
            raise ValueError(f"periods_per_step must be an integer, got {periods_per_step!r}")
        if periods_per_step < 1:
            raise ValueError(f"periods_per_step must be at least 1, got {periods_per_step}")
        self.periods_per_step = periods_per_step
        self.frame = MissionFrame(*self.info.home)
        self.mission = mission
        self.render_mode = render_mode
        self.max_turn = math.radians(max_turn_deg)
        weights = load_ahp(l4_variant=l4_variant) if ahp else None
        reward_cfg = load_reward_config()
        self.reward_fn = Reward(
            reward_cfg,
            self.info.thresholds,
            weights,
            self.info.human_factors,
            self.info.arrival_radius_m,
            full_step_m=self.info.max_speed_mps * self.periods_per_step / self.info.control_hz,
        )
        if endpoint is None:
            port = open_link(link, mission=str(self.info.path), human_profile=drone_profile, seed=0)
            self.client = MavlinkClient(port, lockstep=True)
        else:
            self.client = MavlinkClient(endpoint, lockstep=True)
        try:
            self.client.connect()
            self.client.send(self.frame.origin_message(self.client.target_system))
            self.world = SimWorldControl(self.client)
            self.running = self.world.select(
                self.info.path.stem, self.info.name, drone_profile or self.info.human_profile
            )
        except BaseException:
            self.client.close()
            raise
        n = observation_size(self.info)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._tel = None
        self._steps = 0
        self._track: list[tuple[float, float]] = []
        self._survivor: list[tuple[float, float]] = []
        self._hits: list[tuple[float, float]] = []

    # -- gymnasium API --------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        # world-control seeds travel as a float32 COMMAND_LONG parameter: 24 bits exact
        if seed is not None:
            world_seed = seed % WORLD_SEEDS
        else:
            world_seed = int(self.np_random.integers(0, WORLD_SEEDS))
        tel = self.frame.convert(self.world.reset(seed=world_seed, airborne=True, offboard=True))
        self.world.pop_events()
        self._tel = tel
        self._steps = 0
        self._periods = 0
        self._ranges = lidar_ranges(tel, self.info)
        self._distance = math.hypot(*survivor_offset(tel))
        self._path_m = 0.0
        self._energy_j = 0.0
        self._discomfort = 0
        self._flees = 0
        self.world_seed = world_seed
        if self.render_mode is not None:
            self._track, self._survivor, self._hits = [], [], []
            self._draw(tel)
        obs = observe(tel, self.info, self._ranges)
        info = {
            "world_seed": world_seed,
            "survivor_distance_m": self._distance,
            "survivor_position_ned": tel.survivor_position_ned,
        }
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._tel is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"action must be 2 finite numbers, got {action!r}")
        # as Python floats: the same IEEE arithmetic as numpy's float64, without its overhead
        a0, a1 = a.tolist()
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"action must be 2 finite numbers, got {action!r}")
        a0 = -1.0 if a0 < -1.0 else 1.0 if a0 > 1.0 else a0
        a1 = -1.0 if a1 < -1.0 else 1.0 if a1 > 1.0 else a1
        prev = self._tel
        info_m = self.info
        speed = info_m.max_speed_mps * a0
        yaw = math.atan2(
            math.sin(prev.yaw + a1 * self.max_turn), math.cos(prev.yaw + a1 * self.max_turn)
        )
        sp = VelocitySetpoint(
            speed * math.cos(yaw),
            speed * math.sin(yaw),
            vd=math.nan,
            yaw=yaw,
            down=-info_m.altitude_m,
        )
        dt = 1.0 / info_m.control_hz
        events: list[str] = []
        periods: list[RewardTerms] = []
        ending = None
        for _ in range(self.periods_per_step):
            tel = self.frame.convert(self.client.step(sp))
            new = [ev.name for ev in self.world.pop_events()]
            events.extend(new)
            terms, ending = self._period(prev, tel, new, dt)
            periods.append(terms)
            prev = tel
            if self.render_mode is not None:
                self._draw(tel)
            if ending is not None:
                break
        terms = combine_periods(periods)
        self._steps += 1
        ranges = self._ranges
        distance = self._distance
        terminated = ending is not None
        truncated = not terminated and self._steps >= info_m.max_steps
        if truncated:
            ending = Outcome.STEP_LIMIT
        info = {
            "events": events,
            "outcome": ending,
            "terms": terms.as_dict(),
            "label": terms.label,
            "is_success": ending is Outcome.ARRIVAL,
            "collision": ending is Outcome.COLLISION,
            "human_failure": ending is Outcome.HUMAN_FAILURE,
            "out_of_area": ending is Outcome.OUT_OF_AREA,
            "battery_empty": ending is Outcome.BATTERY_EMPTY,
            "survivor_distance_m": distance,
            "path_length_m": self._path_m,
            "energy_j": self._energy_j,
            "flight_time_s": self._periods * dt,
            "discomfort_events": self._discomfort,
            "flee_events": self._flees,
            "position_ned": tel.position_ned,
            "survivor_position_ned": tel.survivor_position_ned,
        }
        return observe(tel, info_m, ranges), float(terms.total), terminated, truncated, info

    def _period(
        self, prev: Any, tel: Any, events: list[str], dt: float
    ) -> tuple[RewardTerms, Outcome | None]:
        """One control period's reward terms and ending, its bookkeeping done."""
        info_m = self.info
        self._tel = tel
        self._periods += 1
        ranges = lidar_ranges(tel, info_m)
        self._ranges = ranges
        distance = math.hypot(*survivor_offset(tel))
        power = tel.battery_voltage_v * tel.battery_current_a
        power = 0.0 if math.isnan(power) else power
        svn, sve, _ = tel.survivor_velocity_ned
        survivor_speed = 0.0 if math.isnan(svn) else math.hypot(svn, sve)
        ending = classify(events)
        outcome = StepOutcome(
            dt_s=dt,
            power_w=power,
            min_obstacle_m=float(ranges.min()),
            survivor_distance_m=distance,
            previous_survivor_distance_m=self._distance,
            survivor_speed_mps=survivor_speed,
            uav_speed_mps=tel.horizontal_speed,
            arrived=ending is Outcome.ARRIVAL,
            collided=ending is Outcome.COLLISION,
            human_failed=ending is Outcome.HUMAN_FAILURE,
            out_of_area=ending is Outcome.OUT_OF_AREA,
            battery_empty=ending is Outcome.BATTERY_EMPTY,
        )
        terms = self.reward_fn(outcome)
        self._path_m += math.hypot(
            tel.position_ned[0] - prev.position_ned[0], tel.position_ned[1] - prev.position_ned[1]
        )
        self._energy_j += power * dt
        self._discomfort += sum(e in DISCOMFORT_EVENTS for e in events)
        self._flees += events.count("fleeing")
        self._distance = distance
        return terms, ending

    @property
    def label(self) -> int:
        """The AHP category of the current state (the context SER replays for)."""
        tel = self._tel
        if tel is None:
            return 0
        return self.reward_fn.label(float(self._ranges.min()), self._distance)

    def _draw(self, tel) -> None:
        self._track.append(tel.position_ned[:2])
        if not math.isnan(tel.survivor_position_ned[0]):
            self._survivor.append(tel.survivor_position_ned[:2])
        self._hits.extend(lidar_hits(tel))

    def render(self) -> np.ndarray | None:
        """A top-down picture of the episode so far, from the agent's telemetry and lidar."""
        if self.render_mode != "rgb_array":
            return None
        title = f"{self.info.name} seed {getattr(self, 'world_seed', '-')}"
        return top_down(self.info.half_size_m, self._track, self._survivor, self._hits, title)

    def close(self) -> None:
        self.client.close()
