"""Run a cyclic protocol on a bench: per case set the pressure; per step a wave or a DC hold,
its frames at known phases measured, compared with the quasi-static prediction, recorded.

The guard (`dea_bench.safety.guard`) owns the HV and every stop; `dea_bench.safety.waves`
switches it between DC and a wave through 0 V. This loop says what to do: which frames
to take when, what each measured, how the cycles went (amplitude, mean, drift,
hysteresis loop), and the counts a lifetime study needs (cycles, time at voltage). When a
run ends early, the last frames before the end are kept as evidence whatever the frames
policy, beside the monitor trace the watchdog wrote at its rate (monitor.csv).
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dea_bench.bench.identity import run_record_fields
from dea_bench.core.clock import Clock
from dea_bench.model.dynamics import membrane_capacitance_f
from dea_bench.protocols.cyclic.counting import PEAK_BAND, HoldCount, RunCount, WaveCount
from dea_bench.protocols.cyclic.protocol import CyclicProtocol, CyclicStep
from dea_bench.protocols.cyclic.row import FrameRow
from dea_bench.protocols.cyclic.sampling import FramePlan, phase_of, plan_frames
from dea_bench.protocols.cyclic.summary import step_summary
from dea_bench.protocols.preflight import ModelApi, prediction_water_column
from dea_bench.run.live import guarded_callback
from dea_bench.run.record import Recorder
from dea_bench.safety.guard import BenchGuard, LeakCheck, Ramp, RunResult, calibration_record
from dea_bench.safety.roles import BenchRole, LiveRole
from dea_bench.safety.waves import check_configuration, end_wave, start_wave
from dea_bench.vision.tracking import TrackingVision

log = logging.getLogger(__name__)

# Voltages the case's quasi-static apex table is solved at (0 V to the case's highest peak).
PREDICTION_POINTS = 65
# How often a paused run looks for the resume (and polls), s of bench time.
PAUSE_POLL_S = 0.5
VISION_BLIND = "vision_blind"


@dataclass(frozen=True)
class Verdict:
    """A frame's verdict: "ok", "warn:<what>" or "abort:<what>", and why."""

    status: str = "ok"
    why: str = ""

    @property
    def aborts(self) -> bool:
        return self.status.startswith("abort:")


class ApexTable:
    """The case's quasi-static apex against voltage (one vectorised solve, interpolated)."""

    def __init__(self, protocol: CyclicProtocol, step: CyclicStep, peak_v: float, water: bool, api: ModelApi) -> None:
        self.voltages_v = np.linspace(0.0, max(peak_v, 1.0), PREDICTION_POINTS)
        membrane = protocol.membrane(step.radius_m)
        options = {"water_column": True} if water else {}
        result = api.predict(membrane, step.pressure_pa, self.voltages_v, model=protocol.model, **options)
        status = np.broadcast_to(np.asarray(result.status), self.voltages_v.shape)
        apex = np.broadcast_to(np.asarray(result.apex_deflection_m, dtype=float), self.voltages_v.shape)
        self.valid = (status == "ok") & np.isfinite(apex)
        self.apex_m = np.where(self.valid, apex, np.nan)

    def at(self, voltage_v: float) -> float | None:
        """The predicted apex at `voltage_v`, m (None outside the solved, valid range)."""
        if not (0.0 <= voltage_v <= self.voltages_v[-1] * (1.0 + 1e-9)):
            return None
        i = min(int(np.searchsorted(self.voltages_v, voltage_v)), len(self.voltages_v) - 1)
        if not (self.valid[max(i - 1, 0)] and self.valid[i]):
            return None
        return float(np.interp(voltage_v, self.voltages_v, self.apex_m))


class CyclicLoop:
    """Per case mount and set the pressure; per step a wave or a hold, its frames measured and recorded."""

    def __init__(
        self,
        protocol: CyclicProtocol,
        bench: BenchRole,
        recorder: Recorder,
        clock: Clock,
        stop_event: threading.Event,
        live: LiveRole | None = None,
        remount: Callable[[Any], Any] | None = None,
        measure: Callable[..., Any] | None = None,
        on_step: Callable[[dict[str, Any]], None] | None = None,
        api: ModelApi | None = None,
        pause_event: threading.Event | None = None,
        recheck: Callable[[], list[str]] | None = None,
    ) -> None:
        spec = protocol.spec
        ramp = Ramp(spec.voltage.ramp_step, spec.voltage.ramp_rate)
        self.guard = BenchGuard(bench, clock, recorder, stop_event, spec.safety, ramp, live=live)
        self.protocol = protocol
        self.recorder = recorder
        self.live = self.guard.live
        self.remount = remount
        self.api = api or ModelApi.default()
        config = getattr(bench, "config", None)
        self.measure = measure or TrackingVision(getattr(config, "camera", None))
        self.on_step = guarded_callback(on_step)
        slew = getattr(getattr(config, "amplifier", None), "slew_rate_v_per_s", None)
        self.steps = protocol.cyclic_steps(math.inf if slew is None else float(slew))
        timing = getattr(config, "timing", None)
        self.frame_s = float(timing().frame_s) if callable(timing) else 0.0
        self.count = RunCount()
        self.evidence: deque[tuple[str, np.ndarray]] = deque(maxlen=spec.evidence_frames)
        self.summaries: list[dict[str, Any]] = []
        self.steps_completed = 0
        self.radius_m: float | None = None
        self.table: ApexTable | None = None
        self.ended_s: float | None = None
        self.unmeasured = 0  # consecutive energized frames without a measurement
        self.previous: tuple[float, float] | None = None  # (measured, predicted) apex of the last frame, m
        self._rows: list[FrameRow] = []  # the step's rows, for its cycles and summary
        self.pause_event = pause_event
        self.recheck = recheck  # the pre-flight again, before a resume
        self.pauses: list[dict[str, Any]] = []

    def run(self) -> RunResult:
        """Execute every step; always end with the bench made safe and the record closed."""
        return self.guard.run(self._start_record, self._execute, self._finish)

    # ---- the run ----------------------------------------------------------------------
    def _start_record(self) -> None:
        guard, protocol = self.guard, self.protocol
        self.recorder.start(
            protocol_name=protocol.name,
            kind="cyclic",
            model=protocol.model,
            specimen=protocol.specimen_json(),
            calibration=calibration_record(guard.bench),
            limits={"current_limit_a": guard.current_limit_a, **protocol.spec.safety.model_dump()},
            tolerances=protocol.spec.tolerances.model_dump(),
            steps_planned=len(self.steps),
            estimated_duration_s=protocol.estimated_duration_s(),
            bench_time_start_s=guard.now(),
            metadata=protocol.metadata_json(),
            peak_band=PEAK_BAND,
            prediction="quasi-static: the model's static apex at the output expected at each frame's time",
            **run_record_fields(guard.bench),
        )

    def _execute(self) -> str:
        guard = self.guard
        if self.live is not None:
            self.live.start(len(self.steps), self.protocol.estimated_duration_s(), guard.now())
        try:
            current_case = None
            for step in self.steps:
                if step.case != current_case:
                    self._start_case(step)
                    current_case = step.case
                guard.start_step()
                self._rows = []
                if step.wave is None:
                    self._hold(step)
                else:
                    self._wave(step)
                self.steps_completed += 1
                self._summarize(step)
            guard.ramp_to(0.0)
        except BaseException:
            self.ended_s = guard.now()  # the counts stop where the run stopped, not at its shutdown
            raise
        cycles, time_s = self.count.totals(guard.now())
        guard.event("completed", steps=self.steps_completed, cycles=cycles, time_at_voltage_s=time_s)
        return f"all {len(self.steps)} steps done: {cycles} cycles, {time_s:.1f} s at voltage"

    def _finish(self, status: str, reason: str, detail: str, failures: list[str]) -> RunResult:
        end_s = self.ended_s if self.ended_s is not None else self.guard.now()
        cycles, time_s = self.count.totals(end_s)
        self.recorder.update(cycles=cycles, time_at_voltage_s=time_s, step_summaries=list(self.summaries))
        if status != "completed":
            self._keep_evidence()
        return self.guard.close_out(status, reason, detail, failures, self.steps_completed, len(self.steps))

    def _keep_evidence(self) -> None:
        """The last frames before the end, whatever the frames policy (evidence of why it ended)."""
        names = []
        for name, image in self.evidence:
            try:
                self.recorder.save_frame(image, f"evidence-{name}")
                names.append(f"frames/evidence-{name}.png")
            except Exception as exc:  # evidence, not safety: the record must still finish
                log.warning("could not keep evidence frame %s: %s", name, exc)
        if names:
            self.recorder.update(evidence_frames=names)

    # ---- a case -----------------------------------------------------------------------
    def _start_case(self, step: CyclicStep) -> None:
        """0 V and output off, the right pipe mounted, the pressure set and held, one look at 0 kV."""
        guard = self.guard
        guard.ramp_to(0.0)
        guard.disable()
        if self.radius_m is not None and step.radius_m != self.radius_m:
            if self.remount is None:
                guard.abort("no_remount", f"case {step.case} needs a = {step.radius_m * 1e3:g} mm")
            guard.event("change_specimen", radius_m=step.radius_m)
            guard.change_bench(self.remount, self.protocol.membrane(step.radius_m))
        self.radius_m = step.radius_m
        self.previous = None
        settling, safety = self.protocol.spec.settling, self.protocol.spec.safety
        guard.event("case_start", case=step.case, pressure_set_pa=step.pressure_pa)
        guard.set_pressure(step.pressure_pa, settling.tolerance, settling.timeout)
        readings = guard.wait(settling.settle)
        guard.hold_pressure(LeakCheck(step.pressure_pa, safety.leak_threshold, self._dome_gone))
        guard.event("pressure_settled", pressure_set_pa=step.pressure_pa, pressure_measured_pa=readings.pressure_pa)
        peak_v = max(s.peak_v for s in self.steps if s.case == step.case)
        water = prediction_water_column(self.protocol, getattr(guard.bench, "config", None))
        self.table = ApexTable(self.protocol, step, peak_v, water, self.api)
        self._look_before_energizing(step)

    def _look_before_energizing(self, step: CyclicStep) -> None:
        """One frame at 0 kV must be measurable, or the run stops before the case's HV is enabled."""
        guard = self.guard
        images = guard.grab(1)
        measurement = self.measure(images, pipe_radius_m=step.radius_m)
        quality = str(measurement.quality)
        guard.event("frame_at_0kv", case=step.case, vision_quality=quality)
        at_rest_m = self.table.at(0.0) if self.table is not None else None
        if quality == "ok" or (
            quality == "no_dome" and (at_rest_m is None or at_rest_m <= self.protocol.spec.safety.max_jump)
        ):
            return
        guard.abort(
            VISION_BLIND,
            f"the camera's frame at 0 kV cannot be measured (vision quality {quality!r}): HV not enabled",
        )

    def _dome_gone(self) -> bool:
        """Look once (HV already off): True when the camera sees no dome where one should be."""
        image = self.guard.look()
        if image is None or self.radius_m is None:
            return False
        try:
            return str(self.measure([image], pipe_radius_m=self.radius_m).quality) == "no_dome"
        except Exception as exc:  # a diagnosis, not a safety action
            log.warning("could not look at the dome after a pressure loss: %s", exc)
            return False

    # ---- a step -------------------------------------------------------------------------
    def _wave(self, step: CyclicStep) -> None:
        """Switch to the wave, take its planned frames, wait out its burst, back to DC 0 V; a
        pause ends the burst (HV off) and the resume starts one of the cycles still to run."""
        guard, wave = self.guard, step.wave
        assert wave is not None and wave.cycles is not None
        apex_peak_m = self.table.at(wave.high_v) if self.table is not None else None
        if apex_peak_m is not None:  # the charging current C dV/dt is expected, not a breakdown
            guard.output.capacitance_f = membrane_capacitance_f(self.protocol.membrane(step.radius_m), apex_peak_m)
        remaining = wave.cycles
        while remaining > 0:
            burst = replace(wave, cycles=remaining)
            start_s = start_wave(guard, burst)
            count = WaveCount(burst, start_s)
            self.count.start(count)
            plan = plan_frames(burst, start_s, self.frame_s, step.frames_per_cycle, step.measure_every)
            guard.event("frames_planned", step=step.index, frames=len(plan.times_s), sampling=plan.describe())
            if not self._take_frames(step, plan.times_s, plan, start_s):
                now_s = guard.now()
                done = count.cycles_at(now_s)
                self.count.close(now_s)
                end_wave(guard)
                self._pause(step, f"{done} of the burst's {remaining} cycles done")
                remaining -= done
                continue
            end_s = start_s + remaining * wave.period_s
            left_s = end_s - guard.now()
            if left_s > 0.0:
                guard.wait(left_s)
            check_configuration(guard)
            self.count.close(end_s)
            end_wave(guard)
            remaining = 0
        guard.output.capacitance_f = 0.0

    def _hold(self, step: CyclicStep) -> None:
        """Ramp to the hold's level, take a frame every frame_interval, hold for the duration; a
        pause ramps down (HV off) and the resume ramps back for the time still to hold."""
        guard = self.guard
        left_s = step.duration_s
        while left_s > 1e-9:
            guard.ramp_to(step.level_v)
            reached_s = guard.now()
            self.count.start(HoldCount(step.level_v, reached_s))
            count = math.floor(left_s / step.frame_interval_s + 1e-9)
            times = [reached_s + k * step.frame_interval_s + self.frame_s for k in range(count + 1)]
            if not self._take_frames(step, [t for t in times if t <= reached_s + left_s], None, None):
                self.count.close(guard.now())
                left_s -= guard.now() - reached_s
                guard.ramp_to(0.0)
                self._pause(step, f"{step.duration_s - left_s:.1f} s of the {step.duration_s:g} s hold done")
                continue
            end_s = reached_s + left_s
            if end_s - guard.now() > 0.0:
                guard.wait(end_s - guard.now())
            self.count.close(guard.now())
            left_s = 0.0

    def _pause_asked(self) -> bool:
        return self.pause_event is not None and self.pause_event.is_set()

    def _pause(self, step: CyclicStep, detail: str) -> None:
        """HV off (verified, or the run stops), wait with the pressure watched until the resume,
        then the pre-flight again (a problem stops the run) before going on."""
        guard = self.guard
        guard.hv_off_and_go_on("paused", f"paused in step {step.index}: {detail}")
        cycles, time_s = self.count.totals(guard.now())
        guard.event("paused", level="warning", step=step.index, detail=detail, cycles=cycles, time_at_voltage_s=time_s)
        paused_s = guard.now()
        while self._pause_asked():
            guard.wait(PAUSE_POLL_S)  # the stop request, the leak check and the slow instruments still polled
        problems = self.recheck() if self.recheck is not None else []
        if problems:
            guard.abort("preflight_on_resume", "the pre-flight refuses the resume: " + "; ".join(problems[:3]))
        pause = {"step": step.index, "paused_s": paused_s, "resumed_s": guard.now(), "detail": detail}
        self.pauses.append(pause)
        self.recorder.update(pauses=list(self.pauses))
        guard.event("resumed", step=step.index, paused_for_s=guard.now() - paused_s)

    def _take_frames(
        self, step: CyclicStep, times_s: list[float], plan: FramePlan | None, start_s: float | None
    ) -> bool:
        """Grab a frame at each time in `times_s` (waiting, polled, for each), measure and record
        it; False as soon as a pause is asked (before the frame it would have taken)."""
        guard = self.guard
        interval_s = self.protocol.spec.safety.stage_check_interval
        next_check_s = guard.now() + interval_s
        for index, frame_time_s in enumerate(times_s):
            lead_s = frame_time_s - self.frame_s - guard.now()
            if lead_s > 0.0:
                guard.wait(lead_s)
            if self._pause_asked():
                return False
            if step.wave is not None and guard.now() >= next_check_s:
                check_configuration(guard)  # a generator reset mid-wave is caught here, HV off
                next_check_s = guard.now() + interval_s
            images = guard.grab(1)
            t_s = guard.now()
            readings = guard.poll(fresh_pressure=True)
            self._frame(step, index, t_s, images[-1], readings, plan, start_s)
        return not self._pause_asked()

    def _frame(
        self,
        step: CyclicStep,
        index: int,
        t_s: float,
        image: np.ndarray,
        readings: Any,
        plan: FramePlan | None,
        start_s: float | None,
    ) -> None:
        guard = self.guard
        wave = step.wave
        cycle = phase = None
        if wave is not None and start_s is not None:
            cycle, phase = phase_of(wave, start_s, t_s)
        expected_v = guard.output.at(t_s) if wave is not None else step.level_v
        measurement = self.measure([image], pipe_radius_m=step.radius_m)
        quality = str(measurement.quality)
        measured_m = _finite(measurement.apex_deflection_m) if quality == "ok" else None
        sigma_m = _finite(measurement.apex_uncertainty_m) if quality == "ok" else None
        predicted_m = self.table.at(expected_v) if self.table is not None else None
        verdict = self._judge(step, quality, measured_m, predicted_m)
        name = f"step-{step.index:04d}-frame-{index:05d}"
        self.evidence.append((name, image))
        policy = self.protocol.spec.frames
        keep = policy == "all" or (policy == "on_warning" and verdict.status != "ok")
        cycles, time_s = self.count.totals(t_s)
        row = FrameRow(
            time_s=t_s,
            step=step.index,
            case=step.case,
            waveform=step.waveform,
            frequency_hz=None if wave is None else wave.frequency_hz,
            cycle=cycle,
            phase=phase,
            voltage_set_v=expected_v,
            voltage_peak_v=step.peak_v,
            voltage_monitor_v=readings.monitor_v,
            current_a=readings.current_a,
            pressure_set_pa=step.pressure_pa,
            pressure_measured_pa=readings.pressure_pa,
            radius_m=step.radius_m,
            apex_predicted_m=predicted_m,
            apex_measured_m=measured_m,
            apex_uncertainty_m=sigma_m,
            error_m=None if measured_m is None or predicted_m is None else measured_m - predicted_m,
            vision_quality=quality,
            step_status=verdict.status,
            cycles=cycles,
            time_at_voltage_s=time_s,
            frame=f"frames/{name}.png" if keep else None,
        )
        row = self._close_cycle(row, plan, index)
        if verdict.aborts:
            guard.hv_off_now()  # HV first; the record follows
        if keep:
            self.recorder.save_frame(image, name)
        record = row.as_record()
        self.recorder.step(record)
        if self.live is not None:
            self.live.frame(image, measurement)  # a reference kept: a live page draws it
        self._rows.append(row)
        if self.on_step is not None:
            self.on_step(dict(record))
        if verdict.aborts:
            guard.abort(verdict.status.removeprefix("abort:"), verdict.why)
        if verdict.status != "ok" and self.unmeasured <= 1:
            guard.event("frame_warning", level="warning", step=step.index, status=verdict.status, detail=verdict.why)
        if measured_m is not None and predicted_m is not None:
            self.previous = (measured_m, predicted_m)

    def _close_cycle(self, row: FrameRow, plan: FramePlan | None, index: int) -> FrameRow:
        """On the frame that completes a measured cycle, add that cycle's amplitude and mean."""
        if plan is None or (index + 1) % plan.frames_per_cycle != 0:
            return row
        group = self._rows[len(self._rows) - (plan.frames_per_cycle - 1) :] + [row]
        measured = [r.apex_measured_m for r in group]
        predicted = [r.apex_predicted_m for r in group]
        cycle_values: dict[str, Any] = {"measured_cycle": index // plan.frames_per_cycle}
        if all(m is not None for m in measured):
            values = np.array(measured, dtype=float)
            cycle_values.update(cycle_amplitude_m=float(np.ptp(values)), cycle_mean_m=float(values.mean()))
        if all(p is not None for p in predicted):
            values = np.array(predicted, dtype=float)
            cycle_values.update(
                cycle_amplitude_predicted_m=float(np.ptp(values)), cycle_mean_predicted_m=float(values.mean())
            )
        return replace(row, **cycle_values)

    def _judge(self, step: CyclicStep, quality: str, measured_m: float | None, predicted_m: float | None) -> Verdict:
        """Rupture, deviation (the protocol's tolerances), or an unmeasured frame: ok, warn or abort."""
        safety, t = self.protocol.spec.safety, self.protocol.spec.tolerances
        if quality == "no_dome" and predicted_m is not None and predicted_m > safety.max_jump:
            return Verdict("abort:rupture", f"no dome in the frame where {predicted_m * 1e3:.2f} mm is predicted")
        if quality != "ok":
            self.unmeasured += 1
            limit = safety.max_unmeasured_steps * max(step.frames_per_cycle, 1)
            if self.unmeasured >= limit:
                why = f"{self.unmeasured} frames in a row without a measurement (last: vision quality {quality!r})"
                return Verdict("abort:vision_lost", why)
            return Verdict(f"warn:vision_{quality}", f"vision quality {quality!r}: frame not compared")
        self.unmeasured = 0
        if measured_m is None or predicted_m is None:
            return Verdict("warn:no_prediction", "the model gave no valid prediction at this voltage")
        if self.previous is not None:
            jump_m = (measured_m - self.previous[0]) - (predicted_m - self.previous[1])
            if not (abs(jump_m) <= safety.max_jump):
                why = f"apex jumped {jump_m * 1e3:+.2f} mm more than predicted since the last frame"
                return Verdict("abort:rupture", why)
        error_m = measured_m - predicted_m
        error_rel = error_m / predicted_m if predicted_m else None
        if _exceeds(error_m, error_rel, t.abort_abs, t.abort_rel):
            return Verdict("abort:deviation", f"error {error_m * 1e3:+.3f} mm beyond the abort tolerance")
        if _exceeds(error_m, error_rel, t.warn_abs, t.warn_rel):
            return Verdict("warn:deviation", f"error {error_m * 1e3:+.3f} mm beyond the warn tolerance")
        return Verdict()

    def _summarize(self, step: CyclicStep) -> None:
        """The step's summary (amplitude, drift, hysteresis, creep) into run.json and an event; one live line."""
        summary = step_summary(step, self._rows)
        self.summaries.append(summary)
        self.recorder.update(step_summaries=list(self.summaries))
        self.guard.event("step_summary", **summary)
        if self.live is not None and self._rows:
            self.live.step(self._rows[-1].as_record(), self.guard.now())


def _exceeds(error_m: float, error_rel: float | None, abs_m: float | None, rel: float | None) -> bool:
    """True when the error exceeds every threshold given (none given: never)."""
    if abs_m is None and rel is None:
        return False
    if abs_m is not None and not (abs(error_m) > abs_m):
        return False
    return rel is None or (error_rel is not None and abs(error_rel) > rel)


def _finite(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def run_cyclic(
    protocol: CyclicProtocol,
    bench: BenchRole,
    recorder: Recorder,
    clock: Clock,
    stop_event: threading.Event,
    **options: Any,
) -> RunResult:
    """Run `protocol` on the open `bench` (pre-flighted by the caller), recording into `recorder`."""
    return CyclicLoop(protocol, bench, recorder, clock, stop_event, **options).run()
