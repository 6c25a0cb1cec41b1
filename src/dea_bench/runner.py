"""Run a protocol on a bench: set, ramp, dwell, capture, measure, predict, compare, record.

The runner is the only code that sees the model and the hardware together, and it owns
the one `finally` that makes every instrument safe. Any abort (a safety check, a
timeout after the allowed retries, camera loss, Ctrl-C, SIGTERM) first turns the HV off
at once through `amplifier.make_safe()` (output off, level 0: never a ramp), then the
`finally` makes the whole bench safe, each instrument guarded. A normal end ramps down.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dea_bench.bounded import call_bounded
from dea_bench.clock import Clock
from dea_bench.errors import ConfigError, InstrumentError, InstrumentTimeout, RecordLost, SafetyAbort
from dea_bench.identity import run_record_fields
from dea_bench.preflight import ModelApi, StepCheck, check_steps, preflight
from dea_bench.protocol import FramePolicy, Protocol, Step
from dea_bench.ramp import ramp_points
from dea_bench.record import Recorder

log = logging.getLogger(__name__)

# Without a protocol or bench limit: well above the charging current of a ramp at
# 500 V/s (~0.2 uA for a 16 mm membrane) and leakage, well below a breakdown arc.
DEFAULT_CURRENT_LIMIT_A = 20e-6
# An amplifier that limits its own current reads at most that limit, so the run's
# limit must sit below it to see a breakdown.
BENCH_CURRENT_LIMIT_FRACTION = 0.8
# A frame grabbed on the way out (HV already off) is evidence: never worth a hang.
ABORT_GRAB_TIMEOUT_S = 2.0


class Terminated(KeyboardInterrupt):
    """Raised into the main thread by the SIGTERM handler (a KeyboardInterrupt, so every
    `finally` runs and nothing catches it by accident as an Exception)."""

    reason = "sigterm"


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


def install_sigterm_handler(stop_event: threading.Event) -> Callable[[], None]:
    """Make SIGTERM set `stop_event` and raise Terminated in the main thread; return undo.

    A second signal while the run is already stopping (the event set) is ignored, so
    it cannot interrupt the shutdown.
    """

    def handler(signum: int, frame: Any) -> None:
        if stop_event.is_set():
            log.warning("signal %d while stopping: ignored", signum)
            return
        stop_event.set()
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    return lambda: signal.signal(signal.SIGTERM, previous)


@contextmanager
def sigterm_stops() -> Iterator[threading.Event]:
    """Yield a stop event that SIGTERM sets (`install_sigterm_handler`), undone on exit."""
    stop_event = threading.Event()
    undo = install_sigterm_handler(stop_event)
    try:
        yield stop_event
    finally:
        undo()


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Ignore Ctrl-C (with a log line) while the bench is being made safe."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        log.warning("Ctrl-C while making the bench safe: ignored until it is done")

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_protocol(
    protocol: Protocol,
    bench: Any,
    recorder: Recorder,
    clock: Clock,
    stop_event: threading.Event,
    *,
    live: Any = None,
    api: ModelApi | None = None,
    change_specimen: Callable[[Any], Any] | None = None,
    checks: list[StepCheck] | None = None,
    force: bool = False,
    measure: Callable[..., Any] | None = None,
) -> RunResult:
    """Run `protocol` on `bench`, recording into `recorder`; return how it ended.

    The pre-flight runs first (unless `checks` are given): with problems it raises
    ConfigError before anything is energized, unless `force` (benchmarks on a simulated
    bench only). `change_specimen(membrane)` is called when a case needs another pipe
    radius than the bench has (the operator remounts; a simulated bench swaps).
    """
    radii_m = {case.radius_m for case in protocol.cases()}
    if len(radii_m) > 1 and change_specimen is None:
        raise ConfigError(
            f"{protocol.path}: the cases need {len(radii_m)} pipe radii, and no way to change the pipe "
            "was given (change_specimen)"
        )
    api = api or ModelApi.default()
    if checks is None:
        if force:
            checks = check_steps(protocol, bench.config, api)
        else:
            checks, problems = preflight(protocol, bench.config, api)
            if problems:
                raise ConfigError(problems)
    if measure is None:
        from dea_bench.vision import measure_frames as measure
    return RunLoop(protocol, bench, recorder, clock, stop_event, live, api, change_specimen, checks, measure).run()


class RunLoop:
    """The state of one run; `run()` is its only entry point.

    `run()` opens the record, calls `_execute()` (the step loop) and, however that ends,
    turns HV off, makes the bench safe and closes the record. A subclass with its own
    step loop (the uniaxial runner) overrides `_execute()` only, and builds it from the
    safety and record methods here: `_ramp_to`, `_wait`, `_poll`, `_grab`, `_call`
    (instrument calls with retries), `_abort` (raises SafetyAbort), `_event` and `_now`,
    plus the attributes `bench`, `recorder`, `clock`, `live`, `checks`, `measure`,
    `readings`, `hv_enabled`, `last_image` and `steps_completed`. Anything else here is the
    balloon loop's own.
    """

    def __init__(
        self,
        protocol: Protocol,
        bench: Any,
        recorder: Recorder,
        clock: Clock,
        stop_event: threading.Event,
        live: Any,
        api: ModelApi,
        change_specimen: Callable[[Any], Any] | None,
        checks: list[StepCheck],
        measure: Callable[..., Any],
    ) -> None:
        self.protocol = protocol
        self.bench = bench
        self.recorder = recorder
        self.clock = clock
        self.stop_event = stop_event
        self.live = live
        self.api = api
        self.change_specimen = change_specimen
        self.checks = checks
        self.measure = measure
        self.safety = protocol.spec.safety
        self.tolerances = protocol.spec.tolerances
        self.current_limit_a = self._current_limit_a()
        self.steps_completed = 0
        self.pressure_target_pa: float | None = None  # leak checks only once settled
        self.radius_m: float | None = None
        self.last_image: np.ndarray | None = None
        self.previous: tuple[float, float] | None = None  # (measured, predicted) apex, m
        self.readings: dict[str, float | None] = {}
        self.metres_per_pixel: float | None = None
        self.hv_enabled = False
        self.hv_off_done = False  # set by the first emergency HV off (verified or not)
        self.unmeasured_steps = 0  # consecutive energized steps the camera could not measure
        self.frame_policy = protocol.frame_policy() if isinstance(protocol, Protocol) else FramePolicy(1, True)
        self.next_stage_check_s = -math.inf

    # ---- the run ----------------------------------------------------------------
    def run(self) -> RunResult:
        """Execute every step; always end with the bench made safe and the record closed."""
        status, reason, detail = "failed", "unexpected", "the run did not reach its end"
        try:
            try:
                # Inside the guarded region: a Ctrl-C while the record opens still ends in
                # a safe bench and a finished record.
                self._start_record()
                self._execute()
                status, reason, detail = "completed", "completed", f"all {len(self.checks)} steps measured"
            except SafetyAbort as exc:
                self._hv_off_now()
                status, reason, detail = "aborted", exc.reason, exc.detail
                self._capture_abort_frame()
            except KeyboardInterrupt as exc:
                self._hv_off_now()
                status, reason = "aborted", getattr(exc, "reason", "interrupted")
                detail = "SIGTERM received" if reason == "sigterm" else "Ctrl-C (KeyboardInterrupt)"
                self._capture_abort_frame()
            except RecordLost as exc:
                self._hv_off_now()
                status, reason, detail = "failed", "record_lost", str(exc)
            except Exception as exc:
                self._hv_off_now()
                status, reason, detail = "failed", "exception", f"{type(exc).__name__}: {exc}"
                self.recorder.exception("exception", self._now(), exc)
                self._capture_abort_frame()
        finally:
            self.stop_event.set()  # a late SIGTERM now finds the run stopping and is ignored
            with _signals_deferred():  # nor may Ctrl-C cut the shutdown or the record short
                failures = self._make_bench_safe()
                result = self._finish(status, reason, detail, failures)
        return result

    def _start_record(self) -> None:
        self.recorder.start(
            protocol_name=self.protocol.name,
            model=self.protocol.model,
            specimen=self.protocol.specimen_json(),
            calibration=self._calibration(),
            limits={"current_limit_a": self.current_limit_a, **self.safety.model_dump()},
            tolerances=self.tolerances.model_dump(),
            steps_planned=len(self.checks),
            estimated_duration_s=self.protocol.estimated_duration_s(),
            bench_time_start_s=self.clock.now(),
            **run_record_fields(self.bench),  # simulated or not, and every instrument's identity
        )

    def _execute(self) -> None:
        cases = {case.index: case for case in self.protocol.cases()}
        if self.live is not None:
            self.live.start(
                len(self.checks),
                self.protocol.estimated_duration_s(),
                self.clock.now(),
                self.protocol.planned_step_times_s(),
            )
        current_case = None
        for check in self.checks:
            step = check.step
            if step.case != current_case:
                self._start_case(cases[step.case].label, step)
                current_case = step.case
            self._ramp_to(step.voltage_v)
            self._wait(step.dwell_s)
            self._measure(step, check)
            self.steps_completed += 1
        self._ramp_to(0.0)  # a normal end ramps down at the allowed rate
        self._event("completed", steps=self.steps_completed)

    def _finish(self, status: str, reason: str, detail: str, failures: list[str]) -> RunResult:
        safe = not failures
        hv_off = self.bench.last_hv_off  # the shutdown's own verification is the last word
        if hv_off is not None:
            kind = "hv_off" if hv_off.verified else "hv_off_unverified"
            self._event(kind, level="info" if hv_off.verified else "error", at="shutdown", **hv_off.event())
            self.recorder.update(hv_off=hv_off.event() | {"summary": hv_off.summary()})
        level = "info" if status == "completed" else "error"
        self._event("run_end", level=level, status=status, reason=reason, detail=detail)
        if not safe:
            self._event("make_safe_failed", level="error", failures=failures)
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
        if self.metres_per_pixel is not None:
            calibration = dict(self.recorder.info.get("calibration") or {})
            calibration["metres_per_pixel"] = self.metres_per_pixel
            self.recorder.update(calibration=calibration)
        self.recorder.finish(
            status,
            reason,
            detail=detail,
            safe=safe,
            make_safe_failures=failures,
            steps_completed=self.steps_completed,
            bench_time_end_s=self._now(),
        )
        if self.live is not None:
            self.live.stop(status, reason, detail)
        return RunResult(
            status,
            reason,
            detail,
            self.steps_completed,
            len(self.checks),
            safe,
            failures,
            hv_off_verified=None if hv_off is None else hv_off.verified,
        )

    # ---- safety -----------------------------------------------------------------
    def _hv_off_now(self) -> None:
        """Remove the HV at once (not a ramp) and verify it; the finally verifies again.

        The record says `hv_off` only when a path's read-back and the voltage monitor
        agree (see `dea_bench.hv_off`), else `hv_off_unverified`.
        """
        if self.hv_off_done:  # once per run: the shutdown's make_safe tries (and verifies) again
            return
        self.hv_off_done = True
        result = self.bench.remove_hv()
        self.hv_enabled = False
        if result.verified:
            self._event("hv_off", level="warning", **result.event())
        else:
            self._event("hv_off_unverified", level="error", detail=result.summary(), **result.event())

    def _capture_abort_frame(self) -> None:
        """With HV already off, grab one frame of the scene as the abort evidence (once, no
        retries); without it the abort frame is the last one grabbed."""
        try:
            frame = call_bounded(self.bench.camera.grab, ABORT_GRAB_TIMEOUT_S, "camera (abort frame)")
            if frame is not None and getattr(frame, "image", None) is not None:
                self.last_image = frame.image
        except Exception as exc:  # evidence, not safety: the shutdown goes on
            log.info("no abort frame from the camera: %s", exc)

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

    def _abort(self, reason: str, detail: str) -> None:
        """Turn HV off at once, record the event, raise SafetyAbort."""
        self._hv_off_now()
        self._event("abort", level="error", reason=reason, detail=detail)
        raise SafetyAbort(reason, detail)

    def _call(self, what: str, fn: Callable[..., Any], *args: Any, reason: str = "timeout") -> Any:
        """Call an instrument, retrying a timeout or bad reply; abort after the retries."""
        last: Exception | None = None
        for attempt in range(self.safety.retries + 1):
            try:
                return fn(*args)
            except InstrumentError as exc:  # InstrumentTimeout included
                last = exc
                self._event(
                    "instrument_retry",
                    level="warning",
                    instrument=what,
                    attempt=attempt + 1,
                    error=f"{type(exc).__name__}: {exc}",
                )
        assert last is not None
        if reason == "timeout" and not isinstance(last, InstrumentTimeout):
            reason = "instrument_error"
        self._abort(reason, f"{what}: failed {self.safety.retries + 1} times: {last}")
        raise AssertionError("unreachable")

    def _poll(self) -> None:
        """Check the stop request, the current, the monitor and the pressure; abort on a fault."""
        if self.stop_event.is_set():
            self._abort("stop_requested", "the stop event was set")
        amplifier = self.bench.amplifier
        setpoint_v = float(amplifier.setpoint_v or 0.0)  # None (unknown) only before configure
        current_a = self._call("amplifier current monitor", amplifier.measured_current_a)
        monitor_v = self._call("amplifier voltage monitor", amplifier.measured_voltage_v)
        self.readings.update(current_a=current_a, monitor_v=monitor_v)
        if current_a is not None and not (current_a <= self.current_limit_a):
            self._abort(
                "breakdown",
                f"current {current_a * 1e6:.2f} uA is over the limit {self.current_limit_a * 1e6:.2f} uA "
                f"at setpoint {setpoint_v:.0f} V",
            )
        collapse_below_v = (1.0 - self.safety.monitor_collapse) * setpoint_v
        if (
            monitor_v is not None
            and setpoint_v >= self.safety.monitor_check_above
            and not (monitor_v >= collapse_below_v)
        ):
            self._abort(
                "breakdown",
                f"voltage monitor collapsed to {monitor_v:.0f} V at setpoint {setpoint_v:.0f} V "
                f"(below {collapse_below_v:.0f} V)",
            )
        transducer = getattr(self.bench, "transducer", None)
        if transducer is not None:
            pressure_pa = self._call("pressure transducer", transducer.read_pressure_pa)
            self.readings["pressure_pa"] = pressure_pa
            target = self.pressure_target_pa
            if target is not None and not (target - pressure_pa <= self.safety.leak_threshold):
                self._hv_off_now()
                detail = (
                    f"pressure {pressure_pa:.0f} Pa is {target - pressure_pa:.0f} Pa below the setpoint "
                    f"{target:.0f} Pa (leak_threshold {self.safety.leak_threshold:.0f} Pa)"
                )
                if self._dome_gone():  # the water runs out of a ruptured membrane
                    self._abort("rupture", f"{detail}, and the frame shows no dome")
                self._abort("leak", detail)
        if self.clock.now() >= self.next_stage_check_s:
            self.next_stage_check_s = self.clock.now() + self.safety.stage_check_interval
            self._check_slow_instruments()

    def _check_slow_instruments(self) -> None:
        """Ask the instruments that hold a state between moves whether they still hold it."""
        # Once a case's pressure is set, the head must hold it.
        if self.pressure_target_pa is not None:
            self._call("pressure head", self.bench.pressure_head.check, reason="pressure_head_lost")
        # The interlock is the second way to remove HV: a dead one must stop the run now,
        # not be found at shutdown; an open one means something else cut the HV.
        interlock = getattr(self.bench, "interlock", None)
        if interlock is not None and self.hv_enabled:
            if self._call("interlock", interlock.is_open, reason="interlock_lost"):
                self._abort("interlock_open", "the interlock reads open while HV is enabled (opened outside the run)")

    def _dome_gone(self) -> bool:
        """Look once (HV already off): True when the camera sees no dome where one should be."""
        if self.radius_m is None:
            return False
        try:
            frame = call_bounded(self.bench.camera.grab, ABORT_GRAB_TIMEOUT_S, "camera (rupture check)")
            measurement = self.measure([frame.image], pipe_radius_m=self.radius_m)
        except Exception as exc:  # a diagnosis, not a safety action: a failure means "not seen"
            log.warning("could not look at the dome after a pressure loss: %s", exc)
            return False
        self.last_image = frame.image
        return str(measurement.quality) == "no_dome"

    def _wait(self, duration_s: float) -> None:
        """Wait `duration_s` of bench time, polling safety every poll_interval."""
        end_s = self.clock.now() + duration_s
        self._poll()
        while True:
            left_s = end_s - self.clock.now()
            if not (left_s > 1e-9):
                break
            self.clock.sleep(min(left_s, self.safety.poll_interval))
            self._poll()
            self._live_tick()

    # ---- setting things ---------------------------------------------------------
    def _ramp_to(self, target_v: float) -> None:
        """Ramp from the amplifier's known setpoint to `target_v` at the protocol's rate."""
        amplifier = self.bench.amplifier
        if amplifier.setpoint_v is None:  # a ramp from an unknown start would be a jump
            raise InstrumentError("amplifier setpoint unknown (not configured): refusing to ramp")
        start_v = float(amplifier.setpoint_v)
        voltage = self.protocol.spec.voltage
        points = ramp_points(start_v, target_v, voltage.ramp_step)
        if points and not self.hv_enabled:
            self._call("amplifier", amplifier.enable)
            self.hv_enabled = True
            self._event("hv_enabled")
        previous_v = start_v
        for point_v in points:
            self._poll()
            self._call("amplifier", amplifier.set_voltage_v, point_v)
            self.clock.sleep(abs(point_v - previous_v) / voltage.ramp_rate)
            previous_v = point_v
        if points:
            self._poll()
            self._live_tick()

    def _start_case(self, label: str, step: Step) -> None:
        """Go to 0 V and output off, mount the right pipe if needed, set the pressure, settle."""
        self._ramp_to(0.0)
        if self.hv_enabled:  # off, not only 0 V: an operator may remount or set the head by hand
            self._call("amplifier", self.bench.amplifier.disable)
            self.hv_enabled = False
            self._event("hv_disabled")
        if self.radius_m is not None and step.radius_m != self.radius_m:
            if self.change_specimen is None:
                raise ConfigError(
                    f"{self.protocol.path}: case {step.case} needs a = {step.radius_m * 1e3:g} mm but the "
                    "bench cannot change its pipe during a run"
                )
            self._event("change_specimen", radius_m=step.radius_m)
            replacement = self.change_specimen(self.protocol.membrane(step.radius_m))
            if replacement is not None:  # a simulated bench is reopened with the new specimen
                self.bench = replacement
                self.hv_enabled = False
        self.radius_m = step.radius_m
        self.previous = None  # a new case starts a new deflection history
        self.pressure_target_pa = None
        settling = self.protocol.spec.settling
        self._event("case_start", case=step.case, label=label, pressure_set_pa=step.pressure_pa)
        self._call("pressure head", self.bench.pressure_head.set_pressure_pa, step.pressure_pa, self.clock)
        transducer = getattr(self.bench, "transducer", None)
        if transducer is not None:
            deadline_s = self.clock.now() + settling.timeout
            while True:
                pressure_pa = self._call("pressure transducer", transducer.read_pressure_pa)
                if abs(pressure_pa - step.pressure_pa) <= settling.tolerance:
                    break
                if not (self.clock.now() < deadline_s):
                    self._abort(
                        "pressure_not_settled",
                        f"pressure {pressure_pa:.0f} Pa did not reach {step.pressure_pa:.0f} Pa "
                        f"+- {settling.tolerance:.0f} Pa within {settling.timeout:g} s",
                    )
                self.clock.sleep(self.safety.poll_interval)
        self._wait(settling.settle)
        self.pressure_target_pa = step.pressure_pa
        self._event(
            "pressure_settled", pressure_set_pa=step.pressure_pa, pressure_measured_pa=self.readings.get("pressure_pa")
        )

    # ---- measuring --------------------------------------------------------------
    def _grab(self) -> Any:
        frame = self._call("camera", self.bench.camera.grab, reason="camera_loss")
        if frame is None or getattr(frame, "image", None) is None:
            self._abort("camera_loss", "the camera returned no frame")
        return frame

    def _measure(self, step: Step, check: StepCheck) -> None:
        """Capture, measure, compare with the prediction, record; abort on a safety fault."""
        images = [self._grab().image for _ in range(step.frames)]
        self.last_image = images[-1]
        self._poll()
        measurement = self.measure(images, pipe_radius_m=step.radius_m)
        quality = str(measurement.quality)
        if quality == "ok" and self.metres_per_pixel is None:
            self.metres_per_pixel = _float_or_none(measurement.metres_per_pixel)
        predicted_m = check.apex_predicted_m if check.status == "ok" else None
        measured_m = _float_or_none(measurement.apex_deflection_m) if quality == "ok" else None
        error_m = measured_m - predicted_m if measured_m is not None and predicted_m is not None else None
        error_rel = error_m / predicted_m if error_m is not None and predicted_m else None
        verdict, why = self._judge(quality, predicted_m, measured_m, error_m, error_rel)
        if quality == "ok":
            self.unmeasured_steps = 0
        elif step.voltage_v > 0:
            self.unmeasured_steps += 1
            limit = self.safety.max_unmeasured_steps
            if self.unmeasured_steps >= limit and not verdict.startswith("abort:"):
                # Without a measurement there is no rupture or deviation check: do not go on energizing.
                verdict, why = (
                    "abort:vision_lost",
                    (
                        f"{self.unmeasured_steps} energized steps in a row without a measurement "
                        f"(last: vision quality {quality!r}; max_unmeasured_steps = {limit})"
                    ),
                )
        frame_name = f"step-{step.index:04d}"
        row = {
            "time_s": self._now(),
            "step": step.index,
            "case": step.case,
            "voltage_set_v": step.voltage_v,
            "voltage_monitor_v": self.readings.get("monitor_v"),
            "current_a": self.readings.get("current_a"),
            "pressure_set_pa": step.pressure_pa,
            "pressure_measured_pa": self.readings.get("pressure_pa"),
            "radius_m": step.radius_m,
            "apex_predicted_mm": _mm(predicted_m),
            "apex_measured_mm": _mm(measured_m),
            "apex_uncertainty_mm": _mm(_float_or_none(measurement.apex_uncertainty_m)) if quality == "ok" else None,
            "error_mm": _mm(error_m),
            "error_rel": error_rel,
            "model": check.model,
            "prediction_status": check.status,
            "vision_quality": quality,
            "step_status": verdict,
            "frame": f"frames/{frame_name}.png" if self.frame_policy.keep(step.index, verdict) else None,
        }
        if verdict.startswith("abort:"):
            self._hv_off_now()  # HV first; the record of the step follows
        if row["frame"] is not None:
            self.recorder.save_frame(self.last_image, frame_name)
        self.recorder.step(row)
        if self.live is not None:
            self.live.step(row, self.clock.now())
        if verdict.startswith("abort:"):
            self._abort(verdict.removeprefix("abort:"), why)
        if verdict != "ok":
            self._event("step_warning", level="warning", step=step.index, status=verdict, detail=why)
        if measured_m is not None and predicted_m is not None:
            self.previous = (measured_m, predicted_m)

    def _judge(
        self,
        quality: str,
        predicted_m: float | None,
        measured_m: float | None,
        error_m: float | None,
        error_rel: float | None,
    ) -> tuple[str, str]:
        """Return (step_status, why): "ok", "warn:<what>" or "abort:<reason>"."""
        max_jump_m = self.safety.max_jump
        if quality == "no_dome" and predicted_m is not None and predicted_m > max_jump_m:
            return "abort:rupture", (
                f"no dome in the frames where {predicted_m * 1e3:.2f} mm is predicted (membrane gone)"
            )
        if measured_m is not None and predicted_m is not None and self.previous is not None:
            jump_m = (measured_m - self.previous[0]) - (predicted_m - self.previous[1])
            if not (abs(jump_m) <= max_jump_m):
                return "abort:rupture", (
                    f"apex jumped {jump_m * 1e3:+.2f} mm more than predicted since the last step "
                    f"(max_jump {max_jump_m * 1e3:g} mm)"
                )
        if error_m is not None:
            t = self.tolerances
            if _exceeds(error_m, error_rel, t.abort_abs, t.abort_rel):
                return "abort:deviation", (
                    f"measured apex {measured_m * 1e3:.3f} mm vs predicted {predicted_m * 1e3:.3f} mm: "  # type: ignore[operator]
                    f"error {error_m * 1e3:+.3f} mm ({error_rel:+.1%}) beyond the abort tolerance"
                )
            if _exceeds(error_m, error_rel, t.warn_abs, t.warn_rel):
                return "warn:deviation", f"error {error_m * 1e3:+.3f} mm ({error_rel:+.1%}) beyond the warn tolerance"
        if quality != "ok":
            return f"warn:vision_{quality}", f"vision quality {quality!r}: step not compared"
        if predicted_m is None:
            return "warn:no_prediction", "the model gave no valid prediction for this step"
        return "ok", ""

    # ---- small helpers ----------------------------------------------------------
    def _current_limit_a(self) -> float:
        if self.safety.current_limit is not None:
            return float(self.safety.current_limit)
        amplifier = getattr(getattr(self.bench, "config", None), "amplifier", None)
        bench_limit_a = getattr(amplifier, "current_limit_a", None)
        if bench_limit_a is not None:
            return BENCH_CURRENT_LIMIT_FRACTION * float(bench_limit_a)
        return DEFAULT_CURRENT_LIMIT_A

    def _calibration(self) -> dict[str, Any]:
        config = getattr(self.bench, "config", None)
        out: dict[str, Any] = {}
        for name in ("amplifier", "pressure_head", "transducer", "camera", "meter"):
            section = getattr(config, name, None)
            if section is not None:
                out[name] = section.model_dump(mode="json") if hasattr(section, "model_dump") else repr(section)
        return out

    def _now(self) -> float:
        return float(self.clock.now())

    def _event(self, kind: str, level: str = "info", **data: Any) -> None:
        self.recorder.event(kind, self._now(), level=level, **data)
        if level == "info":
            log.debug("%s: %s", kind, data)
        elif self.live is not None:  # the display shows it; the log keeps it quieter
            log.info("%s: %s", kind, data)
            self.live.event(kind, data, self._now())
        else:
            log.warning("%s: %s", kind, data)

    def _live_tick(self) -> None:
        if self.live is not None:
            self.live.tick(self.clock.now())


def _exceeds(error_m: float, error_rel: float | None, abs_m: float | None, rel: float | None) -> bool:
    """True when the error exceeds every threshold given (none given: never)."""
    if abs_m is None and rel is None:
        return False
    if abs_m is not None and not (abs(error_m) > abs_m):
        return False
    if rel is not None and not (error_rel is not None and abs(error_rel) > rel):
        return False
    return True


def _float_or_none(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _mm(value_m: float | None) -> float | None:
    return None if value_m is None else value_m * 1e3
