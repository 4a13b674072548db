"""The stopping rule: step and episode budgets, and the plateau of the training success."""

from __future__ import annotations

import pytest

from agents.learn.stopping import EPISODES, PLATEAU, STEPS, StopRule


def _run(rule: StopRule, rates: list[float], episodes_per_window: int = 100) -> str | None:
    """Feed windows of episodes with the given success rates; the reason training stops."""
    w = rule.window_steps
    for k, rate in enumerate(rates):
        for i in range(episodes_per_window):
            step = k * w + (i + 1) * w // episodes_per_window
            rule.add(step, int((i + 1) * rate) > int(i * rate))  # spread evenly
            reason = rule.reason(step)
            if reason is not None:
                return reason
    return None


def test_budgets_stop_first() -> None:
    assert StopRule(1000).reason(999) is None and StopRule(1000).reason(1000) == STEPS
    rule = StopRule(10**6, max_episodes=3)
    for step in (100, 200):
        rule.add(step, False)
    assert rule.reason(200) is None
    rule.add(300, True)
    assert rule.reason(300) == EPISODES


def test_a_rising_run_goes_on_and_a_flat_one_stops_at_its_plateau() -> None:
    rising = StopRule(10**7, window_steps=1000, min_steps=3000)
    assert _run(rising, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]) is None
    flat = StopRule(10**7, window_steps=1000, min_steps=3000)
    assert _run(flat, [0.0, 0.3, 0.6, 0.8, 0.81, 0.82]) == PLATEAU
    # checked once a window: at 5000 the last window (0.82) gained 1 point on 0.81
    assert flat.ends[-1] == 5000 and flat.plateau_at == 5000
    assert flat.gain(5000) == pytest.approx(0.01)


def test_no_plateau_before_min_steps_so_a_late_starter_is_not_cut() -> None:
    late = StopRule(10**7, window_steps=1000, min_steps=3000)
    assert _run(late, [0.0, 0.0, 0.05, 0.3, 0.6]) is None
    assert late.gain(2000) is None and late.gain(3000) == pytest.approx(0.05)
    assert late.checked == 5 and late.plateau_at is None


def test_the_rule_resumes_from_its_state() -> None:
    a = StopRule(10**7, window_steps=1000)
    _run(a, [0.2, 0.5])
    b = StopRule(10**7, window_steps=1000)
    b.load_state_dict(a.state_dict())
    assert b.ends == a.ends and b.gain(2000) == a.gain(2000) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="max_steps"):
        StopRule(0)
