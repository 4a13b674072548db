"""Recording episodes as the simulator flies them: a top-down path picture and a video.

The vehicle calls ``start`` after each reset, ``step`` after each control
period and ``finish`` before the next reset (``close`` at exit). Per step the
recorder only stores two points, except in video episodes, where it also draws
one top-down frame: the first ``video_episodes`` episodes and, with
``arrival_video``, every later one until an arrival has been filmed (the videos
of those that did not arrive are deleted). A video ends on its last picture,
with the outcome written on it, held for ``hold_s``. It reads the simulator and
never writes to it, so a recorded episode is the same as an unrecorded one.
Empty episodes (reset again before any step) are not written.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from .events import EventKind
from .render import save_png, top_down
from .video import open_video

if TYPE_CHECKING:
    from .layout import WorldLayout
    from .sim import Simulator
    from .state import VehicleState

logger = logging.getLogger("uav_sar_sim.recorder")

OUTCOMES = {
    EventKind.ARRIVAL: "arrival",
    EventKind.COLLISION: "collision",
    EventKind.HUMAN_FAILURE: "human failure",
    EventKind.OUT_OF_AREA: "out of area",
    EventKind.BATTERY_EMPTY: "battery empty",
}
"""Events that end an episode for the agent, and how a title names them."""


class EpisodeRecorder:
    """Keeps each episode's UAV and survivor track; writes ``DIR/episode_NNN.png`` (and video)."""

    def __init__(
        self,
        out_dir: str | Path,
        video_episodes: int = 1,
        px_per_m: float = 4.0,
        video_px_per_m: float = 3.0,
        arrival_video: bool = False,
        hold_s: float = 1.0,
    ) -> None:
        if video_episodes < 0:
            raise ValueError(f"video_episodes must be >= 0, got {video_episodes}")
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.video_episodes = video_episodes
        self.arrival_video = arrival_video
        self.hold_s = hold_s
        self.arrival_filmed = False
        self._video_path: Path | None = None
        self._frame_size = (0, 0)
        self.px_per_m = px_per_m
        self.video_px_per_m = video_px_per_m
        self.written: list[Path] = []
        self._next_index = 0
        self._layout: WorldLayout | None = None
        self._video = False
        self._writer: cv2.VideoWriter | None = None
        self._index = -1
        self._uav: list[tuple[float, float]] = []
        self._survivor: list[tuple[float, float]] = []

    # -- the vehicle's hooks --------------------------------------------------------------
    def start(self, sim: Simulator) -> None:
        """Finish the previous episode, begin one on the freshly reset simulator."""
        self.finish()
        self._layout = sim.layout
        self._mission = sim.mission.name
        self._seed = sim.seed
        self._max_steps = sim.mission.episode.max_control_steps
        self._fps = float(sim.mission.sim.control_hz)
        self._uav = [(float(sim.pos[0]), float(sim.pos[1]))]
        sx, sy = sim.survivor.position
        self._survivor = [(float(sx), float(sy))]
        self._steps = 0
        self._time_s = 0.0
        self._outcome = ""
        self._index = -1
        self._video = False

    def step(self, st: VehicleState) -> None:
        """Store the positions after one control period (and draw a frame in video episodes)."""
        layout = self._layout
        if layout is None:
            return
        if self._steps == 0:
            self._index = self._next_index
            self._next_index += 1
            self._video = self._index < self.video_episodes or (
                self.arrival_video and not self.arrival_filmed
            )
        self._steps += 1
        self._time_s = st.time_s
        x, y, _ = st.position
        sx, sy, _ = st.survivor.position
        self._uav.append((x, y))
        self._survivor.append((sx, sy))
        if not self._outcome:
            for ev in st.events:
                if ev.kind in OUTCOMES:
                    self._outcome = OUTCOMES[ev.kind]
                    break
        if self._video:
            self._write_frame(layout)

    def finish(self) -> Path | None:
        """End the current episode: close its video, write its PNG; the PNG's path or None."""
        layout = self._layout
        self._layout = None
        self._end_video(layout)
        if layout is None or self._steps == 0:
            return None
        path = self.out_dir / f"episode_{self._index:03d}.png"
        title = (
            f"{self._mission} seed {self._seed} episode {self._index}: {self._steps} steps "
            f"({self._time_s:.1f} s)"
        )
        img = top_down(
            layout, self._uav, self._survivor, title, self.px_per_m, outcome=self._outcome_text()
        )
        try:
            save_png(img, path)
        except (OSError, cv2.error) as exc:
            logger.warning("cannot write %s: %s", path, exc)
            return None
        self.written.append(path)
        logger.info("wrote %s (%s)", path, self._outcome_text())
        return path

    def close(self) -> None:
        """Write the episode in progress (at exit)."""
        self.finish()

    # -- internals ------------------------------------------------------------------------
    def _outcome_text(self) -> str:
        if self._outcome:
            return self._outcome
        return "step limit" if self._steps >= self._max_steps else "stopped"

    def _outcome_so_far(self) -> str:
        if self._outcome:
            return self._outcome
        return "step limit" if self._steps >= self._max_steps else ""

    def _frame(self, layout: WorldLayout, outcome: str) -> np.ndarray:
        title = (
            f"{self._mission} seed {self._seed} episode {self._index}  "
            f"step {self._steps}  t {self._time_s:.1f} s"
        )
        return top_down(
            layout, self._uav, self._survivor, title, self.video_px_per_m, outcome=outcome
        )

    def _write_frame(self, layout: WorldLayout) -> None:
        """Draw the path so far; the first frame opens the writer at the frame's size."""
        frame = self._frame(layout, self._outcome_so_far())
        try:
            if self._writer is None:
                h, w = frame.shape[:2]
                stem = self.out_dir / f"episode_{self._index:03d}"
                self._writer, self._video_path = open_video(stem, self._fps, (w, h))
                self._frame_size = (w, h)
            self._writer.write(frame)
        except (OSError, cv2.error) as exc:
            logger.warning("no more video for episode %d: %s", self._index, exc)
            self._video = False
            self._close_video()

    def _end_video(self, layout: WorldLayout | None) -> None:
        """Hold the last picture with the outcome on it, close the video, keep or delete it."""
        if self._writer is None:
            return
        if layout is not None:
            final = self._frame(layout, self._outcome_text())
            if final.shape[1::-1] == self._frame_size:
                for _ in range(max(1, round(self.hold_s * self._fps))):
                    self._writer.write(final)
        self._close_video()
        path, self._video_path = self._video_path, None
        if path is None:
            return
        arrived = self._outcome == "arrival"
        if self._index < self.video_episodes or (arrived and not self.arrival_filmed):
            self.written.append(path)
            self.arrival_filmed = self.arrival_filmed or arrived
            logger.info("wrote %s (%s)", path, self._outcome_text())
        else:
            path.unlink(missing_ok=True)

    def _close_video(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
