"""Voltage ramps as pure data: the points between a known setpoint and a target."""

from __future__ import annotations

import math


def ramp_points(start_v: float, target_v: float, max_step_v: float) -> list[float]:
    """Return the setpoints in V from `start_v` (excluded) to `target_v` (included).

    Points are equally spaced, no step larger than `max_step_v` (V, > 0); an empty list
    when start and target are equal. The start must be a known value (the amplifier's
    setpoint or read-back): a ramp from an unknown start would be a jump.

    >>> ramp_points(0.0, 100.0, 40.0)
    [33.333333333333336, 66.66666666666667, 100.0]
    """
    for name, value in (("start_v", start_v), ("target_v", target_v)):
        if not (-math.inf < value < math.inf):
            raise ValueError(f"{name} must be a finite voltage, got {value!r}")
    if not (0.0 < max_step_v < math.inf):
        raise ValueError(f"max_step_v must be > 0 and finite, got {max_step_v!r}")
    span_v = target_v - start_v
    if span_v == 0.0:
        return []
    count = max(1, math.ceil(abs(span_v) / max_step_v - 1e-9))
    # The last point is the target itself, not start + count*step with rounding error.
    return [start_v + span_v * i / count for i in range(1, count)] + [float(target_v)]
