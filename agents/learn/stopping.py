"""When training stops: a step budget, an episode budget, or the training success's plateau.

The plateau rule compares the success rate of the training episodes that ended in the
last ``window_steps`` steps with that of the ``window_steps`` before them, once per
window (at the first episode end past each multiple of ``window_steps``, from
``min_steps`` on and never before both windows are full), and stops when it has gained
less than ``min_gain`` (two points by default). Checking once a window, not at every
episode, keeps the windows' sampling noise (about 3 points for 500 episodes each) from
stopping a run that still rises; ``min_steps`` keeps a run that has not started to
succeed yet from being taken for a plateau. It reads nothing but
the episodes' end steps and outcomes, which the checkpoint keeps, so a resumed run stops
where an uninterrupted one does.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

STEPS = "steps"
EPISODES = "episodes"
PLATEAU = "plateau"


@dataclass
class StopRule:
    """Stops at ``max_steps``, at ``max_episodes`` (0: none) or at the plateau (window 0: off)."""

    max_steps: int
    max_episodes: int = 0
    window_steps: int = 0
    min_gain: float = 0.02
    min_steps: int = 0
    ends: list[int] = field(default_factory=list)
    successes: list[int] = field(default_factory=lambda: [0])
    checked: int = 0
    plateau_at: int | None = None

    def __post_init__(self) -> None:
        if self.max_steps < 1 or self.max_episodes < 0 or self.window_steps < 0:
            raise ValueError(
                "max_steps must be >= 1, max_episodes and window_steps >= 0; got "
                f"{self.max_steps}, {self.max_episodes}, {self.window_steps}"
            )

    def add(self, end_step: int, success: bool) -> None:
        """Record a training episode that ended at ``end_step``."""
        self.ends.append(int(end_step))
        self.successes.append(self.successes[-1] + int(bool(success)))
        w = self.window_steps
        if w and self.plateau_at is None and end_step // w > self.checked:
            gain = self.gain(end_step)
            if gain is not None:
                self.checked = end_step // w
                if gain < self.min_gain:
                    self.plateau_at = int(end_step)

    def rate(self, after: int, upto: int) -> float | None:
        """Success rate of the episodes that ended in (after, upto]; None if there are none."""
        lo = bisect.bisect_right(self.ends, after)
        hi = bisect.bisect_right(self.ends, upto)
        if hi <= lo:
            return None
        return (self.successes[hi] - self.successes[lo]) / (hi - lo)

    def gain(self, step: int) -> float | None:
        """The last window's success rate minus the one before it (None before ``min_steps``
        or until both windows are full)."""
        w = self.window_steps
        if w == 0 or step < max(2 * w, self.min_steps):
            return None
        last, before = self.rate(step - w, step), self.rate(step - 2 * w, step - w)
        return None if last is None or before is None else last - before

    def reason(self, step: int) -> str | None:
        """Why training stops at ``step`` (``STEPS``, ``EPISODES``, ``PLATEAU``), or None."""
        if step >= self.max_steps:
            return STEPS
        if self.max_episodes and len(self.ends) >= self.max_episodes:
            return EPISODES
        if self.plateau_at is not None:
            return PLATEAU
        return None

    def state_dict(self) -> dict[str, Any]:
        return {
            "ends": list(self.ends),
            "successes": list(self.successes),
            "checked": self.checked,
            "plateau_at": self.plateau_at,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ends = [int(x) for x in state["ends"]]
        self.successes = [int(x) for x in state["successes"]]
        self.checked = int(state["checked"])
        self.plateau_at = None if state["plateau_at"] is None else int(state["plateau_at"])
