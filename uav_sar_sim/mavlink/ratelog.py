"""Rate-limited logging: a flood of bad packets must not become a flood of log lines."""

from __future__ import annotations

import logging
import time


class RateLimitedLog:
    """Logs each kind of message at most once per ``interval_s``, counting the rest."""

    def __init__(self, logger: logging.Logger, interval_s: float = 1.0) -> None:
        self.logger = logger
        self.interval_s = interval_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def log(self, key: str, level: int, msg: str, *args: object) -> None:
        """Log ``msg % args`` under ``key`` unless the key was logged within the interval."""
        if not self.logger.isEnabledFor(level):
            return
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.interval_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        self._last[key] = now
        skipped = self._suppressed.pop(key, 0)
        if skipped:
            self.logger.log(level, msg + " (%d similar suppressed)", *args, skipped)
        else:
            self.logger.log(level, msg, *args)

    def warning(self, key: str, msg: str, *args: object) -> None:
        self.log(key, logging.WARNING, msg, *args)

    def info(self, key: str, msg: str, *args: object) -> None:
        self.log(key, logging.INFO, msg, *args)
