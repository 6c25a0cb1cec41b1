"""The safety watchdog: samples the HV monitors at a fixed rate while HV can be on, and trips.

The step loop polls the monitors only between its own actions (a ramp increment, a poll
interval of a dwell), and not at all while it grabs frames, measures them or writes the
record. The watchdog does not wait for it. From the HV enable until the HV is off, it
reads the current and voltage monitors through sessions of its own (a second meter
session, a second generator session: `WatchdogSessions`) every `1 / rate_hz` s of bench
time, and on a breakdown signature switches the generator's output off and its level to
0 at once, through its own generator session (the interlock if that fails), then holds
the `Trip` for the run to read and abort on. The signatures are the step loop's poll's
(`dea_bench.safety.signature`), against the same expected output (`OutputTrajectory`,
shared with the guard).

A watchdog whose meter session times out, fails three times in a row, or whose thread
dies or stalls is `watchdog_lost`: it tries its own HV off, and the run aborts.

Two drivers, one sampler: on a `VirtualClock` the clock calls the sampler at every
period of bench time that passes (`VirtualClock.every`; the simulated plant is already
integrated to that time), so a fault during a ramp, a dwell or a camera grab (the
simulated camera lets its frame interval pass) is seen within one period; on a real
clock a daemon thread samples on the period's grid, counting the samples it misses.
Every sample goes to monitor.csv (`MonitorLog`).
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

from dea_bench.core.clock import Clock
from dea_bench.core.errors import InstrumentError, InstrumentTimeout
from dea_bench.drivers.hv_output import Wave
from dea_bench.safety.signature import OutputTrajectory, SignatureLimits, judge

log = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 200.0
# Unreadable samples in a row after which the watchdog counts itself lost (a garbled
# reply is one bad sample; three are 15 ms blind at 200 Hz).
MAX_BAD_SAMPLES = 3
# monitor.csv is synced once its oldest unsynced sample is this old (bench or wall time).
SYNC_EVERY_S = 1.0
# How long the run waits for a stuck watchdog's sessions before it declares it lost without them.
LOSE_WAIT_S = 0.5
# How often (bench time) the watchdog asks its HV-off sessions whether they still answer
# (`WatchdogSessions.check_trip_path`, when the sessions have one): a trip path that died
# silently (its ResourceManager closed) is a lost watchdog, not found at the trip (issue 27).
TRIP_PATH_CHECK_S = 1.0
MONITOR_COLUMNS = ("time_s", "voltage_set_v", "voltage_monitor_v", "current_a")


class WatchdogSessions(Protocol):
    """The watchdog's own instrument sessions (never shared with the step loop's)."""

    timeout_s: float  # the longest one read may take before it times out, s (wall)

    def read(self) -> tuple[float | None, float | None]:
        """Read (voltage monitor V, current A) in one go; None for a monitor not fitted."""
        ...

    def trip(self) -> str:
        """Switch the HV off at once (output off, level 0) and read it back; return what
        read back off, or raise InstrumentError."""
        ...

    def describe(self) -> dict[str, Any]:
        """What the sessions are (addresses, channels), for the record."""
        ...

    def close(self) -> None:
        """Close every session."""
        ...


class Sample(NamedTuple):
    """One watchdog sample: bench time (s), setpoint (V), voltage monitor (V), current (A).

    A named tuple: 200 of them a second, and a frozen dataclass costs 5x to build."""

    time_s: float
    setpoint_v: float
    monitor_v: float | None
    current_a: float | None


@dataclass(frozen=True)
class Trip:
    """Why and when the watchdog switched the HV off, and whether its own HV off read back off."""

    reason: str  # "breakdown", "overvoltage", "watchdog_lost" or "record_lost" (monitor.csv)
    detail: str
    time_s: float
    output_off: bool
    how: str  # what read back off, or why nothing did

    def event(self) -> dict[str, Any]:
        """The abort event's watchdog fields."""
        return {
            "source": "watchdog",
            "trip_time_s": self.time_s,
            "watchdog_output_off": self.output_off,
            "watchdog_hv_off": self.how,
        }


class MonitorLog:
    """monitor.csv: every watchdog sample, appended and fsync'ed in blocks of at most SYNC_EVERY_S.

    A block is written and flushed by the sampler (the operating system has it at once, so
    a crashed run keeps it) and fsync'ed by a thread of the log's own (the disk's 1-2 ms
    is not the sampler's); `sync(wait=True)` (a trip, the close) fsyncs before it returns.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        new = not self.path.exists()
        self._handle = open(self.path, "a", encoding="utf-8", newline="")
        self._fsync_due = threading.Event()
        self._fsync_lock = threading.Lock()  # one fsync at a time, none after the close
        self._fsyncer: threading.Thread | None = None
        self._samples: list[Sample] = []  # kept since the last block was written
        self._oldest_s: float | None = None  # bench time of the oldest unsynced sample
        self._oldest_wall_s = 0.0
        self.rows = 0
        self.failure: str | None = None  # the first write that failed (a full disk): nothing more is written
        if new:
            try:
                self._handle.write(",".join(MONITOR_COLUMNS) + "\n")
            except OSError as exc:
                self._failed(exc)
            self.sync(wait=True)

    def _failed(self, exc: OSError) -> None:
        if self.failure is None:
            self.failure = f"{self.path.name}: write failed ({exc.strerror or exc})"
            log.error("watchdog: %s", self.failure)

    def add(self, sample: Sample) -> None:
        """Keep one sample; write and sync the block once its oldest sample is SYNC_EVERY_S old."""
        self._samples.append(sample)  # formatted when the block is written: one pass, not 200
        self.rows += 1
        if self._oldest_s is None:
            self._oldest_s, self._oldest_wall_s = sample.time_s, time.monotonic()
        elif sample.time_s - self._oldest_s >= SYNC_EVERY_S or time.monotonic() - self._oldest_wall_s >= SYNC_EVERY_S:
            self.sync()

    def sync(self, wait: bool = False) -> None:
        """Write what is kept and flush it; fsync it now with `wait`, else on the log's thread.

        Never raises for a failed write: `failure` says what failed (the watchdog trips on it)."""
        try:
            self._sync(wait)
        except OSError as exc:
            self._failed(exc)

    def _sync(self, wait: bool) -> None:
        if self.failure is not None or self._handle.closed:
            self._samples = []
            return
        if self._samples:
            self._handle.writelines(
                f"{t!r},{v!r},{'' if m is None or not -math.inf < m < math.inf else repr(float(m))},"
                f"{'' if a is None or not -math.inf < a < math.inf else repr(float(a))}\n"
                for t, v, m, a in self._samples  # an empty cell for a missing or non-finite value
            )
            self._samples = []
        self._handle.flush()
        self._oldest_s = None
        if wait:
            self._fsync()
            return
        if self._fsyncer is None:
            self._fsyncer = threading.Thread(target=self._fsync_loop, name="monitor-fsync", daemon=True)
            self._fsyncer.start()
        self._fsync_due.set()

    def _fsync(self) -> None:
        with self._fsync_lock:
            if not self._handle.closed:
                try:
                    os.fsync(self._handle.fileno())
                except OSError as exc:
                    self._failed(exc)

    def _fsync_loop(self) -> None:
        while True:
            self._fsync_due.wait()
            self._fsync_due.clear()
            if self._handle.closed:
                return
            self._fsync()

    def close(self) -> None:
        """Sync (waiting for the disk) and close; idempotent."""
        if not self._handle.closed:
            self.sync(wait=True)
            with self._fsync_lock:
                try:
                    self._handle.close()
                except OSError as exc:  # its last flush failed
                    self._failed(exc)
            self._fsync_due.set()  # the thread sees the close and ends
            if self._fsyncer is not None:
                self._fsyncer.join(timeout=5.0)


class Watchdog:
    """Samples `sessions` every 1/`rate_hz` s of bench time between `start` and `stop` (or
    release), trips on a breakdown signature; see the module docstring."""

    def __init__(
        self,
        sessions: WatchdogSessions,
        clock: Clock,
        limits: SignatureLimits,
        rate_hz: float = DEFAULT_RATE_HZ,
        monitor_log: MonitorLog | None = None,
        output: OutputTrajectory | None = None,
    ) -> None:
        """`output`: the expected output to judge against, shared with the guard (default: its own)."""
        if not (0.0 < rate_hz < math.inf):
            raise ValueError(f"watchdog rate_hz must be > 0 and finite, got {rate_hz!r}")
        self.sessions = sessions
        self.clock = clock
        self.limits = limits
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.monitor_log = monitor_log
        self._state = threading.Lock()  # the trajectory, the trip and the counters
        self._io = threading.Lock()  # the sessions: one sample (or trip) at a time
        self.output = output if output is not None else OutputTrajectory(limits.slew_rate_v_per_s)
        self._trip: Trip | None = None
        self._last: Sample | None = None  # the last good sample, for the step loop's polls
        self._bad_samples = 0
        self._trip_path_checked_s: float | None = None  # bench time its HV-off sessions last answered
        self._release_below_v: float | None = None
        self._running = False
        self._cancel_ticks: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.mode = ""  # how it samples: in bench time (virtual clock) or in a thread
        self.last_sample_s = -math.inf
        self.samples = 0
        self.missed = 0
        # Sampling spans: (first, last) sample time of the span under way; the closed ones summed.
        self._span: tuple[float, float] | None = None
        self._spans_s = 0.0
        self._spans = 0
        self._span_samples = 0

    # ---- the run's side ------------------------------------------------------------------
    @property
    def running(self) -> bool:
        """True between `start` and `stop` (or the release's last sample)."""
        return self._running

    @property
    def tripped(self) -> Trip | None:
        """The trip, once the watchdog switched the HV off (breakdown, overvoltage, lost)."""
        with self._state:
            return self._trip

    def start(self, setpoint_v: float, wave: Wave | None = None) -> None:
        """Sample now, then every period: the HV is about to be enabled at `setpoint_v` (V),
        or with `wave` programmed (at rest at its low level until `wave_started`)."""
        now_s = self.clock.now()
        with self._state:
            if wave is None:
                self.output.set(setpoint_v, now_s, from_v=0.0)  # the output is off until now
            else:
                self.output.set_wave(wave, now_s, from_v=0.0)
            self._release_below_v = None
        if self._running:
            return
        self._running = True
        self._stop.clear()
        self.last_sample_s = now_s
        self.sample(now_s)  # the sessions answer before any HV is on, or the run aborts first
        if not self._running:  # lost at once
            return
        every = getattr(self.clock, "every", None)
        if callable(every):  # a virtual clock: sampled as bench time passes
            self.mode = "bench time (virtual clock)"
            self._cancel_ticks = every(self.period_s, self.sample)
        else:
            self.mode = "thread (real clock)"
            self._thread = threading.Thread(target=self._run_thread, name="hv-watchdog", daemon=True)
            self._thread.start()

    def expect(self, setpoint_v: float) -> None:
        """The setpoint is now `setpoint_v` (V): the output moves there at the slew rate."""
        now_s = self.clock.now()
        with self._state:
            self.output.set(setpoint_v, now_s)

    def expect_wave(self, wave: Wave, start_s: float | None = None) -> None:
        """The output is now `wave` (V): at rest at its low level until `start_s` (None: until
        `wave_started`), then following it."""
        now_s = self.clock.now()
        with self._state:
            self.output.set_wave(wave, now_s, start_s)

    def wave_started(self, start_s: float) -> None:
        """The wave's burst was triggered at bench time `start_s`."""
        with self._state:
            self.output.start_wave(start_s)

    def release(self, below_v: float) -> None:
        """HV switched off (setpoint 0): stop once a sample reads the monitor at or below `below_v`
        (V), at once without a voltage monitor."""
        self.expect(0.0)
        with self._state:
            self._release_below_v = below_v

    def stop(self) -> None:
        """Stop sampling (idempotent); monitor.csv is synced."""
        self._halt()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=self.sessions.timeout_s + 1.0)
        if self.monitor_log is not None and self._io.acquire(timeout=self.sessions.timeout_s + 1.0):
            try:
                self.monitor_log.sync(wait=True)
            finally:
                self._io.release()

    def _halt(self) -> None:
        """End the sampling span: no more ticks, the thread told to end."""
        self._running = False
        self._stop.set()
        cancel, self._cancel_ticks = self._cancel_ticks, None
        if cancel is not None:
            cancel()
        with self._state:
            if self._span is not None:
                self._spans_s += self._span[1] - self._span[0]
                self._spans += 1
                self._span = None

    def join(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` (wall) for the sampling thread to end; True when none runs."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
            return not thread.is_alive()
        return True

    def switch_off(self) -> str:
        """The watchdog's own HV off (its generator session, then its relay) asked by the run:
        the last path when the bench's own HV off was not verified. Return what read back off;
        InstrumentError when nothing did or its sessions are stuck in a call."""
        if not self._io.acquire(timeout=LOSE_WAIT_S):
            raise InstrumentError("the watchdog's sessions are stuck in a call")
        try:
            return self.sessions.trip()
        finally:
            self._io.release()

    def check(self) -> Trip | None:
        """Return the trip, if any; a thread that died or stalls counts as lost (HV off tried)."""
        trip = self.tripped
        if trip is not None or not self._running or self._thread is None:
            return trip
        now_s = self.clock.now()
        if not self._thread.is_alive():
            return self._lose(now_s, "its thread died")
        stall_s = self.sessions.timeout_s + 10.0 * self.period_s
        if now_s - self.last_sample_s > stall_s:
            return self._lose(now_s, f"no sample for {now_s - self.last_sample_s:.3f} s (stalled)")
        return None

    def latest(self, max_age_s: float) -> Sample | None:
        """Return the last sample if it is at most `max_age_s` of bench time old and the
        watchdog still samples (nothing tripped), else None: the step loop then reads the
        monitors itself."""
        with self._state:
            sample = self._last
            if sample is None or self._trip is not None or not self._running:
                return None
        return sample if self.clock.now() - sample.time_s <= max_age_s else None

    def stats(self) -> dict[str, Any]:
        """The record's figures: rate, samples, the time sampled and the rate achieved in it, misses, the trip."""
        with self._state:
            spans_s, spans, samples = self._spans_s, self._spans, self.samples
            if self._span is not None:  # the span under way
                spans_s += self._span[1] - self._span[0]
                spans += 1
            trip = self._trip
        return {
            "rate_hz": self.rate_hz,
            "samples": samples,
            "sampled_s": spans_s,
            # Each span of n samples covers n - 1 periods.
            "achieved_rate_hz": (samples - spans) / spans_s if spans_s > 0 else None,
            "missed": self.missed,
            "sampled_in": self.mode,
            "sessions": self.sessions.describe(),
            "trip": None if trip is None else dict(vars(trip)),
        }

    # ---- the sampler -----------------------------------------------------------------------
    def sample(self, t_s: float) -> None:
        """Take one sample at bench time `t_s`: read, log, judge, trip (nothing once stopped or
        released). Never raises an Exception."""
        if not self._running:
            return
        if not self._io.acquire(blocking=False):  # a sample already under way (another thread)
            with self._state:
                self.missed += 1
            return
        try:
            self._sample(t_s)
        finally:
            self._io.release()

    def _sample(self, t_s: float) -> None:
        try:
            monitor_v, current_a = self.sessions.read()
        except InstrumentTimeout as exc:
            self._lose_locked(t_s, f"its meter session timed out ({exc})")
            return
        except InstrumentError as exc:
            with self._state:
                self._bad_samples += 1
                bad = self._bad_samples
            if bad >= MAX_BAD_SAMPLES:
                self._lose_locked(t_s, f"{bad} unreadable samples in a row (last: {exc})")
            return
        except Exception as exc:  # a bug in the watchdog is a lost watchdog, never a silent one
            log.exception("watchdog sample failed")
            self._lose_locked(t_s, f"its sample failed ({type(exc).__name__}: {exc})")
            return
        with self._state:
            self._bad_samples = 0
            window_s = self.limits.phase_window_s
            expected_v, expected_high_v = self.output.expected_range(t_s, window_s)
            charging_a = self.output.charging_a(t_s, window_s)
            in_wave = self.output.wave is not None
            sample = Sample(t_s, self.output.setpoint_v, monitor_v, current_a)
            self.samples += 1
            self._last = sample
            self._span = (t_s, t_s) if self._span is None else (self._span[0], t_s)
            self.last_sample_s = t_s
            already = self._trip is not None
            release_v = self._release_below_v
        if self.monitor_log is not None:
            self.monitor_log.add(sample)
            if self.monitor_log.failure is not None and not already:
                # The record of what the HV did is being lost: HV off now, the run fails.
                self._trip_locked("record_lost", f"the watchdog's {self.monitor_log.failure}", t_s)
                return
        if not already:
            verdict = judge(
                sample.setpoint_v,
                expected_v,
                monitor_v,
                current_a,
                self.limits,
                "the watchdog",
                expected_high_v=expected_high_v if in_wave else None,
                charging_a=charging_a,
            )
            if verdict is not None:
                self._trip_locked(verdict[0], verdict[1], t_s)
                return
        if not already and not self._trip_path_answers(t_s):
            return
        if release_v is not None and (monitor_v is None or abs(monitor_v) <= release_v):
            self._halt()  # HV off and seen off: nothing left to watch until the next start

    def _trip_path_answers(self, t_s: float) -> bool:
        """Every TRIP_PATH_CHECK_S, ask the HV-off sessions whether they answer; lost if not."""
        check = getattr(self.sessions, "check_trip_path", None)
        last_s = self._trip_path_checked_s
        if check is None or (last_s is not None and t_s - last_s < TRIP_PATH_CHECK_S):
            return True
        try:
            check()
        except Exception as exc:  # a dead HV-off session: the run's own HV off must act now
            self._lose_locked(t_s, f"its HV-off session does not answer ({type(exc).__name__}: {exc})")
            return False
        self._trip_path_checked_s = t_s
        return True

    def _lose(self, t_s: float, why: str) -> Trip | None:
        """Declare the watchdog lost from the run's side (its thread died or stalls)."""
        if self._io.acquire(timeout=LOSE_WAIT_S):
            try:
                self._lose_locked(t_s, why)
            finally:
                self._io.release()
        else:  # its sessions are stuck in a call: the run's own HV off must do it
            with self._state:
                if self._trip is None:
                    how = "own HV off not tried (its sessions are stuck in a call)"
                    self._trip = Trip("watchdog_lost", f"the watchdog is lost: {why}", t_s, False, how)
            self._halt()
        return self.tripped

    def _lose_locked(self, t_s: float, why: str) -> None:
        self._trip_locked("watchdog_lost", f"the watchdog is lost: {why}", t_s)
        self._halt()

    def _trip_locked(self, reason: str, detail: str, t_s: float) -> None:
        """Switch the HV off through the watchdog's own sessions (the I/O lock held), keep the trip."""
        with self._state:
            if self._trip is not None:
                return
        try:
            how, off = self.sessions.trip(), True
        except Exception as exc:  # the run's own HV off (generator, interlock) follows
            how, off = f"own HV off failed: {type(exc).__name__}: {exc}", False
        with self._state:
            self.output.set(0.0, t_s)
            self._trip = Trip(reason, detail, t_s, off, how)
        (log.error if off else log.critical)("watchdog trip at %.4f s: %s; %s", t_s, detail, how)
        if self.monitor_log is not None:
            self.monitor_log.sync(wait=True)  # the fault's trace is on disk now, whatever follows

    def _run_thread(self) -> None:
        """The real-clock driver: sample on the period's grid until stopped; count misses."""
        origin_s = self.clock.now()
        k = 0
        while not self._stop.is_set():
            k += 1
            due_s = origin_s + k * self.period_s
            wait_s = due_s - self.clock.now()
            if wait_s < 0:  # behind: skip to the next grid point, counting what was missed
                skipped = math.floor(-wait_s / self.period_s) + 1
                with self._state:
                    self.missed += skipped
                k += skipped
                due_s = origin_s + k * self.period_s
                wait_s = due_s - self.clock.now()
            if self._stop.wait(max(wait_s, 0.0)):
                return
            self.sample(self.clock.now())
