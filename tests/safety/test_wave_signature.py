"""The expected output of a wave, and the signatures judged against it (dea_bench.safety.signature).

The wave's closed forms are checked against their definitions (levels, phases, the slewed
square's edges, the rest outside a burst); the judge against a DC setpoint must read the
same as before waves existed, and in a wave it must flag a collapse at the top, an output
that does not come down, and a current over the limit plus the charging current, while a
low phase, an edge and the charging current itself pass.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.drivers.hv_output import Wave
from dea_bench.safety.signature import OutputTrajectory, SignatureLimits, judge

LIMITS = SignatureLimits(
    current_limit_a=10e-6, monitor_collapse=0.5, monitor_check_above_v=200.0, monitor_over=0.2, slew_rate_v_per_s=1e4
)


def test_a_sine_starts_and_ends_at_its_low_level_and_peaks_at_half_a_period():
    wave = Wave("SIN", 500.0, 2500.0, 2.0, cycles=3)
    t = np.array([0.0, 0.125, 0.25, 0.375, 0.5, 1.5, 1.6, -0.1])
    expected = [500.0, 1500.0, 2500.0, 1500.0, 500.0, 500.0, 500.0, 500.0]
    assert wave.level_v(t) == pytest.approx(expected, abs=1e-9)


def test_a_slewed_square_rises_and_falls_at_the_slew_rate_and_holds_its_levels():
    wave = Wave("SQU", 0.0, 2000.0, 1.0, duty=0.5, cycles=2, slew_v_per_s=1e4)  # edges take 0.2 s
    t = np.array([0.05, 0.2, 0.4, 0.55, 0.7, 0.9, 1.05])
    assert wave.level_v(t) == pytest.approx([500.0, 2000.0, 2000.0, 1500.0, 0.0, 0.0, 500.0])
    assert wave.max_slope_v_per_s() == 1e4


def test_a_triangle_and_a_sawtooth():
    triangle = Wave("RAMP", 0.0, 1000.0, 1.0, symmetry=0.5)
    assert triangle.level_v(np.array([0.25, 0.5, 0.75])) == pytest.approx([500.0, 1000.0, 500.0])
    assert triangle.max_slope_v_per_s() == pytest.approx(2000.0)  # 2 Vpp f
    sawtooth = Wave("RAMP", 0.0, 1000.0, 1.0, symmetry=1.0)
    assert sawtooth.level_v(np.array([0.5, 0.99])) == pytest.approx([500.0, 990.0])
    assert math.isinf(sawtooth.max_slope_v_per_s())  # its fall is a jump


def test_the_trajectory_rests_at_the_low_level_until_the_trigger():
    out = OutputTrajectory(1e4)
    wave = Wave("SQU", 300.0, 2300.0, 1.0, cycles=1, slew_v_per_s=1e4)
    out.set_wave(wave, 10.0, from_v=0.0)
    assert out.setpoint_v == 2300.0
    assert out.at(10.01) == pytest.approx(100.0)  # slewing from 0 to the rest level
    assert out.at(10.5) == pytest.approx(300.0)
    out.start_wave(11.0)
    assert out.since_s == 11.0
    assert out.at(11.1) == pytest.approx(1300.0)
    assert out.expected_range(11.1, 0.005) == pytest.approx((1250.0, 1350.0))
    assert out.at(12.5) == pytest.approx(300.0)  # the burst is over


def test_a_dc_setpoint_judges_as_before():
    out = OutputTrajectory(1e4)
    out.set(2000.0, 0.0)
    low, high = out.expected_range(0.1, 0.005)
    assert low == high == pytest.approx(1000.0)
    assert judge(2000.0, low, 900.0, 1e-6, LIMITS) is None
    assert judge(2000.0, low, 400.0, 1e-6, LIMITS)[0] == "breakdown"
    assert judge(2000.0, low, 2700.0, 1e-6, LIMITS)[0] == "overvoltage"


def _wave_out(capacitance_f: float = 0.0) -> OutputTrajectory:
    out = OutputTrajectory(1e4)
    out.capacitance_f = capacitance_f
    out.set_wave(Wave("SQU", 0.0, 2000.0, 1.0, cycles=5, slew_v_per_s=1e4), 0.0, start_s=0.0)
    return out


@pytest.mark.parametrize(
    "t_s, monitor_v, current_a, reason",
    [
        (0.35, 2000.0, 1e-6, None),  # the top, as expected
        (0.35, 100.0, 1e-6, "breakdown"),  # collapsed at the top
        (0.8, 0.0, 1e-6, None),  # the low part
        (0.8, 2000.0, 1e-6, "output_stuck"),  # still high where the wave is low
        (0.35, 2700.0, 1e-6, "overvoltage"),  # far above the peak
        (0.1, 1000.0, 1e-6, None),  # on the rising edge
        (0.6, 1000.0, 1e-6, None),  # on the falling edge
        (0.6, 1000.0, 50e-6, "breakdown"),  # an arc on the falling edge
    ],
)
def test_the_judge_in_each_phase_of_a_square(t_s, monitor_v, current_a, reason):
    out = _wave_out()
    low, high = out.expected_range(t_s, LIMITS.phase_window_s)
    verdict = judge(2000.0, low, monitor_v, current_a, LIMITS, expected_high_v=high)
    assert (verdict[0] if verdict else None) == reason


def test_the_charging_current_is_expected_on_an_edge_and_not_at_the_top():
    out = _wave_out(capacitance_f=0.5e-9)  # 0.5 nF x 10 kV/s = 5 uA
    assert out.charging_a(0.1, LIMITS.phase_window_s) == pytest.approx(5e-6, rel=1e-6)
    assert out.charging_a(0.35, LIMITS.phase_window_s) == 0.0
    limits = SignatureLimits(4e-6, 0.5, 200.0, 0.2, 1e4)
    low, high = out.expected_range(0.1, 0.005)
    charging_a = out.charging_a(0.1, 0.005)
    assert judge(2000.0, low, 1000.0, 6e-6, limits, expected_high_v=high, charging_a=charging_a) is None
    assert judge(2000.0, low, 1000.0, 6e-6, limits, expected_high_v=high)[0] == "breakdown"
    assert judge(2000.0, low, 1000.0, 12e-6, limits, expected_high_v=high, charging_a=charging_a)[0] == "breakdown"
