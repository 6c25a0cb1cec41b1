"""HV off is verified, not assumed: `dea_bench.safety.hv_off.remove_hv` with in-memory instruments.

The amplifier below discharges at a finite rate once its input is off or its interlock
opens, like the real one; the generator and the interlock can be told to ignore
commands or not to answer, the way a hung instrument does.
"""

from __future__ import annotations

import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import InstrumentTimeout
from dea_bench.safety.hv_off import remove_hv

SLEW_V_PER_S = 1.0e4


class Hv:
    """The true HV output: follows the generator's output and the interlock, at a finite slew."""

    def __init__(self, clock: VirtualClock, volts: float = 1500.0) -> None:
        self.clock = clock
        self.output_on = True
        self.interlock_closed = True
        self.volts = volts
        self.driven_v = volts
        clock.add_listener(self._advance)

    def _advance(self, t_from: float, t_to: float) -> None:
        target = self.driven_v if (self.output_on and self.interlock_closed) else 0.0
        step = SLEW_V_PER_S * (t_to - t_from)
        self.volts = target if abs(self.volts - target) <= step else self.volts - step


class Generator:
    def __init__(self, hv: Hv, *, ignores_commands: bool = False, answers: bool = True, lies: bool = False) -> None:
        self.hv, self.ignores_commands, self.answers, self.lies = hv, ignores_commands, answers, lies

    def output_enabled(self) -> bool:
        if not self.answers:
            raise InstrumentTimeout("function generator: no reply to 'OUTPut1:STATe?' within 0.2 s")
        return False if self.lies else self.hv.output_on


class Amplifier:
    off_path = "generator"

    def __init__(self, hv: Hv, generator: Generator, *, monitor: str = "ok") -> None:
        self.hv, self.generator, self.monitor = hv, generator, monitor
        self.monitor_reads = 0

    def output_reads_off(self) -> bool:
        return not self.generator.output_enabled()

    def make_safe(self) -> None:
        if not self.generator.ignores_commands:
            self.hv.output_on = False

    def measured_voltage_v(self) -> float | None:
        self.monitor_reads += 1
        if self.monitor == "none":
            return None
        if self.monitor == "dead":
            raise InstrumentTimeout("meter: no reply to 'MEASure:VOLTage:DC? (@101)' within 0.2 s")
        return self.hv.volts


class Interlock:
    def __init__(self, hv: Hv, *, answers: bool = True) -> None:
        self.hv, self.answers = hv, answers
        self.opened = False

    def open(self) -> None:
        self.opened = True
        if self.answers:
            self.hv.interlock_closed = False

    def is_open(self) -> bool:
        if not self.answers:
            raise InstrumentTimeout("interlock: no reply to 'ROUTe:CLOSe? (@201)' within 0.2 s")
        return not self.hv.interlock_closed


def _setup(**generator: bool) -> tuple[VirtualClock, Hv, Amplifier]:
    clock = VirtualClock()
    hv = Hv(clock)
    return clock, hv, Amplifier(hv, Generator(hv, **generator))


def test_the_generator_path_is_verified_by_its_read_back_and_the_monitor() -> None:
    clock, hv, amplifier = _setup()
    result = remove_hv(amplifier, None, clock, threshold_v=30.0, timeout_s=2.0)
    assert result.verified and result.path == "generator"
    assert hv.volts <= 30.0 and result.monitor_v is not None and result.monitor_v <= 30.0
    # It waited for the discharge (1500 V at 10 kV/s is 0.15 s), not longer than needed.
    assert 0.14 <= result.elapsed_s <= 0.2
    assert "verified through the generator" in result.summary()


def test_a_generator_that_ignores_output_off_is_not_verified_without_an_interlock() -> None:
    clock, hv, amplifier = _setup(ignores_commands=True)
    result = remove_hv(amplifier, None, clock, threshold_v=30.0, timeout_s=2.0)
    assert not result.verified and result.path is None
    assert hv.volts == 1500.0  # the record must not say off: it is on
    assert result.elapsed_s == pytest.approx(2.0, abs=0.02)  # bounded by timeout_s
    assert "NOT verified" in result.summary() and "does NOT read off" in result.summary()


def test_a_generator_that_lies_is_caught_by_the_monitor() -> None:
    clock, hv, amplifier = _setup(ignores_commands=True, lies=True)  # reads off, drives on
    result = remove_hv(amplifier, None, clock, threshold_v=30.0, timeout_s=0.5)
    assert not result.verified
    assert "voltage monitor still 1500 V" in result.attempts[0].monitor


@pytest.mark.parametrize("generator", [{"ignores_commands": True}, {"ignores_commands": True, "answers": False}])
def test_the_interlock_removes_hv_when_the_generator_path_fails(generator: dict) -> None:
    clock, hv, amplifier = _setup(**generator)
    interlock = Interlock(hv)
    result = remove_hv(amplifier, interlock, clock, threshold_v=30.0, timeout_s=2.0)
    assert result.verified and result.path == "interlock"
    assert interlock.opened and hv.volts <= 30.0
    assert [a.path for a in result.attempts] == ["generator", "interlock"]
    assert not result.attempts[0].verified


def test_the_interlock_is_not_touched_when_the_generator_path_is_verified() -> None:
    clock, hv, amplifier = _setup()
    interlock = Interlock(hv)
    assert remove_hv(amplifier, interlock, clock, threshold_v=30.0, timeout_s=2.0).path == "generator"
    assert not interlock.opened


def test_no_path_verified_when_the_interlock_does_not_answer_either() -> None:
    clock, hv, amplifier = _setup(ignores_commands=True, answers=False)
    result = remove_hv(amplifier, Interlock(hv, answers=False), clock, threshold_v=30.0, timeout_s=1.0)
    assert not result.verified and hv.volts == 1500.0
    assert all("no read-back" in a.readback for a in result.attempts)
    assert result.event()["verified"] is False and len(result.event()["attempts"]) == 2


def test_an_unreadable_monitor_means_unverified_and_is_given_up_at_once() -> None:
    clock, hv, amplifier = _setup()
    amplifier.monitor = "dead"
    result = remove_hv(amplifier, None, clock, threshold_v=30.0, timeout_s=2.0)
    assert not result.verified
    assert "unreadable" in result.attempts[0].monitor
    assert amplifier.monitor_reads == 2  # two failed reads in a row, not 2 s of them


def test_without_a_voltage_monitor_the_read_back_alone_verifies_and_says_so() -> None:
    clock, hv, amplifier = _setup()
    amplifier.monitor = "none"
    result = remove_hv(amplifier, None, clock, threshold_v=30.0, timeout_s=2.0)
    assert result.verified and "read-back only" in result.attempts[0].monitor
