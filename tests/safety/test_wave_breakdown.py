"""A breakdown in any phase of a wave is seen and the HV off within one watchdog period.

Injected on a square's rising edge, at its top, on its falling edge (0.1, 1 and 10 Hz) and
during a DC hold, through the cyclic loop on the simulated bench (virtual clock), with the
runner benchmark's own function (`dea_bench.benchmarks.wave_latency`)."""

from __future__ import annotations

import pytest

from dea_bench.benchmarks.wave_latency import FREQUENCIES_HZ, PHASES, one_latency

pytestmark = pytest.mark.e2e  # whole dry runs (conftest.py: MARKERS)
WATCHDOG_PERIOD_S = 1 / 200


@pytest.mark.parametrize("phase", PHASES)
@pytest.mark.parametrize("frequency_hz", FREQUENCIES_HZ)
def test_a_breakdown_in_a_wave_is_off_within_one_watchdog_period(tmp_path, frequency_hz, phase):
    figures = one_latency("wave", frequency_hz, phase, tmp_path)
    assert figures["reason"] == "breakdown" and figures["seen_by"] == "watchdog"
    assert 0.0 <= figures["fault_to_off_bench_s"] <= WATCHDOG_PERIOD_S + 1e-9


def test_a_breakdown_in_a_hold_is_off_within_one_watchdog_period(tmp_path):
    figures = one_latency("hold", None, "hold", tmp_path)
    assert figures["reason"] == "breakdown"
    assert figures["fault_to_off_bench_s"] <= WATCHDOG_PERIOD_S + 1e-9
