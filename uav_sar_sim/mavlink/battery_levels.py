"""Battery warning levels of the autopilot (PX4's BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR)."""

from __future__ import annotations

BATTERY_LOW = 0.15
BATTERY_CRITICAL = 0.07
BATTERY_EMERGENCY = 0.05
TEXTS = ("", "Low battery level!", "Critical battery level!", "Emergency battery level!")
"""The STATUSTEXT of each band."""


def battery_band(remaining: float) -> int:
    """0 fine, 1 low, 2 critical, 3 emergency, from the state of charge (0..1)."""
    if remaining <= BATTERY_EMERGENCY:
        return 3
    if remaining <= BATTERY_CRITICAL:
        return 2
    if remaining <= BATTERY_LOW:
        return 1
    return 0
