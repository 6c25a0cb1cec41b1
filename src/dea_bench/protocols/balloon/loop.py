"""Run a balloon protocol on a bench: for each step ramp, dwell, capture, measure, compare, record.

The step loop here says what to do; the `BenchGuard` (`dea_bench.safety.guard`) does everything
that touches the HV or decides to stop (ramps, polls, retries, HV off, aborts), and owns
the one `finally` that makes every instrument safe. A normal end ramps down.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any

from dea_bench.bench.identity import run_record_fields
from dea_bench.core.clock import Clock
from dea_bench.core.errors import ConfigError
from dea_bench.core.interrupts import Terminated, install_sigterm_handler, sigterm_stops
from dea_bench.core.timing import BenchTiming
from dea_bench.protocols.balloon.calibration import MARGIN_REASON, OUTSIDE_BAND, CaseCalibration, outside_band
from dea_bench.protocols.balloon.protocol import BalloonProtocol
from dea_bench.protocols.balloon.row import StepRow
from dea_bench.protocols.balloon.uncertainty import RunBudget
from dea_bench.protocols.preflight import (
    ModelApi,
    StepCheck,
    check_steps,
    prediction_water_column,
    preflight,
    water_column_for,
)
from dea_bench.protocols.specimen import FramePolicy, Step
from dea_bench.run.head_correction import apex_at_rest_m, case_limit_pa, step_allowance_pa
from dea_bench.run.live import guarded_callback
from dea_bench.run.record import Recorder
from dea_bench.safety.guard import BenchGuard, LeakCheck, Readings, RunResult, calibration_record
from dea_bench.safety.roles import BenchRole, LiveRole

# Vision (cv2, scipy.optimize) with the runner, not at a run's first frame: the first step
# of a run should cost what the others do (a run imports the runner only to run).
from dea_bench.vision.tracking import TrackingVision

log = logging.getLogger(__name__)

__all__ = [
    "BalloonLoop",
    "Level",
    "RunResult",
    "Terminated",
    "Verdict",
    "install_sigterm_handler",
    "run_protocol",
    "sigterm_stops",
]

# change_specimen(membrane) -> the bench to go on with: None (the same bench, remounted by
# the operator) or a simulated bench reopened with the new specimen.
Remount = Callable[[Any], Any]


class Level(Enum):
    """How a measured step went."""

    OK = "ok"
    WARN = "warn"
    ABORT = "abort"


@dataclass(frozen=True)
class Verdict:
    """A step's verdict: its level, what tripped it ("deviation", "rupture", ...), and why."""

    level: Level
    what: str = ""
    why: str = ""

    @property
    def status(self) -> str:
        """The steps.csv `step_status`: "ok", "warn:<what>" or "abort:<what>"."""
        return self.level.value if self.level is Level.OK else f"{self.level.value}:{self.what}"


OK = Verdict(Level.OK)
# The reason a case stops before its HV is enabled: its frame at 0 kV cannot be measured.
VISION_BLIND = "vision_blind"


def run_protocol(
    protocol: BalloonProtocol,
    bench: BenchRole,
    recorder: Recorder,
    clock: Clock,
    stop_event: threading.Event,
    *,
    live: LiveRole | None = None,
    api: ModelApi | None = None,
    change_specimen: Remount | None = None,
    checks: list[StepCheck] | None = None,
    force: bool = False,
    measure: Callable[..., Any] | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> RunResult:
    """Run `protocol` on `bench`, recording into `recorder`; return how it ended.

    `on_step(row)` is called with each steps.csv row (a dict, SI) once it is recorded (a
    notebook's live plot); a callback that raises is logged once and not called again.

    The pre-flight runs first (unless `checks` are given): with problems it raises
    ConfigError before anything is energized, unless `force` (benchmarks on a simulated
    bench only). `change_specimen(membrane)` is called, with HV off, when a case needs
    another pipe radius than the bench has; it returns None (the operator remounted the
    pipe on the same bench) or the bench to go on with (a simulated bench reopened with the
    new specimen, since its plant holds the specimen).
    """
    radii_m = {case.radius_m for case in protocol.cases()}
    if len(radii_m) > 1 and change_specimen is None:
        raise ConfigError(
            f"{protocol.path}: the cases need {len(radii_m)} pipe radii, and no way to change the pipe "
            "was given (change_specimen)"
        )
    if checks is None:
        if force:
            checks = check_steps(protocol, bench.config, api or ModelApi.default())
        else:
            checks, problems = preflight(protocol, bench.config, api or ModelApi.default())
            if problems:
                raise ConfigError(problems)
    if measure is None:  # the vision, with the bench file's [camera] hints for a hard view
        specimen = getattr(getattr(protocol, "spec", None), "specimen", None)
        measure = TrackingVision(
            getattr(getattr(bench, "config", None), "camera", None),
            pipe_radius_tolerance=float(getattr(specimen, "radius_tolerance", None) or 0.0),
        )
    loop = BalloonLoop(protocol, bench, recorder, clock, stop_event, live, change_specimen, checks, measure)
    loop.on_step = guarded_callback(on_step)
    return loop.run()


class BalloonLoop:
    """The balloon sweep: per case mount, set the pressure; per step ramp, dwell, measure, record."""

    def __init__(
        self,
        protocol: BalloonProtocol,
        bench: BenchRole,
        recorder: Recorder,
        clock: Clock,
        stop_event: threading.Event,
        live: LiveRole | None,
        remount: Remount | None,
        checks: list[StepCheck],
        measure: Callable[..., Any],
    ) -> None:
        self.guard = BenchGuard.for_protocol(bench, clock, recorder, stop_event, protocol.spec, live)
        self.protocol = protocol
        self.recorder = recorder
        self.live = self.guard.live  # the guard's safe wrapper of the display
        self.remount = remount
        self.checks = checks
        self.measure = measure
        self.safety = protocol.spec.safety
        self.tolerances = protocol.spec.tolerances
        self.frame_policy = protocol.frame_policy() if isinstance(protocol, BalloonProtocol) else FramePolicy(1, True)
        self.steps_completed = 0
        self.radius_m: float | None = None
        self.previous: tuple[float, float] | None = None  # (measured, predicted) apex of the last step, m
        self.metres_per_pixel: float | None = None
        self.unmeasured_steps = 0  # consecutive energized steps the camera could not measure
        self.calibration: CaseCalibration | None = None  # the live fit of the current case
        self.specimen_fits: list[dict[str, Any]] = []  # every fit, for run.json
        self.cases_ended: dict[int, dict[str, Any]] = {}  # case -> its case_ended event (margin_after_calibration)
        self.steps_skipped: list[dict[str, Any]] = []  # the steps of ended cases, for run.json
        self.on_step: Callable[[dict[str, Any]], None] | None = None  # gets each recorded row
        self.head_limit_pa = 0.0  # the case's largest head correction (dea_bench.run.head_correction)
        self.head_apex_m: float | None = None  # the last step's predicted apex, for the next correction
        timing = getattr(getattr(bench, "config", None), "timing", None)
        self.timing: BenchTiming | None = timing() if callable(timing) else None  # the bench's part of the plan
        config = getattr(bench, "config", None)
        self.budget = RunBudget(protocol, config, water_column_for(protocol, config))  # the apex's uncertainty

    def run(self) -> RunResult:
        """Execute every step; always end with the bench made safe and the record closed."""
        return self.guard.run(self._start_record, self._execute, self._finish)

    # ---- the run ----------------------------------------------------------------------
    def _start_record(self) -> None:
        guard = self.guard
        self.recorder.start(
            protocol_name=self.protocol.name,
            model=self.protocol.model,
            specimen=self.protocol.specimen_json(),
            calibration=calibration_record(guard.bench),
            limits={"current_limit_a": guard.current_limit_a, **self.safety.model_dump()},
            tolerances=self.tolerances.model_dump(),
            steps_planned=len(self.checks),
            estimated_duration_s=self.protocol.estimated_duration_s(self.timing),
            bench_time_start_s=guard.now(),
            metadata=self.protocol.metadata_json(),
            steps_skipped=[],
            **run_record_fields(guard.bench),  # simulated or not, and every instrument's identity
        )

    def _execute(self) -> str:
        guard = self.guard
        cases = {case.index: case for case in self.protocol.cases()}
        if self.live is not None:
            self.live.start(
                len(self.checks),
                self.protocol.estimated_duration_s(self.timing),
                guard.now(),
                self.protocol.planned_step_times_s(self.timing),
            )
        current_case = None
        for check in self.checks:
            step = check.step
            if step.case in self.cases_ended:
                continue  # a step of an ended case: recorded as skipped when the case ended
            if step.case != current_case:
                self._start_case(cases[step.case].label, step)
                current_case = step.case
            if self._case_ends_before(step):
                continue
            guard.start_step()
            from_v = guard.setpoint_v
            guard.ramp_to(step.voltage_v)
            self._correct_head(step, check, from_v)
            guard.wait(step.dwell_s)
            self._measure(step, check)
            self.steps_completed += 1
        guard.ramp_to(0.0)  # a normal end ramps down at the allowed rate
        guard.event("completed", steps=self.steps_completed, skipped=len(self.steps_skipped))
        if not self.cases_ended:
            return f"all {len(self.checks)} steps measured"
        ended = "; ".join(
            f"case {case} ended before step {e['step']} ({e['voltage_v'] / 1e3:g} kV)"
            for case, e in self.cases_ended.items()
        )
        return (
            f"{self.steps_completed} of {len(self.checks)} steps measured; {ended}: {MARGIN_REASON}, "
            f"{len(self.steps_skipped)} step(s) skipped"
        )

    def _finish(self, status: str, reason: str, detail: str, failures: list[str]) -> RunResult:
        if status == "completed" and self.cases_ended:
            # Not everything planned ran, because a safety check cut a case: the exit code says so.
            status, reason = "aborted", MARGIN_REASON
        if self.metres_per_pixel is not None:
            calibration = dict(self.recorder.info.get("calibration") or {})
            calibration["metres_per_pixel"] = self.metres_per_pixel
            self.recorder.update(calibration=calibration)
        return self.guard.close_out(status, reason, detail, failures, self.steps_completed, len(self.checks))

    # ---- a case -----------------------------------------------------------------------
    def _start_case(self, label: str, step: Step) -> None:
        """Go to 0 V and output off, mount the right pipe if needed, set the pressure, settle."""
        guard = self.guard
        guard.ramp_to(0.0)
        guard.disable()  # off, not only 0 V: an operator may remount or set the head by hand
        if self.radius_m is not None and step.radius_m != self.radius_m:
            self._change_pipe(step)
        self.radius_m = step.radius_m
        self.previous = None  # a new case starts a new deflection history
        self.budget.start_case([c.step for c in self.checks if c.step.case == step.case])
        carried = self.calibration.fit if self.calibration is not None else None  # "first-case" carries it
        self.calibration = CaseCalibration.start(self.protocol, guard.bench.config, step, carried=carried)
        self.recorder.update(prediction_band=self.calibration.band_record())
        self.recorder.update(water_column=prediction_water_column(self.protocol, guard.bench.config))
        settling = self.protocol.spec.settling
        guard.event("case_start", case=step.case, label=label, pressure_set_pa=step.pressure_pa)
        self.head_limit_pa = case_limit_pa(guard.bench.config, step, self.checks)
        self.head_apex_m = apex_at_rest_m(step, self.checks)
        guard.set_pressure(step.pressure_pa, settling.tolerance, settling.timeout, self.head_limit_pa)
        readings = guard.wait(settling.settle)
        guard.hold_pressure(LeakCheck(step.pressure_pa, self.safety.leak_threshold, self._dome_gone))
        guard.event("pressure_settled", pressure_set_pa=step.pressure_pa, pressure_measured_pa=readings.pressure_pa)
        self._look_before_energizing(step)

    def _look_before_energizing(self, step: Step) -> None:
        """No energizing blind: with the pressure set and the HV off, one frame at 0 kV must be
        measurable, or the run stops here (`vision_blind`) before the case's HV is enabled.

        A flat membrane (no dome where the model predicts none at rest) is a measurable scene."""
        guard = self.guard
        images = guard.grab(1)
        measurement = self.measure(images, pipe_radius_m=step.radius_m)
        quality = str(measurement.quality)
        detail = str(getattr(measurement, "detail", "") or "")
        guard.event("frame_at_0kv", case=step.case, vision_quality=quality, detail=detail)
        if quality == "ok":
            return
        at_rest_m = apex_at_rest_m(step, self.checks)
        if quality == "no_dome" and (at_rest_m is None or at_rest_m <= self.safety.max_jump):
            return
        shape = "x".join(str(n) for n in reversed(getattr(images[-1], "shape", ())[:2])) or "?"
        guard.abort(
            VISION_BLIND,
            f"the camera's frame at 0 kV ({shape} px) cannot be measured (vision quality {quality!r}"
            f"{': ' + detail if detail else ''}): HV not enabled; fix the view or the [camera] section",
        )

    def _correct_head(self, step: Step, check: StepCheck, from_v: float) -> None:
        """After a step's ramp, before its dwell: the dome grew (or shrank) with the voltage, and
        a finite reservoir's level with it; the guard corrects the head (docs/runs.md)."""
        apex_m = check.apex_predicted_m if check.status == "ok" else None
        apex_from_m, self.head_apex_m = self.head_apex_m, apex_m
        if step.voltage_v != from_v:
            expect = "fall" if step.voltage_v > from_v else "rise"
            tolerance_pa = self.protocol.spec.settling.tolerance
            config = self.guard.bench.config
            allowance_pa = step_allowance_pa(config, step.radius_m, apex_from_m, apex_m, tolerance_pa)
            self.guard.correct_head(
                step.pressure_pa,
                tolerance_pa,
                self.head_limit_pa,
                at=f"step {step.index}",
                expect=expect,
                max_move_pa=allowance_pa,
            )

    def _change_pipe(self, step: Step) -> None:
        """With HV off, have the pipe of the step's radius mounted (a simulated bench is reopened)."""
        if self.remount is None:
            raise ConfigError(
                f"{self.protocol.path}: case {step.case} needs a = {step.radius_m * 1e3:g} mm but the "
                "bench cannot change its pipe during a run"
            )
        self.guard.event("change_specimen", radius_m=step.radius_m)
        self.guard.change_bench(self.remount, self.protocol.membrane(step.radius_m))

    def _dome_gone(self) -> bool:
        """Look once (HV already off): True when the camera sees no dome where one should be."""
        if self.radius_m is None:
            return False
        image = self.guard.look()
        if image is None:
            log.warning("could not look at the dome after a pressure loss: the camera gave no frame")
            return False
        try:
            measurement = self.measure([image], pipe_radius_m=self.radius_m)
        except Exception as exc:  # a diagnosis, not a safety action: a failure means "not seen"
            log.warning("could not look at the dome after a pressure loss: %s", exc)
            return False
        return str(measurement.quality) == "no_dome"

    # ---- a step -------------------------------------------------------------------------
    def _measure(self, step: Step, check: StepCheck) -> None:
        """Capture, measure, compare with the prediction, record; abort on a safety fault."""
        guard = self.guard
        images = guard.grab(step.frames)
        readings = guard.poll(fresh_pressure=True)
        # A second reading at once: the pair's difference is the transducer's own noise (the budget's).
        again = guard.poll(fresh_pressure=True).pressure_pa if readings.pressure_pa is not None else None
        measurement = self.measure(images, pipe_radius_m=step.radius_m)
        self._footprint_check(step)
        quality = str(measurement.quality)
        if quality == "ok" and self.metres_per_pixel is None:
            self.metres_per_pixel = _float_or_none(measurement.metres_per_pixel)
        predicted_m = check.apex_predicted_m if check.status == "ok" else None
        measured_m = _float_or_none(measurement.apex_deflection_m) if quality == "ok" else None
        # The apex's uncertainty by source (protocols/balloon/uncertainty.py): its total is the sigma.
        budget = self.budget.step(step, measurement, measured_m, predicted_m, (readings.pressure_pa, again))
        sigma_m = budget.total_m if budget is not None else None
        band = self.calibration.band_m(step) if self.calibration is not None else (None, None)
        verdict = self._judge(quality, predicted_m, measured_m, sigma_m, band)
        verdict = self._count_unmeasured(step, quality, verdict)
        frame_name = f"step-{step.index:04d}"
        keep_frame = self.frame_policy.keep(step.index, verdict.status)
        row = replace(
            self._row(step, check, readings, measurement, quality, predicted_m, measured_m, verdict),
            frame=f"frames/{frame_name}.png" if keep_frame else None,
            **(budget.row_fields() if budget is not None else {}),
            **self._calibrate(step, measured_m, sigma_m),
        ).as_record()
        if verdict.level is Level.ABORT:
            guard.hv_off_now()  # HV first; the record of the step follows
        if keep_frame and guard.last_image is not None:
            self.recorder.save_frame(guard.last_image, frame_name)
            if getattr(self.protocol.spec, "frames_overlay", False) and hasattr(measurement, "geometry"):
                from dea_bench.vision.overlay import draw_overlay

                self.recorder.save_frame(draw_overlay(guard.last_image, measurement), f"{frame_name}-overlay")
        self.recorder.step(row)
        if self.live is not None:
            self.live.frame(guard.last_image, measurement)  # a reference kept: a live page draws it
            self.live.step(row, guard.now())
        if self.on_step is not None:
            self.on_step(dict(row))
        if verdict.level is Level.ABORT:
            guard.abort(verdict.what, verdict.why)
        if verdict.level is Level.WARN:
            guard.event("step_warning", level="warning", step=step.index, status=verdict.status, detail=verdict.why)
        if measured_m is not None and predicted_m is not None:
            self.previous = (measured_m, predicted_m)

    def _footprint_check(self, step: Step) -> None:
        """A warning event `footprint_changed` when the vision saw the dome's footprint, the
        scale's measure, move beyond its uncertainty (vision/tracking.py; a vision without the
        check, as a test's, has nothing to say)."""
        take = getattr(self.measure, "take_footprint_change", None)
        change = take() if callable(take) else None
        if change is not None:
            self.guard.event(
                "footprint_changed",
                level="warning",
                step=step.index,
                case=step.case,
                **change.to_json(),
                detail=f"step {step.index}: {change.detail()}",
            )

    # ---- live calibration (dea_bench.protocols.balloon.calibration) -------------------------------------
    def _calibrate(self, step: Step, measured_m: float | None, sigma_m: float | None) -> dict[str, Any]:
        """Fit the specimen on this step if the protocol says so (sigma_m: the apex's total
        uncertainty, m); return the row's calibrated fields."""
        if self.calibration is None:
            return {}
        fitted = self.calibration.observe(step, measured_m, sigma_m)
        if fitted is not None:
            self.specimen_fits.append(fitted)
            self.recorder.update(specimen_fit=list(self.specimen_fits))
            self.guard.event("specimen_calibrated", **fitted)
        return self.calibration.row_fields(step)

    def _case_ends_before(self, step: Step) -> bool:
        """Before a step: with a fitted specimen, a step now inside a pre-flight margin ends its
        case (HV off, verified; it and the case's later steps skipped). True when it did."""
        if self.calibration is None:
            return False
        remaining = [c.step for c in self.checks if c.step.case == step.case and c.step.index >= step.index]
        problem = self.calibration.before_step(step, remaining)
        if problem is None:
            return False
        ended = self.calibration.case_end(step, remaining, problem)
        self.guard.hv_off_and_go_on(MARGIN_REASON, ended["detail"])
        self.cases_ended[step.case] = ended
        self.steps_skipped += [
            {"step": s.index, "case": s.case, "voltage_v": s.voltage_v, "reason": MARGIN_REASON} for s in remaining
        ]
        self.recorder.update(steps_skipped=list(self.steps_skipped))
        self.guard.event("case_ended", level="warning", **ended)
        return True

    def _row(
        self,
        step: Step,
        check: StepCheck,
        readings: Readings,
        measurement: Any,
        quality: str,
        predicted_m: float | None,
        measured_m: float | None,
        verdict: Verdict,
    ) -> StepRow:
        """The steps.csv row of a measured step (its frame and calibration columns added after)."""
        error_m = _difference(measured_m, predicted_m)
        error_rel = error_m / predicted_m if error_m is not None and predicted_m else None
        return StepRow(
            time_s=self.guard.now(),
            step=step.index,
            case=step.case,
            voltage_set_v=step.voltage_v,
            voltage_monitor_v=readings.monitor_v,
            current_a=readings.current_a,
            current_max_a=self.guard.current_max_a,
            pressure_set_pa=step.pressure_pa,
            pressure_measured_pa=readings.pressure_pa,
            radius_m=step.radius_m,
            apex_predicted_m=predicted_m,
            apex_measured_m=measured_m,
            apex_uncertainty_m=_float_or_none(measurement.apex_uncertainty_m) if quality == "ok" else None,
            error_m=error_m,
            error_rel=error_rel,
            model=check.model,
            prediction_status=check.status,
            vision_quality=quality,
            step_status=verdict.status,
        )

    def _judge(
        self,
        quality: str,
        predicted_m: float | None,
        measured_m: float | None,
        sigma_m: float | None = None,
        band: tuple[float | None, float | None] = (None, None),
    ) -> Verdict:
        """Compare the measurement with the prediction and the last step: ok, warn or abort.

        With a prediction band (the specimen's stated tolerances), a point outside it, by
        more than its own uncertainty allows, is the warning; else the warn tolerance.
        """
        max_jump_m = self.safety.max_jump
        if quality == "no_dome" and predicted_m is not None and predicted_m > max_jump_m:
            why = f"no dome in the frames where {predicted_m * 1e3:.2f} mm is predicted (membrane gone)"
            return Verdict(Level.ABORT, "rupture", why)
        if measured_m is not None and predicted_m is not None:
            if self.previous is not None:
                jump_m = (measured_m - self.previous[0]) - (predicted_m - self.previous[1])
                if not (abs(jump_m) <= max_jump_m):
                    why = (
                        f"apex jumped {jump_m * 1e3:+.2f} mm more than predicted since the last step "
                        f"(max_jump {max_jump_m * 1e3:g} mm)"
                    )
                    return Verdict(Level.ABORT, "rupture", why)
            error_m = measured_m - predicted_m
            error_rel = error_m / predicted_m if predicted_m else None
            t = self.tolerances
            if _exceeds(error_m, error_rel, t.abort_abs, t.abort_rel):
                why = (
                    f"measured apex {measured_m * 1e3:.3f} mm vs predicted {predicted_m * 1e3:.3f} mm: "
                    f"error {error_m * 1e3:+.3f} mm ({_percent(error_rel)}) beyond the abort tolerance"
                )
                return Verdict(Level.ABORT, "deviation", why)
            if band != (None, None):
                why_outside = outside_band(measured_m, sigma_m, *band)
                if why_outside is not None:
                    return Verdict(Level.WARN, OUTSIDE_BAND, why_outside)
            elif _exceeds(error_m, error_rel, t.warn_abs, t.warn_rel):
                why = f"error {error_m * 1e3:+.3f} mm ({_percent(error_rel)}) beyond the warn tolerance"
                return Verdict(Level.WARN, "deviation", why)
        if quality != "ok":
            return Verdict(Level.WARN, f"vision_{quality}", f"vision quality {quality!r}: step not compared")
        if predicted_m is None:
            return Verdict(Level.WARN, "no_prediction", "the model gave no valid prediction for this step")
        return OK

    def _count_unmeasured(self, step: Step, quality: str, verdict: Verdict) -> Verdict:
        """Abort `vision_lost` after max_unmeasured_steps energized steps in a row without a measurement."""
        if quality == "ok":
            self.unmeasured_steps = 0
            return verdict
        if step.voltage_v > 0:
            self.unmeasured_steps += 1
            limit = self.safety.max_unmeasured_steps
            if self.unmeasured_steps >= limit and verdict.level is not Level.ABORT:
                # Without a measurement there is no rupture or deviation check: do not go on energizing.
                why = (
                    f"{self.unmeasured_steps} energized steps in a row without a measurement "
                    f"(last: vision quality {quality!r}; max_unmeasured_steps = {limit})"
                )
                return Verdict(Level.ABORT, "vision_lost", why)
        return verdict


def _exceeds(error_m: float, error_rel: float | None, abs_m: float | None, rel: float | None) -> bool:
    """True when the error exceeds every threshold given (none given: never)."""
    if abs_m is None and rel is None:
        return False
    if abs_m is not None and not (abs(error_m) > abs_m):
        return False
    if rel is not None and not (error_rel is not None and abs(error_rel) > rel):
        return False
    return True


def _difference(measured_m: float | None, predicted_m: float | None) -> float | None:
    return measured_m - predicted_m if measured_m is not None and predicted_m is not None else None


def _percent(fraction: float | None) -> str:
    return "-" if fraction is None else f"{fraction:+.1%}"


def _float_or_none(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None
