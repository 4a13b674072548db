"""A video of a search mission as the agent saw it: its map and the camera's view.

Left, the area from above: the survey pattern, the track flown, the lidar's returns, every
ground fix and the fused estimate with its one-sigma circle. Right, the latest camera frame
with the detections boxed. Drawn from what reaches the agent only (telemetry, frames), so
the picture is the agent's, not the simulator's; one picture per control period.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from agents.env.mission_info import MissionInfo
from agents.env.picture import lidar_hits, top_down

from ..perception.detector import Detection
from ..perception.stream import Frame
from .flight import StepView

CODECS = (("VP80", ".webm"), ("MJPG", ".avi"))
_PATTERN = (200, 200, 170)
_FIX = (0, 140, 255)
_ESTIMATE = (0, 0, 230)
_BOX = (0, 0, 255)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


class SearchVideo:
    """Writes ``STEM.webm`` (VP8; ``.avi`` MJPG where VP8 is missing) at ``fps``."""

    def __init__(
        self, stem: str | Path, info: MissionInfo, fps: float = 40.0, px_per_m: float = 2.5
    ):
        self.stem = Path(stem)
        self.info = info
        self.fps = fps
        self.px_per_m = px_per_m
        self.path: Path | None = None
        self._writer: cv2.VideoWriter | None = None
        self._track: list[tuple[float, float]] = []
        self._hits: list[tuple[float, float]] = []
        self._inset: np.ndarray | None = None
        self._last: np.ndarray | None = None
        self.frames = 0

    def _open(self, size: tuple[int, int]) -> None:
        self.stem.parent.mkdir(parents=True, exist_ok=True)
        for fourcc, ext in CODECS:
            path = self.stem.with_suffix(ext)
            w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), self.fps, size)
            if w.isOpened():
                self._writer, self.path = w, path
                return
            w.release()
            path.unlink(missing_ok=True)
        raise OSError(f"no video codec for {self.stem} (tried VP80, MJPG)")

    def __call__(self, view: StepView) -> None:
        tel = view.tel
        self._track.append(tel.position_ned[:2])
        self._hits = (self._hits + lidar_hits(tel))[-3000:]
        if view.frame is not None:
            self._inset = self._camera(view.frame, view.detections)
        picture = self._picture(tel, view.phase, view.estimate, view.waypoints)
        if self._writer is None:
            self._open((picture.shape[1], picture.shape[0]))
        self._writer.write(picture)
        self._last = picture
        self.frames += 1

    def _camera(self, frame: Frame, detections: list[Detection]) -> np.ndarray:
        img = frame.image
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
        for d in detections:
            x, y, w, h = d.box
            cv2.rectangle(img, (x - 3, y - 3), (x + w + 2, y + h + 2), _BOX, 1)
        cv2.putText(img, f"camera t {frame.time_s:.1f} s", (6, 16), _FONT, 0.45, (255,) * 3, 1)
        return img

    def _picture(self, tel, phase, estimate, waypoints) -> np.ndarray:
        k = self.px_per_m
        title = (
            f"{self.info.name}  t {tel.time_s:6.1f} s  {phase}  alt {-tel.position_ned[2]:.0f} m"
        )
        img = top_down(self.info.half_size_m, self._track, [], self._hits, title, k)
        hx, hy = self.info.half_size_m

        def px(n: float, e: float) -> tuple[int, int]:
            return int(10 + (e + hy) * k), int(30 + (hx - n) * k)

        pts = np.array([px(*w) for w in waypoints], np.int32)
        cv2.polylines(img, [pts], False, _PATTERN, 1)
        if estimate is not None:
            for n, e in estimate.history:
                cv2.circle(img, px(n, e), 1, _FIX, -1)
            c = px(*estimate.mean)
            cv2.circle(img, c, max(3, int(math.ceil(estimate.sigma_m * k))), _ESTIMATE, 1)
            cv2.drawMarker(img, c, _ESTIMATE, cv2.MARKER_TILTED_CROSS, 9, 2)
        inset = self._inset
        if inset is None:
            inset = np.zeros((256, 320, 3), np.uint8)
        h = max(img.shape[0], inset.shape[0])
        canvas = np.full((h, img.shape[1] + inset.shape[1] + 10, 3), 255, np.uint8)
        canvas[: img.shape[0], : img.shape[1]] = img
        canvas[: inset.shape[0], img.shape[1] + 10 :] = inset
        return canvas

    def close(self, outcome: str = "", hold_s: float = 1.5) -> Path | None:
        """Hold the last picture with ``outcome`` written on it; the file written."""
        if self._writer is None:
            return None
        if self._last is not None and outcome:
            last = self._last.copy()
            cv2.putText(last, outcome, (14, last.shape[0] - 14), _FONT, 0.8, (0, 0, 200), 2)
            for _ in range(max(1, round(hold_s * self.fps))):
                self._writer.write(last)
        self._writer.release()
        self._writer = None
        return self.path
