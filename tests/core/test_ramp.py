"""ramp_points: equal steps no larger than the maximum, ending exactly on the target."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dea_bench.core.ramp import ramp_points

volts = st.floats(min_value=0.0, max_value=5000.0, allow_nan=False)


@given(volts, volts, st.floats(min_value=1.0, max_value=2000.0))
def test_steps_are_bounded_monotonic_and_end_on_target(start_v: float, target_v: float, max_step_v: float) -> None:
    points = ramp_points(start_v, target_v, max_step_v)
    if start_v == target_v:
        assert points == []
        return
    assert points[-1] == target_v
    previous = start_v
    direction = math.copysign(1.0, target_v - start_v)
    for point in points:
        step = point - previous
        assert step * direction > 0  # never backwards, never a repeated point
        assert abs(step) <= max_step_v * (1 + 1e-9)
        previous = point
    # The fewest equal steps that respect the maximum.
    assert len(points) == max(1, math.ceil(abs(target_v - start_v) / max_step_v - 1e-9))


def test_down_ramp_mirrors_up_ramp() -> None:
    up = ramp_points(0.0, 1000.0, 300.0)
    down = ramp_points(1000.0, 0.0, 300.0)
    assert [1000.0 - v for v in up] == pytest.approx(down)
    assert len(up) == 4


@pytest.mark.parametrize(
    "args",
    [(math.nan, 1.0, 1.0), (0.0, math.inf, 1.0), (0.0, 1.0, 0.0), (0.0, 1.0, -5.0), (0.0, 1.0, math.nan)],
)
def test_bad_inputs_are_refused(args: tuple[float, float, float]) -> None:
    with pytest.raises(ValueError):
        ramp_points(*args)
