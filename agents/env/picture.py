"""A top-down picture of an episode from what the agent knows: its track, the
survivor it was told of, the obstacles its lidar touched, the mission's area."""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from agents.link.vehicle_telemetry import Telemetry

_BG = (235, 240, 235)
_HIT = (110, 115, 120)
_PATH = (140, 40, 150)
_SURVIVOR = (20, 90, 200)
_TEXT = (20, 20, 20)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def lidar_hits(tel: Telemetry) -> list[tuple[float, float]]:
    """NED (north, east) of each beam's return that touched something."""
    n, e, _ = tel.position_ned
    return [
        (n + r * math.cos(b), e + r * math.sin(b))
        for r, b in zip(tel.lidar_ranges_m, tel.lidar_bearings_ned(), strict=False)
        if math.isfinite(r)
    ]


def top_down(
    half_size_m: tuple[float, float],
    track: Sequence[tuple[float, float]],
    survivor: Sequence[tuple[float, float]],
    hits: Sequence[tuple[float, float]],
    title: str = "",
    px_per_m: float = 2.0,
) -> np.ndarray:
    """An RGB image of the area from above (east right, north up), points in NED metres."""
    hx, hy = half_size_m
    margin, top = 10, 30
    w = int(2 * hy * px_per_m) + 2 * margin
    h = int(2 * hx * px_per_m) + margin + top
    img = np.full((h, w, 3), _BG, np.uint8)

    def px(p: tuple[float, float]) -> tuple[int, int]:
        north, east = p
        return int(margin + (east + hy) * px_per_m), int(top + (hx - north) * px_per_m)

    cv2.rectangle(img, px((hx, -hy)), px((-hx, hy)), _TEXT, 1)
    for p in hits:
        cv2.circle(img, px(p), 1, _HIT, -1)
    if len(track) > 1:
        pts = np.array([px(p) for p in track], np.int32)
        cv2.polylines(img, [pts], False, _PATH, 2)
    if survivor:
        cv2.circle(img, px(survivor[-1]), 4, _SURVIVOR, -1)
    if track:
        cv2.drawMarker(img, px(track[-1]), _TEXT, cv2.MARKER_CROSS, 8, 2)
    cv2.putText(img, title, (margin, 20), _FONT, 0.5, _TEXT, 1, cv2.LINE_AA)
    return img
