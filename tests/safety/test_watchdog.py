"""The watchdog on its own: the breakdown signatures, its clock drivers, a lost watchdog, monitor.csv.

The sessions here are in-test doubles that read a scripted output; the tests on the
simulated bench (drivers, pyvisa, simulators) are in test_watchdog_bench.py.
"""

from __future__ import annotations

import csv
import math
import threading
from pathlib import Path

import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import InstrumentError, InstrumentTimeout
from dea_bench.safety import watchdog as watchdog_module
from dea_bench.safety.signature import SignatureLimits
from dea_bench.safety.signature import judge as judge_monitors
from dea_bench.safety.watchdog import MONITOR_COLUMNS, MonitorLog, Sample, Watchdog

LIMITS = SignatureLimits(
    current_limit_a=800e-6,
    monitor_collapse=0.5,
    monitor_check_above_v=200.0,
    monitor_over=0.2,
    slew_rate_v_per_s=1e4,
)


def judge(sample: Sample, expected_v: float, limits: SignatureLimits) -> tuple[str, str] | None:
    """The watchdog's verdict on one sample (the signature module's, seen by the watchdog)."""
    return judge_monitors(sample.setpoint_v, expected_v, sample.monitor_v, sample.current_a, limits, "the watchdog")


class Sessions:
    """Watchdog sessions reading `output(t)` (V) and `current(t)` (A) from the test's clock."""

    timeout_s = 0.2

    def __init__(self, clock: object, output: object = None, current: object = None) -> None:
        self.clock = clock
        self.output = output or (lambda t: 0.0)
        self.current = current or (lambda t: 1e-8)
        self.reads: list[float] = []
        self.trips: list[float] = []
        self.closed = False
        self.fail: BaseException | None = None  # raised by every read from now on

    def read(self) -> tuple[float | None, float | None]:
        now = self.clock.now()  # type: ignore[attr-defined]
        self.reads.append(now)
        if self.fail is not None:
            raise self.fail
        return self.output(now), self.current(now)  # type: ignore[operator]

    def trip(self) -> str:
        self.trips.append(self.clock.now())  # type: ignore[attr-defined]
        return "output reads off (test)"

    def describe(self) -> dict:
        return {"test": True}

    def close(self) -> None:
        self.closed = True


def sample(setpoint_v: float, monitor_v: float | None, current_a: float | None = 1e-8) -> Sample:
    return Sample(0.0, setpoint_v, monitor_v, current_a)


# ---- the signatures ----------------------------------------------------------------------
def test_the_current_limit_is_a_strict_upper_bound_and_nan_never_passes() -> None:
    limit = LIMITS.current_limit_a
    assert judge(sample(1000.0, 1000.0, limit), 1000.0, LIMITS) is None
    reason, detail = judge(sample(1000.0, 1000.0, math.nextafter(limit, 1.0)), 1000.0, LIMITS) or ("", "")
    assert reason == "breakdown" and detail.startswith("current ")
    assert judge(sample(1000.0, 1000.0, math.nan), 1000.0, LIMITS) is not None
    assert judge(sample(1000.0, math.nan), 1000.0, LIMITS) is not None


def test_a_collapse_is_judged_against_the_output_the_slew_rate_allows() -> None:
    # 0 -> 1 kV at 10 kV/s: 5 ms after the setpoint the output can only be at 50 V, so a
    # monitor at 50 V is no collapse; 200 ms later it must be near 1 kV.
    assert judge(sample(1000.0, 50.0), 50.0, LIMITS) is None
    collapse_below_v = (1 - LIMITS.monitor_collapse) * 1000.0
    assert judge(sample(1000.0, collapse_below_v), 1000.0, LIMITS) is None
    verdict = judge(sample(1000.0, collapse_below_v - 1.0), 1000.0, LIMITS)
    assert verdict is not None and verdict[0] == "breakdown" and "collapsed" in verdict[1]
    # Below monitor_check_above nothing is judged a collapse (a low output is all noise).
    assert judge(sample(150.0, 0.0), 150.0, LIMITS) is None


def test_a_monitor_far_above_the_setpoint_is_an_overvoltage() -> None:
    # The generator's 50 ohm / high-Z trap doubles the output: 2 kV for a 1 kV setpoint.
    verdict = judge(sample(1000.0, 2000.0), 1000.0, LIMITS)
    assert verdict is not None and verdict[0] == "overvoltage"
    high_v = (1 + LIMITS.monitor_over) * 1000.0 + LIMITS.monitor_check_above_v
    assert judge(sample(1000.0, high_v), 1000.0, LIMITS) is None
    # Slewing down from 3 kV to 0, the output is still high: not an overvoltage.
    assert judge(sample(0.0, 2900.0), 2950.0, LIMITS) is None


# ---- sampling on the virtual clock -----------------------------------------------------------
def test_on_the_virtual_clock_it_samples_every_period_of_bench_time_with_the_plant_brought_there() -> None:
    clock = VirtualClock(10.0)
    integrated_to: list[float] = []
    clock.add_listener(lambda t0, t1: integrated_to.append(t1))
    sessions = Sessions(clock, output=lambda t: integrated_to[-1] if integrated_to else 0.0)
    watchdog = Watchdog(sessions, clock, LIMITS, rate_hz=200.0)
    watchdog.start(0.0)
    clock.sleep(0.1)  # one long sleep, as a dwell's poll interval is
    clock.sleep(0.0123)
    watchdog.stop()
    expected = [10.0 + k * 0.005 for k in range(0, 23)]
    assert sessions.reads == pytest.approx(expected, abs=1e-12)
    # Every sample after the first saw the plant integrated exactly to its own time.
    assert all(r == pytest.approx(t, abs=1e-12) for r, t in zip(sessions.reads[1:], integrated_to))
    assert clock.now() == 10.0 + 0.1 + 0.0123  # the sleeps still end where they were asked to
    stats = watchdog.stats()
    assert stats["samples"] == 23 and stats["achieved_rate_hz"] == pytest.approx(200.0)
    clock.sleep(1.0)
    assert len(sessions.reads) == 23  # stopped: no more samples


def test_a_fault_trips_within_one_period_and_switches_the_hv_off() -> None:
    clock = VirtualClock()
    fault_s = 0.0371  # between two samples
    sessions = Sessions(clock, current=lambda t: 5e-3 if t >= fault_s else 1e-8)
    watchdog = Watchdog(sessions, clock, LIMITS, rate_hz=200.0)
    watchdog.start(0.0)
    clock.sleep(0.2)
    trip = watchdog.check()
    assert trip is not None and trip.reason == "breakdown" and trip.output_off
    assert sessions.trips == [trip.time_s]
    assert 0.0 <= trip.time_s - fault_s <= watchdog.period_s
    samples_after = len([t for t in sessions.reads if t > trip.time_s])
    assert samples_after > 0  # it goes on recording the trace after the trip
    assert len(sessions.trips) == 1  # a trip is latched: HV off once


def test_the_expected_output_follows_each_setpoint_at_the_slew_rate() -> None:
    clock = VirtualClock()
    slew = LIMITS.slew_rate_v_per_s
    target = {"v": 0.0, "since": 0.0, "from": 0.0}

    def output(t: float) -> float:  # an amplifier that slews exactly at the configured rate
        span = target["v"] - target["from"]
        moved = slew * (t - target["since"])
        return target["from"] + math.copysign(min(abs(span), moved), span)

    sessions = Sessions(clock, output=output)
    watchdog = Watchdog(sessions, clock, LIMITS, rate_hz=1000.0)
    watchdog.start(0.0)
    for setpoint_v in (1000.0, 3000.0, 500.0, 0.0):  # big jumps: the output lags for 100-250 ms
        target.update(v=setpoint_v, since=clock.now(), **{"from": output(clock.now())})
        watchdog.expect(setpoint_v)
        clock.sleep(0.5)
    watchdog.stop()
    assert watchdog.check() is None and len(sessions.reads) > 1900


# ---- a lost watchdog ---------------------------------------------------------------------------
def test_a_meter_session_that_times_out_is_a_lost_watchdog_that_switches_hv_off() -> None:
    clock = VirtualClock()
    sessions = Sessions(clock)
    watchdog = Watchdog(sessions, clock, LIMITS)
    watchdog.start(0.0)
    clock.sleep(0.02)
    sessions.fail = InstrumentTimeout("meter: no reply within 0.2 s")
    clock.sleep(0.02)
    trip = watchdog.check()
    assert trip is not None and trip.reason == "watchdog_lost" and "timed out" in trip.detail
    assert sessions.trips == [trip.time_s] and not watchdog.running
    reads = len(sessions.reads)
    clock.sleep(1.0)
    assert len(sessions.reads) == reads  # a lost watchdog samples no more


def test_unreadable_samples_are_tolerated_up_to_a_limit() -> None:
    clock = VirtualClock()
    sessions = Sessions(clock)
    watchdog = Watchdog(sessions, clock, LIMITS)
    watchdog.start(0.0)
    sessions.fail = InstrumentError("garbled reply")
    clock.sleep(watchdog.period_s * (watchdog_module.MAX_BAD_SAMPLES - 1))
    assert watchdog.check() is None
    clock.sleep(watchdog.period_s)
    trip = watchdog.check()
    assert trip is not None and trip.reason == "watchdog_lost" and "unreadable" in trip.detail


class Died(BaseException):
    """Escapes the watchdog's own error handling: its thread dies as on an unforeseen failure."""


class ManualClock:
    """A clock that is not a VirtualClock: the watchdog runs its thread; time moves when the test says."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(seconds, 0.0)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the death is the test
def test_a_watchdog_thread_that_dies_is_lost_and_switches_hv_off() -> None:
    clock = ManualClock()
    sessions = Sessions(clock)
    watchdog = Watchdog(sessions, clock, LIMITS)
    watchdog.start(0.0)  # its first sample is taken at once, then the thread samples
    sessions.fail = Died()
    clock.sleep(1.0)  # the thread is behind its grid: it samples at once, and dies
    assert watchdog.join(timeout_s=5.0)
    trip = watchdog.check()
    assert trip is not None and trip.reason == "watchdog_lost" and "thread died" in trip.detail
    assert trip.output_off and len(sessions.trips) == 1


def test_a_stalled_watchdog_thread_is_lost(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(watchdog_module, "LOSE_WAIT_S", 0.01)
    clock = ManualClock()
    entered, released = threading.Event(), threading.Event()

    class Stuck(Sessions):
        def read(self) -> tuple[float | None, float | None]:
            if self.reads:  # the thread's first read does not return until the test ends
                entered.set()
                released.wait(5.0)
            return super().read()

    sessions = Stuck(clock)
    watchdog = Watchdog(sessions, clock, LIMITS)
    try:
        watchdog.start(0.0)
        assert entered.wait(5.0)  # the thread is stuck in its read
        clock.sleep(sessions.timeout_s + 11 * watchdog.period_s)
        trip = watchdog.check()
        assert trip is not None and trip.reason == "watchdog_lost" and "stalled" in trip.detail
        assert not trip.output_off  # its sessions are stuck: the run's own HV off must act
    finally:
        released.set()
        watchdog.stop()


# ---- monitor.csv -----------------------------------------------------------------------------
def test_monitor_csv_is_synced_in_blocks_of_at_most_one_second(tmp_path: Path) -> None:
    path = tmp_path / "monitor.csv"
    monitor_log = MonitorLog(path)
    assert path.read_text().splitlines() == [",".join(MONITOR_COLUMNS)]
    for k in range(100):  # 0 .. 0.99 s: one block, not yet on disk
        monitor_log.add(Sample(k * 0.01, 100.0, 99.5, 1e-8))
    assert len(path.read_text().splitlines()) == 1
    monitor_log.add(Sample(1.0, 100.0, None, 2e-8))  # the block's oldest sample is now 1 s old
    rows = list(csv.DictReader(path.open()))
    assert len(rows) == 101 and rows[-1]["voltage_monitor_v"] == "" and float(rows[-1]["current_a"]) == 2e-8
    monitor_log.add(Sample(1.01, 0.0, 0.0, 0.0))
    monitor_log.close()
    assert len(list(csv.DictReader(path.open()))) == 102


def test_monitor_csv_is_synced_at_a_trip(tmp_path: Path) -> None:
    clock = VirtualClock()
    sessions = Sessions(clock, current=lambda t: 5e-3 if t >= 0.05 else 1e-8)
    monitor_log = MonitorLog(tmp_path / "monitor.csv")
    watchdog = Watchdog(sessions, clock, LIMITS, monitor_log=monitor_log)
    watchdog.start(0.0)
    clock.sleep(0.1)
    trip = watchdog.check()
    assert trip is not None
    rows = list(csv.DictReader((tmp_path / "monitor.csv").open()))
    times = [float(r["time_s"]) for r in rows]
    assert trip.time_s in times and float(rows[times.index(trip.time_s)]["current_a"]) == 5e-3
    monitor_log.close()


def test_the_step_loop_may_take_the_last_sample_only_while_it_is_fresh_and_nothing_tripped() -> None:
    clock = VirtualClock()
    sessions = Sessions(clock, output=lambda t: 1000.0, current=lambda t: 5e-3 if t >= 0.05 else 2e-8)
    watchdog = Watchdog(sessions, clock, LIMITS, rate_hz=200.0)
    assert watchdog.latest(max_age_s=1.0) is None  # not started
    watchdog.start(1000.0)
    clock.sleep(0.0123)
    last = watchdog.latest(max_age_s=watchdog.period_s)
    assert last is not None and last.time_s == pytest.approx(0.010) and last.current_a == 2e-8
    assert watchdog.latest(max_age_s=0.001) is None  # 2.3 ms old: too old for this caller
    clock.sleep(0.1)  # the current goes over the limit at 0.05 s: tripped
    assert watchdog.tripped is not None and watchdog.latest(max_age_s=1.0) is None


def test_monitor_csv_blocks_are_fsynced_off_the_sampler_and_at_the_close(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    synced: list[str] = []
    off_thread = threading.Event()
    real_fsync = watchdog_module.os.fsync

    def fsync(fd: int) -> None:
        synced.append(threading.current_thread().name)
        if threading.current_thread() is not threading.main_thread():
            off_thread.set()
        real_fsync(fd)

    monkeypatch.setattr(watchdog_module.os, "fsync", fsync)
    monitor_log = MonitorLog(tmp_path / "monitor.csv")
    assert synced == ["MainThread"]  # the header: at once
    for k in range(101):
        monitor_log.add(Sample(k * 0.01, 100.0, 99.5, 1e-8))  # the block is due at 1 s
    assert len((tmp_path / "monitor.csv").read_text().splitlines()) == 102  # written and flushed at once
    assert off_thread.wait(timeout=5.0) and "monitor-fsync" in synced  # the disk's wait is not the sampler's
    monitor_log.add(Sample(1.01, 0.0, 0.0, 0.0))
    monitor_log.close()
    assert synced[-1] == "MainThread"  # the close waits for the disk
    assert len((tmp_path / "monitor.csv").read_text().splitlines()) == 103
