"""Recording episodes as the simulator flies them: a top-down path picture and a video.

The vehicle calls ``start`` after each reset, ``step`` after each control
period and ``finish`` before the next reset (``close`` at exit). Per step the
recorder only stores two points, except in the first ``video_episodes``
episodes, where it also draws one top-down frame. It reads the simulator and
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

_CODECS = (("mp4v", ".mp4"), ("MJPG", ".avi"))


def open_video(stem: Path, fps: float, size: tuple[int, int]) -> tuple[cv2.VideoWriter, Path]:
    """A VideoWriter on ``stem``.mp4 (mp4v), else ``stem``.avi (MJPG); OSError if neither opens."""
    for fourcc, ext in _CODECS:
        path = stem.with_suffix(ext)
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
        if writer.isOpened():
            logger.info("recording video %s (%s, %g fps)", path, fourcc, fps)
            return writer, path
        writer.release()
        logger.warning("cannot open a %s video writer for %s", fourcc, path)
    raise OSError(f"no video codec available for {stem} (tried mp4v and MJPG)")


class EpisodeRecorder:
    """Keeps each episode's UAV and survivor track; writes ``DIR/episode_NNN.png`` (and video)."""

    def __init__(
        self,
        out_dir: str | Path,
        video_episodes: int = 1,
        px_per_m: float = 4.0,
        video_px_per_m: float = 3.0,
    ) -> None:
        if video_episodes < 0:
            raise ValueError(f"video_episodes must be >= 0, got {video_episodes}")
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.video_episodes = video_episodes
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
        self._max_steps = sim.mission.episode.max_steps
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
            self._video = self._index < self.video_episodes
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
        self._close_video()
        if layout is None or self._steps == 0:
            return None
        path = self.out_dir / f"episode_{self._index:03d}.png"
        title = (
            f"{self._mission} seed {self._seed} episode {self._index}: {self._outcome_text()} "
            f"after {self._steps} steps ({self._time_s:.1f} s)"
        )
        try:
            save_png(top_down(layout, self._uav, self._survivor, title, self.px_per_m), path)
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

    def _frame(self, layout: WorldLayout) -> np.ndarray:
        title = (
            f"{self._mission} seed {self._seed} episode {self._index}  "
            f"step {self._steps}  t {self._time_s:.1f} s"
        )
        return top_down(layout, self._uav, self._survivor, title, self.video_px_per_m)

    def _write_frame(self, layout: WorldLayout) -> None:
        """Draw the path so far; the first frame opens the writer at the frame's size."""
        frame = self._frame(layout)
        try:
            if self._writer is None:
                h, w = frame.shape[:2]
                stem = self.out_dir / f"episode_{self._index:03d}"
                self._writer, path = open_video(stem, self._fps, (w, h))
                self.written.append(path)
            self._writer.write(frame)
        except (OSError, cv2.error) as exc:
            logger.warning("no more video for episode %d: %s", self._index, exc)
            self._video = False
            self._close_video()

    def _close_video(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
