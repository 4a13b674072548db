"""Step-response measurements of the closed loop (rise time, overshoot, settling, error)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from ..sim import Simulator
from ..state import Setpoint, VehicleState


@dataclass(frozen=True)
class StepResponse:
    """Classic metrics of one step from ``initial`` to ``target``."""

    initial: float
    target: float
    rise_time_s: float  # 10 % -> 90 % of the step
    overshoot_pct: float  # peak beyond the target, in % of the step
    settling_time_s: float  # last entry into the +-5 % band
    steady_error: float  # mean |error| over the last second

    def as_dict(self) -> dict[str, float]:
        return {k: round(v, 4) for k, v in asdict(self).items()}


def step_metrics(
    times: Sequence[float],
    values: Sequence[float],
    initial: float,
    target: float,
    band: float = 0.05,
) -> StepResponse:
    """Metrics of a recorded response; the step starts at ``times[0]``."""
    span = target - initial
    t0 = times[0]
    norm = [(v - initial) / span for v in values]
    t10 = next((t for t, n in zip(times, norm, strict=True) if n >= 0.1), float("nan"))
    t90 = next((t for t, n in zip(times, norm, strict=True) if n >= 0.9), float("nan"))
    peak = max(norm)
    settle = t0
    for t, n in zip(times, norm, strict=True):
        if abs(n - 1.0) > band:
            settle = t
    last = [abs(v - target) for t, v in zip(times, values, strict=True) if t >= times[-1] - 1.0]
    return StepResponse(
        initial=initial,
        target=target,
        rise_time_s=t90 - t10,
        overshoot_pct=max(0.0, (peak - 1.0) * 100.0),
        settling_time_s=settle - t0,
        steady_error=sum(last) / len(last),
    )


def record(
    sim: Simulator, setpoint: Setpoint, seconds: float, read: Callable[[VehicleState], float]
) -> tuple[list[float], list[float]]:
    """Hold ``setpoint`` for ``seconds`` and record ``read(state)`` every control period."""
    sim.set_setpoint(setpoint)
    t0 = sim.time_s
    times, values = [], []
    while sim.time_s - t0 < seconds - 1e-9:
        st = sim.step()
        times.append(st.time_s - t0)
        values.append(read(st))
    return times, values
