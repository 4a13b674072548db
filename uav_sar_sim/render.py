"""Pictures of an episode: a top-down map (OpenCV) and camera frames (PyBullet's renderer)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from .layout import WorldLayout

_BG = (235, 240, 235)
_CYL = (120, 115, 110)
_PATH = (150, 40, 140)
_START = (30, 30, 220)
_SURVIVOR = (200, 90, 20)
_END = (20, 20, 20)
_TEXT = (20, 20, 20)
_GOOD = (40, 140, 40)
_BAD = (30, 30, 200)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
GOOD_OUTCOMES = ("arrival", "arrived", "done")
"""Outcomes written in green on a picture; any other is written in red."""


def _tick_step(span_m: float, px_per_m: float) -> float:
    """A round tick spacing (m) that leaves at least ~60 px between labels."""
    for step in (5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0, 500.0):
        if step * px_per_m >= 60 or step >= span_m:
            return step
    return span_m


def top_down(
    layout: WorldLayout,
    uav_path: Sequence[tuple[float, float]] = (),
    survivor_path: Sequence[tuple[float, float]] = (),
    title: str = "",
    px_per_m: float = 4.0,
    zones_m: Sequence[float] = (2.0, 3.5, 20.0),
    outcome: str = "",
) -> np.ndarray:
    """A BGR image of the area seen from above, with metric axes (x east, y north, m).

    Cylinders, the UAV's start (red dot, its heading the red tick), the survivor's start
    (blue dot) with its comfort rings ``zones_m`` (unsafe, safe, reaction range) and
    track, the UAV path (purple) and where it ended (black cross). ``outcome``, when
    given, is written under the title in green (an arrival) or red (anything else).
    """
    xmin, xmax, ymin, ymax = layout.area
    left, right, top, bottom = 60, 20, 74, 84
    w = int((xmax - xmin) * px_per_m) + left + right
    h = int((ymax - ymin) * px_per_m) + top + bottom
    img = np.full((h, w, 3), _BG, np.uint8)

    def px(x: float, y: float) -> tuple[int, int]:
        return int(left + (x - xmin) * px_per_m), int(top + (ymax - y) * px_per_m)

    cv2.rectangle(img, px(xmin, ymax), px(xmax, ymin), (90, 90, 90), 1)
    step = _tick_step(max(xmax - xmin, ymax - ymin), px_per_m)
    x0, y0 = px(xmin, ymin)
    for k in range(math.ceil(xmin / step), math.floor(xmax / step) + 1):
        u, _ = px(k * step, ymin)
        cv2.line(img, (u, y0), (u, y0 + 5), _TEXT, 1)
        label = f"{k * step:g}"
        (tw, th), _ = cv2.getTextSize(label, _FONT, 0.4, 1)
        cv2.putText(img, label, (u - tw // 2, y0 + 8 + th), _FONT, 0.4, _TEXT, 1, cv2.LINE_AA)
    for k in range(math.ceil(ymin / step), math.floor(ymax / step) + 1):
        _, v = px(xmin, k * step)
        cv2.line(img, (x0 - 5, v), (x0, v), _TEXT, 1)
        label = f"{k * step:g}"
        (tw, th), _ = cv2.getTextSize(label, _FONT, 0.4, 1)
        cv2.putText(img, label, (x0 - 8 - tw, v + th // 2), _FONT, 0.4, _TEXT, 1, cv2.LINE_AA)
    cv2.putText(
        img, "x (east), m", (left + (w - left - right) // 2 - 40, y0 + 34), _FONT, 0.45, _TEXT, 1
    )
    cv2.putText(img, "y (north), m", (left + 6, top - 6), _FONT, 0.45, _TEXT, 1, cv2.LINE_AA)
    for x, y, r in layout.cylinders:
        cv2.circle(img, px(x, y), max(1, int(r * px_per_m)), _CYL, -1, cv2.LINE_AA)
    sx, sy = layout.survivor
    for z in zones_m:
        cv2.circle(img, px(sx, sy), max(1, int(z * px_per_m)), (200, 160, 120), 1, cv2.LINE_AA)
    if len(survivor_path) > 1:
        pts = np.array([px(x, y) for x, y in survivor_path], np.int32)
        cv2.polylines(img, [pts], False, _SURVIVOR, 2, cv2.LINE_AA)
    if len(uav_path) > 1:
        pts = np.array([px(x, y) for x, y in uav_path], np.int32)
        cv2.polylines(img, [pts], False, _PATH, 2, cv2.LINE_AA)
    cv2.circle(img, px(*layout.start), 6, _START, -1, cv2.LINE_AA)
    hx = layout.start[0] + 6.0 * math.cos(layout.start_yaw)
    hy = layout.start[1] + 6.0 * math.sin(layout.start_yaw)
    cv2.line(img, px(*layout.start), px(hx, hy), _START, 2, cv2.LINE_AA)
    cv2.circle(img, px(sx, sy), 6, _SURVIVOR, -1, cv2.LINE_AA)
    if uav_path:
        cv2.drawMarker(img, px(*uav_path[-1]), _END, cv2.MARKER_TILTED_CROSS, 14, 2, cv2.LINE_AA)
    cv2.putText(img, title or "top-down view", (left, 24), _FONT, 0.55, _TEXT, 1, cv2.LINE_AA)
    if outcome:
        colour = _GOOD if outcome in GOOD_OUTCOMES else _BAD
        cv2.putText(img, f"outcome: {outcome}", (left, 50), _FONT, 0.65, colour, 2, cv2.LINE_AA)
    legend = (
        "red dot and tick: UAV start and heading   x: where the UAV ended",
        "blue: survivor, rings 2 / 3.5 / 20 m   purple: UAV path",
    )
    for k, line in enumerate(legend):
        cv2.putText(img, line, (8, h - 28 + 18 * k), _FONT, 0.38, (60, 60, 60), 1, cv2.LINE_AA)
    return img


def save_png(img: np.ndarray, path: str | Path) -> Path:
    """Write an image, creating the folder; raises OSError if OpenCV cannot write it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write image {path}")
    return path


def camera_frame(
    client: int,
    position: Sequence[float],
    yaw: float,
    width: int = 320,
    height: int = 240,
    chase_m: float = 8.0,
) -> np.ndarray:
    """An RGB frame from a chase camera behind and above the vehicle (tiny renderer, headless)."""
    x, y, z = position
    eye = [x - chase_m * math.cos(yaw), y - chase_m * math.sin(yaw), z + 0.4 * chase_m]
    view = p.computeViewMatrix(eye, [x, y, z], [0, 0, 1], physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(70, width / height, 0.1, 300.0, physicsClientId=client)
    _, _, rgba, _, _ = p.getCameraImage(
        width, height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=client
    )
    return np.asarray(rgba, np.uint8).reshape(height, width, 4)[:, :, :3]
