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


def top_down(
    layout: WorldLayout,
    uav_path: Sequence[tuple[float, float]] = (),
    survivor_path: Sequence[tuple[float, float]] = (),
    title: str = "",
    px_per_m: float = 4.0,
    zones_m: Sequence[float] = (2.0, 3.5, 20.0),
) -> np.ndarray:
    """A BGR image of the area seen from above: cylinders, start (red), survivor (blue), path.

    ``zones_m`` draws the survivor's comfort zones (unsafe, safe, reaction range).
    """
    xmin, xmax, ymin, ymax = layout.area
    pad = 30
    w = int((xmax - xmin) * px_per_m) + 2 * pad
    h = int((ymax - ymin) * px_per_m) + 2 * pad + 30
    img = np.full((h, w, 3), _BG, np.uint8)

    def px(x: float, y: float) -> tuple[int, int]:
        return int(pad + (x - xmin) * px_per_m), int(pad + 30 + (ymax - y) * px_per_m)

    cv2.rectangle(img, px(xmin, ymax), px(xmax, ymin), (90, 90, 90), 1)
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
        cv2.circle(img, pts[-1], 4, _PATH, -1, cv2.LINE_AA)
    cv2.circle(img, px(*layout.start), 6, _START, -1, cv2.LINE_AA)
    hx = layout.start[0] + 6.0 * math.cos(layout.start_yaw)
    hy = layout.start[1] + 6.0 * math.sin(layout.start_yaw)
    cv2.line(img, px(*layout.start), px(hx, hy), _START, 2, cv2.LINE_AA)
    cv2.circle(img, px(sx, sy), 6, _SURVIVOR, -1, cv2.LINE_AA)
    text = title or "top-down view"
    cv2.putText(img, text, (pad, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (20, 20, 20), 1, cv2.LINE_AA)
    legend = "red: UAV start   blue: survivor (rings 2 / 3.5 / 20 m)   purple line: UAV path"
    cv2.putText(img, legend, (pad, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (60, 60, 60), 1)
    scale_px = int(20 * px_per_m)
    cv2.line(img, (w - pad - scale_px, h - 12), (w - pad, h - 12), (20, 20, 20), 2)
    cv2.putText(
        img, "20 m", (w - pad - scale_px, h - 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (20, 20, 20), 1
    )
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
