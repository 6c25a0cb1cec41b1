"""One breakdown signature for the step loop's poll and the watchdog (`dea_bench.safety.signature`).

The poll judges the monitors with the watchdog's own `judge`, against the same expected
output (`OutputTrajectory`: the setpoint reached at the amplifier's slew rate), so the two
cannot disagree on a reading: a monitor still slewing up after a setpoint change is not a
collapse for either, and an overvoltage is one for both.
"""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import SafetyAbort
from dea_bench.safety.guard import BenchGuard, Ramp
from dea_bench.safety.settings import RunSafety
from dea_bench.safety.signature import OutputTrajectory, SignatureLimits, judge

SLEW_V_PER_S = 1000.0


class Amplifier:
    def __init__(self) -> None:
        self.setpoint_v = 0.0
        self.enabled = False
        self.settings = SimpleNamespace(slew_rate_v_per_s=SLEW_V_PER_S, hv_off_threshold_v=50.0)
        self.monitors: tuple[float | None, float | None] = (0.0, 0.0)

    def measured_monitors(self) -> tuple[float | None, float | None]:
        return self.monitors

    def set_voltage_v(self, voltage_v: float) -> None:
        self.setpoint_v = voltage_v

    def enable(self) -> None:
        self.enabled = True

    def disable(self) -> None:
        self.enabled = False


class Off:
    verified = True

    def event(self) -> dict[str, Any]:
        return {}

    def summary(self) -> str:
        return "off"


def guard() -> tuple[BenchGuard, Amplifier, VirtualClock]:
    clock = VirtualClock()
    amplifier = Amplifier()
    bench = SimpleNamespace(amplifier=amplifier, config=None, remove_hv=Off, open_watchdog=None)
    recorder = SimpleNamespace(event=lambda *a, **k: None, update=lambda **k: None)
    safety = RunSafety(current_limit=10e-6)
    ramp = Ramp(1000.0, 1e6)
    g = BenchGuard(bench, clock, recorder, threading.Event(), safety, ramp)  # type: ignore[arg-type]
    return g, amplifier, clock


def test_the_poll_expects_the_slewed_output_not_the_setpoint() -> None:
    g, amplifier, clock = guard()
    g.enable()
    g._expect(0.0)
    amplifier.set_voltage_v(2000.0)
    g._expect(2000.0)  # at 1 kV/s the output reaches 2 kV in 2 s
    clock.sleep(0.5)
    amplifier.monitors = (500.0, 0.0)  # on the way up: 0.5 s x 1 kV/s
    g.poll()  # not a collapse: the expected output is 500 V, not the 2 kV setpoint
    clock.sleep(2.0)
    amplifier.monitors = (500.0, 0.0)  # stuck at 500 V where 2 kV is due: a collapse
    with pytest.raises(SafetyAbort) as caught:
        g.poll()
    assert caught.value.reason == "breakdown" and "where the output should be 2000 V" in caught.value.detail


def test_the_poll_sees_an_overvoltage_as_the_watchdog_does() -> None:
    g, amplifier, clock = guard()
    g.enable()
    amplifier.set_voltage_v(1000.0)
    g._expect(1000.0)
    clock.sleep(5.0)
    amplifier.monitors = (2000.0, 0.0)
    limits = g.signature_limits()
    expected = judge(1000.0, g.output.at(clock.now()), 2000.0, 0.0, limits)
    assert expected is not None and expected[0] == "overvoltage"
    with pytest.raises(SafetyAbort) as caught:
        g.poll()
    assert (caught.value.reason, caught.value.detail) == expected


@pytest.mark.parametrize(
    ("monitor_v", "current_a", "reason"),
    [(1000.0, 20e-6, "breakdown"), (100.0, 0.0, "breakdown"), (3000.0, 0.0, "overvoltage"), (1000.0, 1e-6, None)],
)
def test_poll_and_watchdog_give_one_verdict(monitor_v: float, current_a: float, reason: str | None) -> None:
    limits = SignatureLimits(10e-6, 0.5, 200.0, 0.2, SLEW_V_PER_S)
    watchdog = judge(1000.0, 1000.0, monitor_v, current_a, limits, "the watchdog")
    poll = judge(1000.0, 1000.0, monitor_v, current_a, limits)
    assert (watchdog and watchdog[0]) == (poll and poll[0]) == reason


def test_an_infinite_slew_reaches_the_setpoint_after_any_time() -> None:
    output = OutputTrajectory(float("inf"))
    output.set(1000.0, 1.0, from_v=0.0)
    assert output.at(1.0) == 0.0 and output.at(1.0 + 1e-9) == 1000.0
