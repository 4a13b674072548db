"""Video files a browser plays: a writer that prefers H.264 in MP4, else VP8 in WebM.

The opencv-python-headless wheels bundle FFmpeg without an H.264 encoder (``avc1``
fails to open here), but with VP8, which every current browser's ``<video>`` plays
in a WebM container. ``container_codec`` reads the codec a file declares from its
container (the WebM track's CodecID, or the MP4 sample description), which is what
a browser looks at before it plays anything.
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2

logger = logging.getLogger("uav_sar_sim.video")

CODECS = (("avc1", ".mp4"), ("VP80", ".webm"), ("mp4v", ".mp4"), ("MJPG", ".avi"))
"""Tried in order: the first two play in browsers, the last two only in desktop players."""
BROWSER_CODECS = ("V_VP8", "V_VP9", "avc1")
VIDEO_SUFFIXES = tuple(sorted({ext for _, ext in CODECS}))
_unavailable: set[str] = set()


def open_video(stem: Path, fps: float, size: tuple[int, int]) -> tuple[cv2.VideoWriter, Path]:
    """A VideoWriter on ``stem`` + the first codec's suffix that opens; OSError if none does.

    A codec that failed once is not tried again in this process.
    """
    for fourcc, ext in CODECS:
        if fourcc in _unavailable:
            continue
        path = stem.with_suffix(ext)
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
        if writer.isOpened():
            logger.info("recording video %s (%s, %g fps)", path, fourcc, fps)
            return writer, path
        writer.release()
        path.unlink(missing_ok=True)
        _unavailable.add(fourcc)
        logger.info("no %s video writer here; trying the next codec", fourcc)
    raise OSError(f"no video codec available for {stem} (tried {', '.join(c for c, _ in CODECS)})")


def _vint(data: bytes, i: int, keep_marker: bool) -> tuple[int, int]:
    """An EBML variable-length integer at ``i``: (value, next index)."""
    first = data[i]
    length = 1
    while length <= 8 and not first & (0x80 >> (length - 1)):
        length += 1
    if length > 8 or i + length > len(data):
        raise ValueError("bad EBML number")
    value = first if keep_marker else first & (0xFF >> length)
    for b in data[i + 1 : i + length]:
        value = (value << 8) | b
    return value, i + length


_EBML, _DOCTYPE, _SEGMENT, _TRACKS, _TRACK, _CODEC_ID = (
    0x1A45DFA3,
    0x4282,
    0x18538067,
    0x1654AE6B,
    0xAE,
    0x86,
)


def _webm_codec(data: bytes) -> str | None:
    """The first track's CodecID of a Matroska/WebM file (e.g. "V_VP8"), None if absent."""
    found: dict[str, str] = {}

    def walk(start: int, end: int) -> None:
        i = start
        while i < end and "codec" not in found:
            eid, i = _vint(data, i, keep_marker=True)
            size, i = _vint(data, i, keep_marker=False)
            stop = min(end, i + size)
            if eid in (_EBML, _SEGMENT, _TRACKS, _TRACK):
                walk(i, stop)
            elif eid == _DOCTYPE:
                found["doctype"] = data[i:stop].decode("ascii", "replace")
            elif eid == _CODEC_ID:
                found["codec"] = data[i:stop].decode("ascii", "replace").rstrip("\0")
            i = stop

    walk(0, len(data))
    if found.get("doctype") not in ("webm", "matroska"):
        return None
    return found.get("codec")


def container_codec(path: str | Path) -> str:
    """The video codec ``path``'s container declares: "V_VP8", "avc1", "mp4v", ... or "unknown"."""
    data = Path(path).read_bytes()
    if data[:4] == bytes.fromhex("1A45DFA3"):
        try:
            return _webm_codec(data) or "unknown"
        except (ValueError, IndexError):
            return "unknown"
    stsd = data.find(b"stsd")
    if stsd >= 0 and len(data) >= stsd + 20:
        return data[stsd + 16 : stsd + 20].decode("ascii", "replace")
    if data[8:12] == b"AVI ":
        return "MJPG" if b"MJPG" in data[:4096] else "unknown"
    return "unknown"
