"""SIGINT and SIGTERM as an exception, raised at once or held until a safe point.

Command-line tools that run for long turn both signals into ``Interrupted`` so
that their ``finally`` blocks run (child processes are stopped, files closed)
and they can exit on one line. Training holds the signal while it is in the
middle of a step and looks at it between steps, where its state can be saved.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``exit_code`` is the shell's 128 + signal number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.exit_code = 128 + signum


class StopSignals:
    """A context manager that installs the handlers (in the main thread) and restores them.

    Outside ``held()`` a signal raises ``Interrupted`` where the program is; inside, it
    is only remembered, and ``check()`` raises it at the next safe point.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._hold = False
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.received = signum
        if not self._hold:
            raise Interrupted(signum)

    @contextmanager
    def held(self) -> Iterator[None]:
        """Within the block a signal is remembered, not raised."""
        previous, self._hold = self._hold, True
        try:
            yield
        finally:
            self._hold = previous

    @contextmanager
    def raising(self) -> Iterator[None]:
        """Within the block a signal raises at once (one already received raises on entry)."""
        previous, self._hold = self._hold, False
        try:
            self.check()
            yield
        finally:
            self._hold = previous

    def check(self) -> None:
        """Raise ``Interrupted`` if a signal has arrived."""
        if self.received is not None:
            raise Interrupted(self.received)


@contextmanager
def signals_raise() -> Iterator[StopSignals]:
    """SIGINT and SIGTERM raise ``Interrupted`` inside the block."""
    with StopSignals() as stops:
        yield stops
