"""The bench guard: the one owner of HV state and run-time safety for a run.

A step loop (the balloon sweep in `dea_bench.protocols.balloon.loop`, the uniaxial study in
`dea_bench.protocols.uniaxial.loop`) says *what* to do; the guard does everything that touches
the HV or decides to stop:

- HV on and off (`enable`, `disable`), rate-limited ramps (`ramp_to`, polled between
  increments), waits that poll (`wait`);
- the safety poll (`poll`): the stop request, the current, the voltage monitor's collapse,
  the pressure against its setpoint (leak, rupture), and now and then the instruments
  that hold a state between moves (the pressure-head stage, the interlock);
- instrument calls with bounded retries (`call`), the camera's frames (`grab`);
- the watchdog (`dea_bench.safety.watchdog`): from the HV enable until the HV is off it samples
  the monitors on sessions of its own at a fixed rate and switches the HV off on a
  breakdown signature; the guard starts it, tells it each setpoint, sleeps in chunks no
  longer than its period and aborts with its reason as soon as it has tripped;
- HV off at once and verified (`hv_off_now`, through `Bench.remove_hv`), aborts and their
  events (`abort`, `event`);
- the frame of a run (`run`): whatever ends it, HV off first, then the whole bench made
  safe, then the record finished, with Ctrl-C deferred meanwhile.

The amplifier's own `enabled` and `setpoint_v` are the HV state; the guard keeps none
beside them.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NoReturn

import numpy as np

from dea_bench.core.bounded import call_bounded
from dea_bench.core.clock import Clock, VirtualClock
from dea_bench.core.errors import InstrumentError, InstrumentTimeout, RecordLost, SafetyAbort
from dea_bench.core.interrupts import signals_deferred
from dea_bench.core.ramp import ramp_points
from dea_bench.drivers.hv_output import Wave
from dea_bench.run.live import safe_live
from dea_bench.run.record import Recorder
from dea_bench.safety import pressure
from dea_bench.safety.hv_off import HvOffResult
from dea_bench.safety.roles import BenchRole, LiveRole
from dea_bench.safety.settings import RunSafety
from dea_bench.safety.signature import OutputTrajectory, SignatureLimits, judge
from dea_bench.safety.watchdog import DEFAULT_RATE_HZ, MonitorLog, Watchdog

log = logging.getLogger(__name__)

# Without a protocol or bench limit: well above the charging current of a ramp at
# 500 V/s (~0.2 uA for a 16 mm membrane) and leakage, well below a breakdown arc.
DEFAULT_CURRENT_LIMIT_A = 20e-6
# An amplifier that limits its own current reads at most that limit, so the run's
# limit must sit below it to see a breakdown.
BENCH_CURRENT_LIMIT_FRACTION = 0.8
# The abort reason of a run whose generator was reset behind its back (not a breakdown).
INSTRUMENT_RESET = "instrument_reset"
# A frame grabbed on the way out (HV already off) is evidence: never worth a hang.
ABORT_GRAB_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class Readings:
    """What one safety poll read: current (A), voltage monitor (V), pressure (Pa); None = not fitted."""

    current_a: float | None = None
    monitor_v: float | None = None
    pressure_pa: float | None = None


@dataclass(frozen=True)
class Ramp:
    """How the HV moves: at most `step_v` per increment, at `rate_v_per_s` on average."""

    step_v: float
    rate_v_per_s: float


@dataclass(frozen=True)
class LeakCheck:
    """A pressure the head must hold: abort below `target_pa - threshold_pa` (leak, or rupture
    when `dome_gone()` says the camera sees no dome)."""

    target_pa: float
    threshold_pa: float
    dome_gone: Callable[[], bool]


@dataclass
class RunResult:
    """How a run ended. `exit_code`: 0 completed, 3 aborted, 1 failed or not made safe."""

    status: str
    reason: str
    detail: str
    steps_completed: int
    steps_planned: int
    safe: bool
    make_safe_failures: list[str] = field(default_factory=list)
    hv_off_verified: bool | None = None  # None: the bench reported no verification

    @property
    def exit_code(self) -> int:
        """Return the command's exit code for this result."""
        if not self.safe or self.status == "failed":
            return 1
        return 0 if self.status == "completed" else 3


def current_limit_a(safety: RunSafety, bench_config: Any) -> float:
    """Return the run's current limit, A: the protocol's, else 0.8 x the amplifier's, else the default."""
    if safety.current_limit is not None:
        return float(safety.current_limit)
    amplifier = getattr(bench_config, "amplifier", None)
    bench_limit_a = getattr(amplifier, "current_limit_a", None)
    if bench_limit_a is not None:
        return BENCH_CURRENT_LIMIT_FRACTION * float(bench_limit_a)
    return DEFAULT_CURRENT_LIMIT_A


class BenchGuard:
    """Owns the HV and the safety of one run on `bench` (see the module docstring).

    `bench` is an open `dea_bench.bench.open.Bench` or a double with its interface
    (`amplifier`, `pressure_head`, `camera`, `remove_hv()`, `make_safe()`, and optionally
    `transducer`, `interlock`, `config`).
    """

    @classmethod
    def for_protocol(
        cls,
        bench: BenchRole,
        clock: Clock,
        recorder: Recorder,
        stop_event: threading.Event,
        spec: Any,
        live: LiveRole | None = None,
    ) -> BenchGuard:
        """The guard of a run of a protocol whose `spec` has `safety` and `voltage` (ramp_step,
        ramp_rate): the balloon's and the uniaxial study's alike."""
        voltage = spec.voltage
        return cls(
            bench, clock, recorder, stop_event, spec.safety, Ramp(voltage.ramp_step, voltage.ramp_rate), live=live
        )

    def __init__(
        self,
        bench: BenchRole,
        clock: Clock,
        recorder: Recorder,
        stop_event: threading.Event,
        safety: RunSafety,
        ramp: Ramp,
        *,
        live: LiveRole | None = None,
    ) -> None:
        self.bench = bench
        self.clock = clock
        self.recorder = recorder
        self.stop_event = stop_event
        self.safety = safety
        self.ramp = ramp
        self.live = safe_live(live)  # a display that fails (a closed terminal) cannot stop the run
        self.current_limit_a = current_limit_a(safety, getattr(bench, "config", None))
        self.leak: LeakCheck | None = None  # set once a pressure is settled
        self.head_command_pa: float | None = None  # what the head was last told, corrections included, Pa
        self.last_image: np.ndarray | None = None  # the abort frame, unless a later one is grabbed
        self.emergency_off: HvOffResult | None = None  # the first HV off of an abort (verified or not)
        self.watchdog: Watchdog | None = None
        self._watchdog_absent = False  # the bench has nothing for a watchdog to read
        self._output: OutputTrajectory | None = None  # what the amplifier should put out now
        self._watchdog_reported = False  # its trip has been turned into the run's abort
        self._watchdog_stats: list[dict[str, Any]] = []  # one per watchdog (a remount opens another)
        self._monitor_log: MonitorLog | None = None
        self._next_slow_check_s = -math.inf
        self._pressure: tuple[float, float] | None = None  # the polls' last reading: (bench time s, Pa)
        self.setpoint_v = 0.0  # the last HV level commanded in a ramp, V (for the abort event)
        self.current_max_a: float | None = None  # highest current the polls read since start_step

    def start_step(self) -> None:
        """Begin a step's records: its peak current counts from here (its ramp included)."""
        self.current_max_a = None

    # ---- HV ---------------------------------------------------------------------------
    @property
    def output(self) -> OutputTrajectory:
        """The output the amplifier should have (V over bench time): what the poll and the watchdog judge against."""
        if self._output is None:
            settings = getattr(self.bench.amplifier, "settings", None)
            self._output = OutputTrajectory(float(getattr(settings, "slew_rate_v_per_s", math.inf)))
        return self._output

    def signature_limits(self) -> SignatureLimits:
        """The breakdown and overvoltage thresholds of this run (`dea_bench.safety.signature`)."""
        safety = self.safety
        return SignatureLimits(
            current_limit_a=self.current_limit_a,
            monitor_collapse=safety.monitor_collapse,
            monitor_check_above_v=safety.monitor_check_above,
            monitor_over=safety.monitor_over,
            slew_rate_v_per_s=self.output.slew_v_per_s,
        )

    def _expect(self, setpoint_v: float) -> None:
        """The setpoint is now `setpoint_v`: tell the watchdog (it holds the shared output's lock), or set it."""
        if self.watchdog is not None:
            self.watchdog.expect(setpoint_v)
        else:
            self.output.set(setpoint_v, self.clock.now())

    def enable(self, wave: Wave | None = None) -> None:
        """Start the watchdog, then switch the HV on at the present setpoint (or with `wave`
        programmed, at rest until its burst is triggered: `dea_bench.safety.waves`)."""
        self._start_watchdog(wave)
        self.call("amplifier", self.bench.amplifier.enable)
        self.event("hv_enabled")

    def disable(self) -> None:
        """Switch the HV output off (a normal stop, the level already 0), if it is on; the
        watchdog stops once its monitor reads the output off."""
        if self.bench.amplifier.enabled:
            self.call("amplifier", self.bench.amplifier.disable)
            self.event("hv_disabled")
            if self.watchdog is not None:
                self.watchdog.release(self.bench.amplifier.settings.hv_off_threshold_v)
            else:
                self.output.set(0.0, self.clock.now())

    def change_bench(self, remount: Callable[[Any], Any], specimen: Any) -> None:
        """With HV off, have `remount(specimen)` change the specimen; go on with the bench it
        returns (a simulated bench reopened with the new specimen) or, for None, the same one.
        The watchdog's sessions belong to the old bench: closed first, reopened at the next enable."""
        self._close_watchdog()
        reopened = remount(specimen)
        if reopened is not None:
            self.bench = reopened

    def ramp_to(self, target_v: float) -> None:
        """Ramp from the amplifier's known setpoint to `target_v`, polling before each increment."""
        amplifier = self.bench.amplifier
        if amplifier.setpoint_v is None:  # a ramp from an unknown start would be a jump
            raise InstrumentError("amplifier setpoint unknown (not configured): refusing to ramp")
        start_v = float(amplifier.setpoint_v)
        points = ramp_points(start_v, target_v, self.ramp.step_v)
        if points and not amplifier.enabled:
            self.enable()
        previous_v = start_v
        for point_v in points:
            self.poll()
            self.call("amplifier", amplifier.set_voltage_v, point_v)
            self.setpoint_v = point_v
            self._expect(point_v)
            self.sleep(abs(point_v - previous_v) / self.ramp.rate_v_per_s)
            previous_v = point_v
        if points:
            self.poll()
            self.live_tick()

    def wait(self, duration_s: float) -> Readings:
        """Wait `duration_s` of bench time, polling every poll_interval; return the last readings."""
        end_s = self.clock.now() + duration_s
        readings = self.poll()
        while True:
            left_s = end_s - self.clock.now()
            if not (left_s > 1e-9):
                return readings
            self.sleep(min(left_s, self.safety.poll_interval))
            readings = self.poll()
            self.live_tick()

    def sleep(self, duration_s: float) -> None:
        """Let `duration_s` of bench time pass (no poll); while the watchdog runs, in chunks no
        longer than its period, aborting as soon as it has tripped (on a virtual clock, one
        sleep that the clock ends at the tick where it tripped)."""
        watchdog = self.watchdog
        if watchdog is None or not watchdog.running:
            self.clock.sleep(duration_s)
            return
        if isinstance(self.clock, VirtualClock):  # the watchdog samples inside the clock's ticks
            self.clock.sleep(duration_s, until=lambda: watchdog.tripped is not None)
            self._check_watchdog()
            return
        end_s = self.clock.now() + duration_s
        while True:
            left_s = end_s - self.clock.now()
            if not (left_s > 0.0):
                return
            self.clock.sleep(min(left_s, watchdog.period_s))
            self._check_watchdog()

    def hv_off_now(self) -> None:
        """Remove the HV at once (not a ramp) and verify it; the shutdown verifies again.

        Once per run: the record says `hv_off` only when a path's read-back and the voltage
        monitor agree (see `dea_bench.safety.hv_off`), else `hv_off_unverified`.
        """
        if self.emergency_off is not None:
            return
        self._expect(0.0)  # the watchdog watches the output fall (and records it)
        result = self.emergency_off = self.bench.remove_hv()
        if result.verified:
            self.event("hv_off", level="warning", **result.event())
        else:
            self.event("hv_off_unverified", level="error", detail=result.summary(), **result.event())
            self._watchdog_switch_off()

    def _watchdog_switch_off(self) -> None:
        """The bench's own paths did not verify the HV off: the watchdog's sessions (a session pool
        of their own) switch it off too. Recorded, not a verification: the record still says
        `hv_off_unverified` unless the shutdown's own check verifies it."""
        watchdog = self.watchdog
        if watchdog is None:
            return
        try:
            how = watchdog.switch_off()
        except Exception as exc:  # nothing more this software can do: the operator must act
            self.event("watchdog_hv_off_failed", level="error", detail=f"{type(exc).__name__}: {exc}")
            return
        self.event("watchdog_hv_off", level="error", how=how)

    def hv_off_and_go_on(self, reason: str, detail: str) -> None:
        """Remove the HV at once and verify it, for a run that goes on (a case ended early).

        Not the once-per-run emergency off: the next case may enable again. When no path
        verifies it, the run aborts with `reason` (and the abort's HV off tries again).
        """
        self._expect(0.0)
        result = self.bench.remove_hv()
        if not result.verified:
            self.event("hv_off_unverified", level="error", at="case_end", detail=result.summary(), **result.event())
            self.abort(reason, f"{detail}; the HV off was not verified, so the run stops: {result.summary()}")
        self.setpoint_v = 0.0
        self.event("hv_off", level="warning", at="case_end", **result.event())
        if self.watchdog is not None:
            self.watchdog.release(self.bench.amplifier.settings.hv_off_threshold_v)

    # ---- pressure ---------------------------------------------------------------------
    def set_pressure(
        self, pressure_pa: float, tolerance_pa: float, timeout_s: float, correction_limit_pa: float = 0.0
    ) -> None:
        """Move the head to `pressure_pa` and wait for it (`dea_bench.safety.pressure.set_pressure`)."""
        pressure.set_pressure(self, pressure_pa, tolerance_pa, timeout_s, correction_limit_pa)

    def correct_head(
        self,
        target_pa: float,
        tolerance_pa: float,
        limit_pa: float,
        *,
        at: str,
        expect: str = "either",
        max_move_pa: float | None = None,
    ) -> None:
        """Correct the head for a finite reservoir (`dea_bench.safety.pressure.correct_head`)."""
        pressure.correct_head(self, target_pa, tolerance_pa, limit_pa, at=at, expect=expect, max_move_pa=max_move_pa)

    def hold_pressure(self, leak: LeakCheck) -> None:
        """From now on, a pressure below the target by more than the threshold aborts."""
        self.leak = leak

    # ---- safety -----------------------------------------------------------------------
    def poll(self, fresh_pressure: bool = False) -> Readings:
        """Check the watchdog, the stop request, the current, the monitor and the pressure; abort on a fault.

        The pressure is read at most once per poll_interval (it moves slowly, and the leak
        check judges it at that rate in a dwell as in a ramp, whose increments poll every
        few tens of ms), or now with `fresh_pressure` (a step's record)."""
        self._check_watchdog()
        if self.stop_event.is_set():
            by = getattr(self.stop_event, "stopped_by", None)  # e.g. the live page's Stop
            self.abort("stop_requested", f"stopped by {by}" if by else "the stop event was set")
        amplifier = self.bench.amplifier
        setpoint_v = float(amplifier.setpoint_v or 0.0)  # None (unknown) only before configure
        monitor_v, current_a, read_s, sample_setpoint_v = self._monitors()
        if sample_setpoint_v is not None:
            setpoint_v = sample_setpoint_v
        if current_a is not None:
            self.current_max_a = current_a if self.current_max_a is None else max(self.current_max_a, current_a)
        # Judged against the output expected when the monitors were read, not now: a sample
        # a slow watchdog took a period ago, mid-ramp, is no collapse (issue 27: 1-2 Hz).
        limits = self.signature_limits()
        low_v, high_v = self.output.expected_range(read_s, limits.phase_window_s)
        verdict = judge(
            setpoint_v,
            low_v,
            monitor_v,
            current_a,
            limits,
            expected_high_v=high_v if self.output.wave is not None else None,
            charging_a=self.output.charging_a(read_s, limits.phase_window_s),
        )
        if verdict is not None:
            self.hv_off_now()  # HV first: the read-back that names the cause follows
            self.abort(*self._name_collapse(*verdict))
        pressure_pa = self._check_pressure(fresh_pressure)
        if self.clock.now() >= self._next_slow_check_s:
            self._next_slow_check_s = self.clock.now() + self.safety.stage_check_interval
            self._check_slow_instruments()
        return Readings(current_a, monitor_v, pressure_pa)

    def _monitors(self) -> tuple[float | None, float | None, float, float | None]:
        """(voltage monitor V, current A, bench time read, the setpoint then or None): the
        watchdog's last sample while it samples (it read them within one period, on its own
        session: a second query would tell nothing new) if it was taken since the setpoint
        last changed, else one scan of the step loop's own meter session."""
        watchdog = self.watchdog
        if watchdog is not None:
            sample = watchdog.latest(max_age_s=watchdog.period_s)
            if sample is not None and sample.time_s >= self.output.since_s:
                return sample.monitor_v, sample.current_a, sample.time_s, sample.setpoint_v
        monitor_v, current_a = self.call("amplifier monitors", self.bench.amplifier.measured_monitors)
        return monitor_v, current_a, self.clock.now(), None

    def _check_pressure(self, fresh: bool) -> float | None:
        transducer = getattr(self.bench, "transducer", None)
        if transducer is None:
            return None
        now_s, last = self.clock.now(), self._pressure
        if not fresh and last is not None and now_s - last[0] < self.safety.poll_interval * (1.0 - 1e-9):
            pressure_pa = last[1]
        else:
            pressure_pa = float(self.call("pressure transducer", transducer.read_pressure_pa))
            self._pressure = (now_s, pressure_pa)
        leak = self.leak
        if leak is not None and not (leak.target_pa - pressure_pa <= leak.threshold_pa):
            self.hv_off_now()
            detail = (
                f"pressure {pressure_pa:.0f} Pa is {leak.target_pa - pressure_pa:.0f} Pa below the setpoint "
                f"{leak.target_pa:.0f} Pa (leak_threshold {leak.threshold_pa:.0f} Pa)"
            )
            if leak.dome_gone():  # the water runs out of a ruptured membrane
                self.abort("rupture", f"{detail}, and the frame shows no dome")
            self.abort("leak", detail)
        return pressure_pa

    def _check_slow_instruments(self) -> None:
        """Ask the instruments that hold a state between moves whether they still hold it."""
        # Once a pressure is settled, the head must hold it.
        if self.leak is not None:
            self.call("pressure head", self.bench.pressure_head.check, reason="pressure_head_lost")
        # The interlock is the second way to remove HV: a dead one must stop the run now,
        # not be found at shutdown; an open one means something else cut the HV.
        interlock = getattr(self.bench, "interlock", None)
        if interlock is not None and self.bench.amplifier.enabled:
            if self.call("interlock", interlock.is_open, reason="interlock_lost"):
                self.abort("interlock_open", "the interlock reads open while HV is enabled (opened outside the run)")

    def call(self, what: str, fn: Callable[..., Any], *args: Any, reason: str = "timeout") -> Any:
        """Call an instrument, retrying a timeout or bad reply; abort after the retries."""
        last: Exception | None = None
        for attempt in range(self.safety.retries + 1):
            try:
                return fn(*args)
            except InstrumentError as exc:  # InstrumentTimeout included
                last = exc
                self.event(
                    "instrument_retry",
                    level="warning",
                    instrument=what,
                    attempt=attempt + 1,
                    error=f"{type(exc).__name__}: {exc}",
                )
        assert last is not None
        if reason == "timeout" and not isinstance(last, InstrumentTimeout):
            reason = "instrument_error"
        self.abort(reason, f"{what}: failed {self.safety.retries + 1} times: {last}")

    def abort(self, reason: str, detail: str, **data: Any) -> NoReturn:
        """Turn HV off at once, record the event (with `data`), raise SafetyAbort."""
        self.hv_off_now()
        data.setdefault("voltage_set_v", self.setpoint_v)  # where it happened (HV off zeroed the amplifier's)
        self.event("abort", level="error", reason=reason, detail=detail, **data)
        raise SafetyAbort(reason, detail)

    # ---- the watchdog -------------------------------------------------------------------
    def _start_watchdog(self, wave: Wave | None = None) -> None:
        """Open the watchdog on the bench's own sessions (once) and start it; abort if it cannot."""
        if self.watchdog is None and not self._watchdog_absent:
            open_watchdog = getattr(self.bench, "open_watchdog", None)
            try:
                sessions = open_watchdog() if open_watchdog is not None else None
            except InstrumentError as exc:
                self.abort("watchdog_lost", f"the watchdog's own instrument sessions did not open: {exc}")
            if sessions is None:  # nothing to read (no monitor): the step loop's polls are all
                self._watchdog_absent = True
                if open_watchdog is not None:  # a bench without monitors (allowed by its file)
                    why = "no meter or monitor to read: only the step loop's polls and the camera watch the HV"
                    self.event("watchdog_absent", level="warning", detail=why)
                    self.recorder.update(watchdog={"absent": why})
                return
            if self._monitor_log is None:
                self._monitor_log = MonitorLog(self.recorder.run_dir / "monitor.csv")
            limits = self.signature_limits()
            rate_hz = float(getattr(self.bench.config, "watchdog_rate_hz", DEFAULT_RATE_HZ))
            self.watchdog = Watchdog(sessions, self.clock, limits, rate_hz, self._monitor_log, self.output)
            self._watchdog_reported = False
        setpoint_v = float(self.bench.amplifier.setpoint_v or 0.0)
        if self.watchdog is not None:
            self.watchdog.start(setpoint_v, wave)
            self._check_watchdog()  # its first sample, taken before the HV goes on
        elif wave is not None:
            self.output.set_wave(wave, self.clock.now(), from_v=0.0)
        else:
            self.output.set(setpoint_v, self.clock.now(), from_v=0.0)  # the output is off until now

    def _check_watchdog(self) -> None:
        """Abort with the watchdog's reason once it has tripped (it has switched the HV off already)."""
        watchdog = self.watchdog
        if watchdog is None or self._watchdog_reported:
            return
        trip = watchdog.check()
        if trip is not None:
            self._watchdog_reported = True
            reason, detail = self._name_collapse(trip.reason, trip.detail)
            self.abort(reason, detail, **trip.event())

    def _name_collapse(self, reason: str, detail: str) -> tuple[str, str]:
        """A monitor collapse with no current over the limit may be the generator reset behind
        the run's back (*RST: 50 ohm, limits gone, output off), not a breakdown: read back the
        settings a reset undoes, and call it `instrument_reset` when they no longer hold."""
        lost = getattr(self.bench.amplifier, "configuration_lost", None)
        if reason != "breakdown" or "collapsed" not in detail or lost is None:
            return reason, detail
        try:
            signs = list(lost())
        except Exception as exc:  # the generator does not answer: the collapse stays a breakdown
            log.warning("could not read the generator back after a collapse: %s", exc)
            return reason, detail
        if not signs:
            return reason, detail
        return INSTRUMENT_RESET, f"{detail}; the generator reads reset: " + "; ".join(signs)

    def _close_watchdog(self) -> None:
        """Stop the watchdog, keep its figures for run.json, close its sessions; idempotent."""
        watchdog, self.watchdog = self.watchdog, None
        if watchdog is None:
            return
        watchdog.stop()
        self._watchdog_stats.append(watchdog.stats())
        watchdog.sessions.close()

    # ---- the camera ---------------------------------------------------------------------
    def grab(self, count: int) -> list[np.ndarray]:
        """Grab `count` frames (abort `camera_loss` when the camera fails); the last is kept as evidence."""
        images = []
        for _ in range(count):
            frame = self.call("camera", self.bench.camera.grab, reason="camera_loss")
            if frame is None or getattr(frame, "image", None) is None:
                self.abort("camera_loss", "the camera returned no frame")
            images.append(frame.image)
        self.last_image = images[-1]
        return images

    def look(self) -> np.ndarray | None:
        """Grab one frame now (HV already off), bounded and without retries; None when there is none."""
        try:
            frame = call_bounded(self.bench.camera.grab, ABORT_GRAB_TIMEOUT_S, "camera (one look)")
        except Exception as exc:  # evidence, not safety: the caller goes on
            log.info("no frame from the camera: %s", exc)
            return None
        image = getattr(frame, "image", None)
        if image is not None:
            self.last_image = image
        return image

    # ---- the record -----------------------------------------------------------------------
    def now(self) -> float:
        """Return bench time, s."""
        return float(self.clock.now())

    def event(self, kind: str, level: str = "info", **data: Any) -> None:
        """Record an event (events.jsonl), show it live unless it is routine, log it."""
        self.recorder.event(kind, self.now(), level=level, **data)
        if level == "info":
            log.debug("%s: %s", kind, data)
        elif self.live is not None:  # the display shows it; the log keeps it quieter
            log.info("%s: %s", kind, data)
            self.live.event(kind, data, self.now())
        else:
            log.warning("%s: %s", kind, data)

    def live_tick(self) -> None:
        """Tell the live display that bench time moved on."""
        if self.live is not None:
            self.live.tick(self.clock.now())

    # ---- the frame of a run -------------------------------------------------------------------
    def run(
        self,
        start: Callable[[], None],
        body: Callable[[], str],
        finish: Callable[[str, str, str, list[str]], RunResult],
    ) -> RunResult:
        """Run `start()` (open the record) and `body()` (the step loop, returning the completion
        detail); however they end, turn HV off, make the bench safe and call `finish(status,
        reason, detail, make_safe_failures)` with Ctrl-C deferred. Return what `finish` returns."""
        status, reason, detail = "failed", "unexpected", "the run did not reach its end"
        try:
            try:
                # Inside the guarded region: a Ctrl-C while the record opens still ends in
                # a safe bench and a finished record.
                start()
                detail = body()
                status, reason = "completed", "completed"
            # Each ending is named first, then the HV removed with a second Ctrl-C or SIGTERM
            # deferred: the first stop's reason is the record's (issue 27).
            except SafetyAbort as exc:
                # A lost record (the watchdog's monitor.csv) fails the run, as a lost steps.csv does.
                status = "failed" if exc.reason == "record_lost" else "aborted"
                reason, detail = exc.reason, exc.detail
                self._stop_now(look=True)
            except KeyboardInterrupt as exc:
                status, reason = "aborted", getattr(exc, "reason", "interrupted")
                detail = "SIGTERM received" if reason == "sigterm" else "Ctrl-C (KeyboardInterrupt)"
                self._stop_now(look=True)
            except RecordLost as exc:
                status, reason, detail = "failed", "record_lost", str(exc)
                self._stop_now(look=False)
            except Exception as exc:
                status, reason, detail = "failed", "exception", f"{type(exc).__name__}: {exc}"
                self._stop_now(look=False)
                self.recorder.exception("exception", self.now(), exc)
                with signals_deferred():
                    self.look()
        finally:
            self.stop_event.set()  # a late SIGTERM now finds the run stopping and is ignored
            with signals_deferred():  # nor may Ctrl-C cut the shutdown or the record short
                failures = self._make_bench_safe()
                self._finish_watchdog()
                result = finish(status, reason, detail, failures)
        return result

    def _stop_now(self, look: bool) -> None:
        """HV off now (and one look, with `look`), a second Ctrl-C or SIGTERM ignored meanwhile;
        one that came before the deferral took hold is dropped: the shutdown follows anyway."""
        self.stop_event.set()  # a SIGTERM now finds the run stopping and is ignored
        try:
            with signals_deferred():
                self.hv_off_now()
                if look:
                    self.look()
        except KeyboardInterrupt:
            log.warning("a second stop while the HV was being removed: ignored (the first one's record stands)")

    def _finish_watchdog(self) -> None:
        """After the bench is safe (its discharge recorded): stop the watchdog, record its figures."""
        try:
            self._close_watchdog()
            if self._monitor_log is not None:
                self._monitor_log.close()
        except Exception as exc:  # the figures are evidence, not safety: the record must still finish
            log.warning("could not close the watchdog: %s", exc)
        failure = None if self._monitor_log is None else self._monitor_log.failure
        if failure is not None:
            self.recorder.note_write_failure(failure)
        if self._watchdog_stats:
            self.recorder.update(watchdog=self._watchdog_stats[-1] | {"runs": len(self._watchdog_stats)})

    def _make_bench_safe(self) -> list[str]:
        """Make every instrument safe (Bench.make_safe guards each); return the failures."""
        try:
            errors = list(self.bench.make_safe() or [])
        except Exception as exc:  # a Bench that raised instead of returning its failures
            errors = [exc]
        failures = [f"{type(e).__name__}: {e}" for e in errors]
        for text in failures:
            log.error("make_safe: %s", text)
        return failures

    def close_out(
        self, status: str, reason: str, detail: str, failures: list[str], steps_completed: int, steps_planned: int
    ) -> RunResult:
        """Record how the run ended (HV-off verification, run_end, the abort frame) and finish the record.

        A run whose HV off no path verified fails with `hv_off_unverified`; one whose
        bench was not made safe fails with `make_safe_failed`.
        """
        safe = not failures
        hv_off = self.bench.last_hv_off  # the shutdown's own verification is the last word
        if hv_off is not None:
            kind = "hv_off" if hv_off.verified else "hv_off_unverified"
            self.event(kind, level="info" if hv_off.verified else "error", at="shutdown", **hv_off.event())
            self.recorder.update(hv_off=hv_off.event() | {"summary": hv_off.summary()})
        level = "info" if status == "completed" else "error"
        self.event("run_end", level=level, status=status, reason=reason, detail=detail)
        if not safe:
            self.event("make_safe_failed", level="error", failures=failures)
        if hv_off is not None and not hv_off.verified:
            detail = f"{reason}: {detail}; {hv_off.summary()}"
            status, reason = "failed", "hv_off_unverified"
        elif not safe:
            detail = f"{reason}: {detail}; NOT MADE SAFE: {'; '.join(failures)}"
            status, reason = "failed", "make_safe_failed"
        if status != "completed" and self.last_image is not None:
            try:
                self.recorder.save_frame(self.last_image, "abort")
            except Exception as exc:  # the frame is evidence, not safety: keep finishing
                log.warning("could not save the abort frame: %s", exc)
        lost = self.recorder.verify()  # every file against what was written, every failed write
        if lost:
            self.event("record_lost", level="error", problems=lost)
            if reason not in ("hv_off_unverified", "make_safe_failed", "record_lost"):
                detail = f"{reason}: {detail}; RECORD LOST: {'; '.join(lost)}"
                status, reason = "failed", "record_lost"
        self.recorder.finish(
            status,
            reason,
            detail=detail,
            safe=safe,
            make_safe_failures=failures,
            steps_completed=steps_completed,
            bench_time_end_s=self.now(),
        )
        if self.live is not None:
            self.live.stop(status, reason, detail)
        return RunResult(
            status,
            reason,
            detail,
            steps_completed,
            steps_planned,
            safe,
            failures,
            hv_off_verified=None if hv_off is None else hv_off.verified,
        )


def calibration_record(bench: BenchRole) -> dict[str, Any]:
    """Return the bench file's calibration sections for run.json."""
    config = getattr(bench, "config", None)
    out: dict[str, Any] = {}
    for name in ("amplifier", "pressure_head", "transducer", "camera", "meter"):
        section = getattr(config, name, None)
        if section is not None:
            out[name] = section.model_dump(mode="json") if hasattr(section, "model_dump") else repr(section)
    return out
