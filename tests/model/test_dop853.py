"""The float DOP853 against scipy's solve_ivp(method="DOP853"): the same method, step for step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dea_bench.model import dop853
from dea_bench.model import neo_hookean as nh
from dea_bench.model.ode_events import terminal_event


def _branch_problem(l0: float, phi2: float, water_frame: float = 0.0):
    """The branch's right-hand side, start, span, tolerances and events, as neo_hookean builds them."""
    frame = nh._frame(l0, phi2)
    y0 = nh._series_strains(l0 - 1.0, phi2, nh.START_FRACTION * frame)
    y0[3] /= frame
    small = min(1.0, 100.0 * (l0 - 1.0))
    atol = nh.ATOL * np.array([small, small, math.sqrt(small), small])
    count = [0]
    rhs = nh._rhs_factory(phi2, False, frame, count, None, 0, water_frame)
    return rhs, count, y0, (nh.START_FRACTION, nh.R_MAX / frame), atol, nh._events(phi2)


@pytest.mark.parametrize(
    ("l0", "phi2", "water_frame"),
    [(1.3, 0.2, 0.0), (1.05, 0.0, 0.0), (1.001, 0.0, 0.0), (1.2, 0.45, 0.0), (1.25, 0.1, 0.3)],
)
def test_a_branch_state_is_scipys_to_rounding_with_the_same_evaluations(
    l0: float, phi2: float, water_frame: float
) -> None:
    rhs, count, y0, span, atol, events = _branch_problem(l0, phi2, water_frame)
    sol = solve_ivp(rhs, span, y0, method="DOP853", rtol=nh.RTOL, atol=atol, events=events)
    scipy_count = count[0]
    count[0] = 0
    outcome = dop853.integrate(rhs, span[0], y0, span[1], rtol=nh.RTOL, atol=atol, events=events)
    assert sol.status == outcome.status == 1
    stopped_by = [k for k, times in enumerate(sol.t_events) if len(times)]
    assert stopped_by == [outcome.event]
    assert outcome.t == pytest.approx(sol.t_events[outcome.event][0], rel=1e-12)
    assert outcome.y == pytest.approx(sol.y_events[outcome.event][0], rel=1e-10, abs=1e-14)
    assert count[0] == scipy_count  # the same steps, the same rejections, the same event's stages


def test_the_first_of_several_events_stops_it_as_in_scipy() -> None:
    # y = (cos t, sin t): sin rises through 1/2 at pi/6, cos falls through 0 at pi/2, sin
    # falls through sqrt(1/2) at 3 pi/4; listed in another order than they come
    def rhs(t: float, y: list[float]) -> list[float]:
        return [-y[1], y[0]]

    sin_falls_late = terminal_event(lambda t, y: y[1] - math.sqrt(0.5), direction=-1.0)  # falls at 3 pi/4
    falling_cos = terminal_event(lambda t, y: y[0], direction=-1.0)  # falls at pi/2
    rising_sin = terminal_event(lambda t, y: y[1] - 0.5, direction=1.0)  # rises at pi/6
    events = [sin_falls_late, falling_cos, rising_sin]
    sol = solve_ivp(rhs, (0.0, 10.0), [1.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12, events=events)
    outcome = dop853.integrate(rhs, 0.0, [1.0, 0.0], 10.0, rtol=1e-10, atol=[1e-12, 1e-12], events=events)
    assert outcome.status == sol.status == 1
    assert outcome.event == 2 and len(sol.t_events[2]) == 1
    assert outcome.t == pytest.approx(math.pi / 6, rel=1e-10)
    assert outcome.t == pytest.approx(sol.t_events[2][0], rel=1e-13)
    # with the rising one left out, the cosine's zero at pi/2 is first
    outcome = dop853.integrate(rhs, 0.0, [1.0, 0.0], 10.0, rtol=1e-10, atol=[1e-12, 1e-12], events=events[:2])
    assert (outcome.event, outcome.t) == (1, pytest.approx(math.pi / 2, rel=1e-10))


def test_an_event_crossing_the_wrong_way_does_not_stop_it() -> None:
    def rhs(t: float, y: list[float]) -> list[float]:
        return [1.0]

    rising_only = terminal_event(lambda t, y: y[0] - 1.0, direction=1.0)
    falling_only = terminal_event(lambda t, y: y[0] - 1.0, direction=-1.0)
    assert dop853.integrate(rhs, 0.0, [0.0], 3.0, rtol=1e-10, atol=[1e-12], events=[rising_only]).t == pytest.approx(
        1.0
    )
    ended = dop853.integrate(rhs, 0.0, [0.0], 3.0, rtol=1e-10, atol=[1e-12], events=[falling_only])
    assert (ended.status, ended.event, ended.t) == (0, -1, 3.0)  # the end of the range, no event
    assert ended.y == pytest.approx([3.0])


def test_other_sizes_of_state_take_the_general_sum() -> None:
    # six states (the branch with its two quadratures) through the per-state sum
    rates = [-1.0, -0.5, 0.3, 2.0, -3.0, 0.1]

    def rhs(t: float, y: list[float]) -> list[float]:
        return [r * v for r, v in zip(rates, y, strict=True)]

    event = terminal_event(lambda t, y: y[3] - 5.0, direction=1.0)  # e^(2t) = 5
    y0 = [1.0] * 6
    sol = solve_ivp(rhs, (0.0, 5.0), y0, method="DOP853", rtol=1e-11, atol=1e-13, events=[event])
    outcome = dop853.integrate(rhs, 0.0, y0, 5.0, rtol=1e-11, atol=[1e-13] * 6, events=[event])
    assert outcome.t == pytest.approx(math.log(5.0) / 2.0, rel=1e-10)
    assert outcome.y == pytest.approx(sol.y_events[0][0], rel=1e-12)
    assert outcome.y == pytest.approx([math.exp(r * outcome.t) for r in rates], rel=1e-9)


def test_a_step_that_cannot_shrink_further_fails_instead_of_looping() -> None:
    # y' = 1/(1 - t) blows up at t = 1: the step falls below the spacing of t near 1
    def rhs(t: float, y: list[float]) -> list[float]:
        return [1.0 / (1.0 - t) if t < 1.0 else math.inf]

    never = terminal_event(lambda t, y: -1.0, direction=-1.0)
    outcome = dop853.integrate(rhs, 0.0, [0.0], 2.0, rtol=1e-10, atol=[1e-12], events=[never])
    sol = solve_ivp(rhs, (0.0, 2.0), [0.0], method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.status == -1
    assert outcome.status == -1 and outcome.t < 1.0


def test_the_branch_path_uses_it_and_agrees_with_the_dense_solution() -> None:
    for l0, phi2 in [(1.3, 0.2), (1.05, 0.0)]:
        searched = nh.integrate_branch(l0, phi2)
        profiled = nh.integrate_branch(l0, phi2, dense=True)
        assert searched is not None and profiled is not None
        assert searched.solution is None and profiled.solution is not None
        assert searched.pressure == pytest.approx(profiled.pressure, rel=1e-12)
        assert searched.apex == pytest.approx(profiled.apex, rel=1e-12)
        assert searched.clamp_stretch == pytest.approx(profiled.clamp_stretch, rel=1e-12)
