"""Cycles and time at voltage (dea_bench.protocols.cyclic.counting): exact at a million cycles,
capped at the burst, summed over steps, and the in-band time against closed forms."""

from __future__ import annotations

import math

import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.drivers.hv_output import Wave
from dea_bench.protocols.cyclic.counting import HoldCount, RunCount, WaveCount, in_band_s


def test_a_million_cycles_count_exactly_on_the_virtual_clock():
    clock = VirtualClock()
    wave = Wave("SQU", 0.0, 3000.0, 10.0, duty=0.5, cycles=1_000_000)  # ideal edges: half of each cycle at peak
    count = WaveCount(wave, clock.now())
    seen = []
    for _ in range(100):  # 100 polls of 1000 s: 10^5 s of bench time
        clock.sleep(1000.0)
        seen.append(count.cycles_at(clock.now()))
    assert seen[0] == 10_000 and seen[-1] == 1_000_000
    assert seen == sorted(seen)  # never wraps (a 16-bit counter would at 65,536)
    assert count.time_at_voltage_s(clock.now()) == pytest.approx(0.5e5, rel=1e-9)
    clock.sleep(500.0)  # past the burst's end: nothing more counts
    assert count.cycles_at(clock.now()) == 1_000_000
    assert count.time_at_voltage_s(clock.now()) == pytest.approx(0.5e5, rel=1e-9)


def test_the_in_band_time_of_a_sine_and_a_slewed_square():
    sine = Wave("SIN", 0.0, 2000.0, 1.0)
    # 0.5 (1 - cos th) >= 0.95  <=>  cos th <= -0.9: a fraction 1 - acos(-0.9) / pi of the cycle.
    assert in_band_s(sine, 1.0) == pytest.approx(1.0 - math.acos(-0.9) / math.pi, abs=2e-4)
    square = Wave("SQU", 0.0, 2000.0, 1.0, slew_v_per_s=1e4)
    # the top from 0.19 s (1.9 kV) to 0.5 s, then the first 10 ms of the fall
    assert in_band_s(square, 1.0) == pytest.approx(0.5 - 0.19 + 0.01, abs=2e-4)


def test_a_partial_cycle_counts_its_own_part():
    wave = Wave("SQU", 0.0, 1000.0, 1.0, cycles=10)
    count = WaveCount(wave, 5.0)
    assert count.cycles_at(7.25) == 2
    assert count.time_at_voltage_s(7.25) == pytest.approx(2 * 0.5 + 0.25, abs=1e-3)


def test_the_run_totals_over_a_wave_and_a_hold():
    total = RunCount()
    total.start(WaveCount(Wave("SQU", 0.0, 1000.0, 2.0, cycles=4), 0.0))
    total.close(2.0)
    total.start(HoldCount(1000.0, 10.0))
    assert total.totals(15.0) == (4, pytest.approx(4 * 0.25 + 5.0, abs=1e-3))
    total.close(20.0)
    assert total.totals(99.0) == (4, pytest.approx(1.0 + 10.0, abs=1e-3))
