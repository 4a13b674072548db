"""How an episode ends: one outcome per episode, whatever else happened in its last step.

The simulator reports events (world control's names); several can land in one control
step, an arrival and a collision for example. The agent side counts exactly one, by a
fixed priority: a failure beats an arrival in the same step, so outcome rates sum to 100 %.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable


class Outcome(enum.Enum):
    """The end of an episode, in words a table or a picture can show."""

    ARRIVAL = "arrival"
    COLLISION = "collision"
    HUMAN_FAILURE = "human failure"
    OUT_OF_AREA = "out of area"
    BATTERY_EMPTY = "battery empty"
    STEP_LIMIT = "step limit"

    @property
    def success(self) -> bool:
        return self is Outcome.ARRIVAL

    @property
    def flag(self) -> str:
        """Its name as a column of episode rows and as a rate (``FLAG_rate``)."""
        return _FLAGS[self]


_FLAGS = {
    Outcome.ARRIVAL: "success",
    Outcome.COLLISION: "collision",
    Outcome.HUMAN_FAILURE: "human_failure",
    Outcome.OUT_OF_AREA: "out_of_area",
    Outcome.BATTERY_EMPTY: "battery_empty",
    Outcome.STEP_LIMIT: "timeout",
}
FLAGS = tuple(_FLAGS.values())
"""Every outcome's flag, in the order of ``Outcome``: success, collision, ..., timeout."""


def flags(outcome: Outcome | None) -> dict[str, bool]:
    """One flag per outcome, in ``FLAGS`` order; exactly one holds for an ended episode."""
    return {o.flag: o is outcome for o in Outcome}


# world-control event names, most decisive first
_PRIORITY: tuple[tuple[str, Outcome], ...] = (
    ("collision", Outcome.COLLISION),
    ("human_fail", Outcome.HUMAN_FAILURE),
    ("out_area", Outcome.OUT_OF_AREA),
    ("batt_empty", Outcome.BATTERY_EMPTY),
    ("arrival", Outcome.ARRIVAL),
)


def classify(events: Iterable[str]) -> Outcome | None:
    """The terminal outcome among one step's events, or None if the episode goes on."""
    names = set(events)
    for name, outcome in _PRIORITY:
        if name in names:
            return outcome
    return None
