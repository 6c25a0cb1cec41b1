"""Run a uniaxial study on a Bench: mount, measure unloaded, load, then off/on at each voltage.

For each strip the operator mounts it with the HV off; the camera measures the unloaded
electrode (l1 x l2, for t_off by Eq. 2), the operator hangs the weight, and then at each
voltage step the electrode is measured off (0 V) and on (the step voltage, reached by a
rate-limited ramp and held for the dwell). Each step is one row of steps.csv with both
widths off and on, the strain (Eq. 2) and V^2/t^2. At the end the study is fitted
(`analysis`) and the material file written (`material`).

The loop says what to do; the `BenchGuard` (`dea_bench.safety.guard`), shared with the balloon
runner, does the ramps, the safety polls (current, voltage monitor, stop request,
SIGTERM), the immediate HV-off on any abort and the `finally` that makes the whole bench
safe.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from dea_bench.bench.identity import run_record_fields
from dea_bench.core.clock import Clock
from dea_bench.core.errors import ModelInputError
from dea_bench.protocols.uniaxial.analysis import (
    StudyFit,
    analyse_study,
    loaded_thickness_m,
    points_from_rows,
    step_strain,
)
from dea_bench.protocols.uniaxial.material import (
    MaterialRecord,
    SourceSummary,
    StudyFitRecord,
    StudyRecord,
    write_material,
)
from dea_bench.protocols.uniaxial.protocol import Sample, UniaxialProtocol, UniaxialStep
from dea_bench.run.live import guarded_callback
from dea_bench.run.record import Recorder
from dea_bench.safety.guard import BenchGuard, Readings, RunResult, calibration_record
from dea_bench.safety.roles import BenchRole, LiveRole
from dea_bench.safety.watchdog_check import current_monitor_problems
from dea_bench.vision.electrode import ElectrodeMeasurement, measure_electrode_frames

log = logging.getLogger(__name__)

COLUMNS = (
    "time_s",
    "step",
    "case",  # the sample's index (the live display's column)
    "sample",
    "repeat",
    "thickness_m",
    "thickness_uncertainty_m",  # the stated 1-sigma uncertainty of thickness_m
    "thickness_off_m",
    "voltage_set_v",
    "voltage_monitor_v",
    "current_a",
    "width1_unloaded_px",
    "width2_unloaded_px",
    "width1_off_px",
    "width2_off_px",
    "width1_on_px",
    "width2_on_px",
    "width_uncertainty_px",
    "thickness_strain",
    "thickness_strain_uncertainty",
    "v2_over_t2_v2_per_m2",
    "quality",
    "step_status",
    "frame",
)


class Operator(Protocol):
    """The hands at the rig: mount a strip, hang and remove its weight (HV is off for each)."""

    def mount(self, sample_id: str, nominal_thickness_m: float) -> None:
        """Mount the strip `sample_id` without its weight."""
        ...

    def hang_load(self, mass_kg: float | None, prestretch: float | None) -> None:
        """Hang the weight on the mounted strip."""
        ...

    def unload(self) -> None:
        """Take the weight off (before the strip is removed)."""
        ...


class PromptOperator:
    """An operator asked at the terminal; each prompt waits for Enter."""

    def __init__(self, ask: Callable[[str], str] = input) -> None:
        self.ask = ask

    def mount(self, sample_id: str, nominal_thickness_m: float) -> None:
        """Ask for the strip to be mounted, unloaded, electrode in view."""
        self.ask(
            f"HV is off. Mount strip {sample_id} ({nominal_thickness_m * 1e6:g} um) WITHOUT its weight, "
            "electrode in view, then press Enter: "
        )

    def hang_load(self, mass_kg: float | None, prestretch: float | None) -> None:
        """Ask for the weight."""
        what = f"the {mass_kg * 1e3:g} g weight" if mass_kg is not None else "the weight"
        if prestretch is not None:
            what += f" (stretch {prestretch:g})"
        self.ask(f"HV is off. Hang {what} on the strip, let it settle, then press Enter: ")

    def unload(self) -> None:
        """Ask for the weight to come off."""
        self.ask("HV is off. Take the weight off the strip, then press Enter: ")


@dataclass
class UniaxialRunResult:
    """How the run ended, and the study's fit when it completed."""

    result: RunResult
    fit: StudyFit | None
    material_paths: list[str]


class UniaxialLoop:
    """The uniaxial study: per strip mount, measure unloaded, load; per step off, on, record."""

    def __init__(
        self,
        protocol: UniaxialProtocol,
        bench: BenchRole,
        recorder: Recorder,
        clock: Clock,
        stop_event: threading.Event,
        live: LiveRole | None,
        operator: Operator,
        measure: Callable[[list[Any]], ElectrodeMeasurement],
        simulated: bool,
        material_paths: list[Any],
        on_step: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.guard = BenchGuard.for_protocol(bench, clock, recorder, stop_event, protocol.spec, live)
        self.on_step = guarded_callback(on_step)
        self.protocol = protocol
        self.recorder = recorder
        self.live = self.guard.live  # the guard's safe wrapper of the display
        self.operator = operator
        self.measure = measure
        self.simulated = simulated
        self.material_targets = list(material_paths)
        self.steps = protocol.steps()
        self.steps_completed = 0
        self.rows: list[dict[str, Any]] = []
        self.fit: StudyFit | None = None
        self.material_paths: list[str] = []
        self.sample: Sample | None = None
        self.unloaded: ElectrodeMeasurement | None = None
        self.off: ElectrodeMeasurement | None = None
        self.thickness_off_m = math.nan

    def run(self) -> RunResult:
        """Run the study; always end with the bench made safe and the record closed."""
        return self.guard.run(self._start_record, self._execute, self._finish)

    # ---- the run --------------------------------------------------------------------
    def _start_record(self) -> None:
        guard = self.guard
        self.recorder.start(
            protocol_name=self.protocol.name,
            model=self.protocol.model,
            specimen=self.protocol.specimen_json(),
            calibration=calibration_record(guard.bench),
            limits={"current_limit_a": guard.current_limit_a, **self.protocol.spec.safety.model_dump()},
            tolerances={},  # the study predicts nothing per step: no deviation tolerances
            steps_planned=len(self.steps),
            estimated_duration_s=self.protocol.estimated_duration_s(),
            bench_time_start_s=guard.now(),
            **run_record_fields(guard.bench),
        )

    def _finish(self, status: str, reason: str, detail: str, failures: list[str]) -> RunResult:
        return self.guard.close_out(status, reason, detail, failures, self.steps_completed, len(self.steps))

    def _execute(self) -> str:
        guard = self.guard
        if self.live is not None:
            self.live.start(len(self.steps), self.protocol.estimated_duration_s(), guard.now())
        for step in self.steps:
            if self.sample is None or step.sample.index != self.sample.index:
                self._mount(step.sample)
            if step.measure_off:
                guard.ramp_to(0.0)
                guard.wait(step.dwell_s)
                self.off, _ = self._measure_state(step.frames)
                self.thickness_off_m = self._loaded_thickness_m()
            self._check_field(step)
            guard.ramp_to(step.voltage_v)
            guard.wait(step.dwell_s)
            on, readings = self._measure_state(step.frames)
            self._record(step, on, readings)
            self.steps_completed += 1
        guard.ramp_to(0.0)
        guard.disable()
        if self.sample is not None:
            self.operator.unload()
        guard.event("completed", steps=self.steps_completed)
        self._analyse()
        return f"all {len(self.steps)} steps measured"

    def _mount(self, sample: Sample) -> None:
        """HV to 0 and off; the operator swaps the strip; measure it unloaded; hang the weight."""
        guard = self.guard
        guard.ramp_to(0.0)
        guard.disable()  # off, not only 0 V: the operator may now touch the rig
        if self.sample is not None:
            self.operator.unload()
        guard.event("sample_mount", sample=sample.sample_id, thickness_m=sample.thickness_m)
        self.operator.mount(sample.sample_id, sample.thickness_m)
        self.sample = sample
        spec = self.protocol.spec
        self.unloaded = None
        self.thickness_off_m = sample.thickness_m
        if spec.load.reference == "unloaded":
            guard.wait(spec.voltage.dwell)
            self.unloaded, _ = self._measure_state(spec.frames_per_step)
            self._save_last_frame(f"{sample.sample_id}-unloaded")
            if not self.unloaded.ok:
                guard.event(
                    "unloaded_not_measured",
                    level="warning",
                    sample=sample.sample_id,
                    quality=self.unloaded.quality,
                    detail="t_off falls back to the nominal thickness",
                )
        self.operator.hang_load(spec.load.mass, spec.load.prestretch)
        guard.event("load_hung", sample=sample.sample_id, mass_kg=spec.load.mass, prestretch=spec.load.prestretch)
        guard.wait(spec.voltage.dwell)
        self._look_before_energizing(sample)

    def _look_before_energizing(self, sample: Sample) -> None:
        """No energizing blind: with the strip loaded and the HV off, one frame at 0 kV must show
        a measurable electrode, or the run stops here (`vision_blind`) before any HV."""
        guard = self.guard
        look = self.measure(guard.grab(1))
        guard.event("frame_at_0kv", sample=sample.sample_id, vision_quality=look.quality)
        if not look.ok:
            guard.abort(
                "vision_blind",
                f"the camera's frame at 0 kV shows no measurable electrode on {sample.sample_id} "
                f"(quality {look.quality!r}): HV not enabled; fix the view or the [camera] section",
            )

    def _measure_state(self, frames: int) -> tuple[ElectrodeMeasurement, Readings]:
        """Grab `frames`, poll safety, measure the electrode; return it and the poll's readings."""
        images = self.guard.grab(frames)
        readings = self.guard.poll()
        measurement = self.measure(images)
        if self.live is not None:
            self.live.frame(images[-1], None)  # the strip as grabbed: a live page shows it
        return measurement, readings

    def _save_last_frame(self, name: str) -> None:
        image = self.guard.last_image
        if image is not None:  # grab() keeps the last frame of every measurement
            self.recorder.save_frame(image, name)

    def _loaded_thickness_m(self) -> float:
        """Return t_off by Eq. 2 from the unloaded and off electrodes, or t0 without them, m."""
        off, unloaded = self.off, self.unloaded
        assert self.sample is not None
        if off is not None and off.ok and unloaded is not None and unloaded.ok:
            return loaded_thickness_m(
                self.sample.thickness_m, unloaded.width_px, unloaded.height_px, off.width_px, off.height_px
            )
        return self.sample.thickness_m

    def _check_field(self, step: UniaxialStep) -> None:
        """Abort before the ramp if V / t_off is over the limit (t_off may be thinner than planned)."""
        limit = self.protocol.spec.safety.max_field
        field = step.voltage_v / self.thickness_off_m
        if not (field <= limit):
            self.guard.abort(
                "max_field",
                f"{step.voltage_v:.0f} V on {self.thickness_off_m * 1e6:.1f} um is "
                f"{field / 1e6:.1f} V/um, over max_field {limit / 1e6:.1f} V/um",
            )

    def _record(self, step: UniaxialStep, on: ElectrodeMeasurement, readings: Readings) -> None:
        """Compute t_off, s_t and V^2/t^2 from the measurements and write the row."""
        off = self.off
        assert off is not None and self.sample is not None
        thickness_off_m = self.thickness_off_m
        unloaded = self.unloaded
        strain = strain_sigma = None
        quality = off.quality if not off.ok else on.quality
        if off.ok and on.ok:
            sigma1 = max(off.width_uncertainty_px, on.width_uncertainty_px)
            sigma2 = max(off.height_uncertainty_px, on.height_uncertainty_px)
            strain, strain_sigma = step_strain(off.width_px, off.height_px, on.width_px, on.height_px, sigma1, sigma2)
        frame_name = f"step-{step.index:04d}-on"
        row = {
            "time_s": self.guard.now(),
            "step": step.index,
            "case": self.sample.index,
            "sample": self.sample.sample_id,
            "repeat": step.repeat,
            "thickness_m": self.sample.thickness_m,
            "thickness_uncertainty_m": self.sample.thickness_uncertainty_m,
            "thickness_off_m": thickness_off_m,
            "voltage_set_v": step.voltage_v,
            "voltage_monitor_v": readings.monitor_v,
            "current_a": readings.current_a,
            "width1_unloaded_px": unloaded.width_px if unloaded is not None and unloaded.ok else None,
            "width2_unloaded_px": unloaded.height_px if unloaded is not None and unloaded.ok else None,
            "width1_off_px": off.width_px if off.ok else None,
            "width2_off_px": off.height_px if off.ok else None,
            "width1_on_px": on.width_px if on.ok else None,
            "width2_on_px": on.height_px if on.ok else None,
            "width_uncertainty_px": on.width_uncertainty_px if on.ok else None,
            "thickness_strain": strain,
            "thickness_strain_uncertainty": strain_sigma,
            "v2_over_t2_v2_per_m2": (step.voltage_v / thickness_off_m) ** 2,
            "quality": quality,
            "step_status": "ok" if quality == "ok" else f"warn:vision_{quality}",
            "frame": f"frames/{frame_name}.png",
        }
        self._save_last_frame(frame_name)
        self.recorder.step(row)
        self.rows.append(row)
        if self.live is not None:
            self.live.step(row, self.guard.now())
        if self.on_step is not None:
            self.on_step(dict(row))
        if quality != "ok":
            self.guard.event("step_warning", level="warning", step=step.index, status=row["step_status"])

    # ---- the end --------------------------------------------------------------------
    def _analyse(self) -> None:
        """Fit the study; write the material file(s); record the fit in run.json."""
        spec = self.protocol.spec
        try:
            fit = analyse_study(points_from_rows(self.rows), spec.permittivity_rel, spec.analysis.outlier_sigma)
        except ModelInputError as exc:
            self.guard.event("analysis_failed", level="error", detail=str(exc))
            return
        self.fit = fit
        material = material_record(self.protocol, fit, str(self.recorder.run_dir), self.simulated)
        for path in self.material_targets:
            self.material_paths.append(str(write_material(path, material, _HEADER)))
        self.recorder.update(analysis=fit_json(fit), material_files=self.material_paths)
        self.guard.event(
            "material_written",
            paths=self.material_paths,
            youngs_modulus_pa=fit.youngs_modulus_pa,
            uncertainty_pa=fit.uncertainty_pa,
            statistical_uncertainty_pa=fit.statistical_uncertainty_pa,
            thickness_uncertainty_pa=fit.thickness_uncertainty_pa,
        )


_HEADER = "Written by dea-bench from a uniaxial study (Eq. 2 widths, Eq. 1 fit); see [material.study]."


def material_record(protocol: UniaxialProtocol, fit: StudyFit, run_dir: str, simulated: bool) -> MaterialRecord:
    """Return the material file's content for the study's fit."""
    date = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    thicknesses = sorted(fit.per_thickness)
    samples = list(fit.per_sample)
    basis = (
        "loaded t_off from the unloaded electrode (Eq. 2)"
        if protocol.spec.load.reference == "unloaded"
        else "nominal t0"
    )
    fits = [
        StudyFitRecord(
            thickness=None,
            youngs_modulus=fit.overall.youngs_modulus_pa,
            standard_error=fit.overall.standard_error_pa,
            uncertainty=fit.uncertainty_pa,
            thickness_tolerance=fit.thickness_tolerance,
            slope_m2_per_v2=fit.overall.slope_m2_per_v2,
            n_points=fit.overall.n_points,
        )
    ]
    for t, f in fit.per_thickness.items():
        tolerance = fit.per_thickness_tolerance.get(t, 0.0)
        fits.append(
            StudyFitRecord(
                thickness=t,
                youngs_modulus=f.youngs_modulus_pa,
                standard_error=f.standard_error_pa,
                uncertainty=math.hypot(f.standard_error_pa, 2.0 * tolerance * f.youngs_modulus_pa),
                thickness_tolerance=tolerance,
                slope_m2_per_v2=f.slope_m2_per_v2,
                n_points=f.n_points,
            )
        )
    study = StudyRecord(
        name=protocol.name,
        date=date,
        run_dir=run_dir,
        simulated=simulated,
        thicknesses=thicknesses,
        samples=samples,
        n_points=fit.n_points_used,
        n_outliers=len(fit.outliers),
        n_excluded=len(fit.excluded),
        thickness_basis=basis,
        fit="least squares of s_t on V^2/t^2 through the origin; E = eps_r eps0 / slope",
        between_sample_sem=fit.between_sample_sem_pa,
        statistical_uncertainty=fit.statistical_uncertainty_pa,
        thickness_uncertainty=fit.thickness_uncertainty_pa,
        fits=fits,
    )
    source = SourceSummary(protocol.name, date, run_dir, thicknesses, len(samples), fit.n_points_used, simulated)
    return MaterialRecord(
        name=protocol.spec.material_name,
        youngs_modulus=fit.youngs_modulus_pa,
        youngs_modulus_uncertainty=fit.uncertainty_pa,
        thickness=thicknesses,
        thickness_tolerance=fit.thickness_tolerance,
        permittivity_rel=protocol.spec.permittivity_rel,
        source=source.text(),
        study=study,
    )


def fit_json(fit: StudyFit) -> dict[str, Any]:
    """Return the study's fit for run.json."""
    return {
        "youngs_modulus_pa": fit.youngs_modulus_pa,
        "uncertainty_pa": fit.uncertainty_pa,
        "statistical_uncertainty_pa": fit.statistical_uncertainty_pa,
        "thickness_uncertainty_pa": fit.thickness_uncertainty_pa,
        "thickness_tolerance": fit.thickness_tolerance,
        "uncertainty": fit.uncertainty_text(),
        "overall": fit.overall.to_json(),
        "per_thickness": [
            {"thickness_m": t, "thickness_tolerance": fit.per_thickness_tolerance.get(t), **f.to_json()}
            for t, f in fit.per_thickness.items()
        ],
        "per_sample": [
            {"sample": s, "thickness_tolerance": fit.per_sample_tolerance.get(s), **f.to_json()}
            for s, f in fit.per_sample.items()
        ],
        "between_sample_sem_pa": fit.between_sample_sem_pa,
        "outlier_steps": fit.outliers,
        "excluded": {str(k): v for k, v in fit.excluded.items()},
        "n_points_used": fit.n_points_used,
    }


def run_uniaxial(
    protocol: UniaxialProtocol,
    bench: BenchRole,
    recorder: Recorder,
    clock: Clock,
    stop_event: threading.Event,
    *,
    operator: Operator,
    live: LiveRole | None = None,
    measure: Callable[[list[Any]], ElectrodeMeasurement] = measure_electrode_frames,
    simulated: bool = False,
    material_paths: list[Any] | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> UniaxialRunResult:
    """Run the study on `bench`, recording into `recorder` (made with `columns=COLUMNS`);
    `on_step(row)` hears each recorded row (a dict, SI) as it is written.

    On completion the study is fitted and the material file written to each of
    `material_paths` (default: the run folder's material.toml); `simulated` marks its source.
    """
    if tuple(recorder.columns) != COLUMNS:
        raise ValueError(
            "the uniaxial run needs a Recorder made with columns=dea_bench.protocols.uniaxial.loop.COLUMNS"
        )
    paths = material_paths if material_paths is not None else [recorder.run_dir / "material.toml"]
    run = UniaxialLoop(protocol, bench, recorder, clock, stop_event, live, operator, measure, simulated, paths, on_step)
    result = run.run()
    return UniaxialRunResult(result, run.fit, run.material_paths)


def preflight_problems(protocol: UniaxialProtocol, config: Any) -> list[str]:
    """Return every reason the study may not run on the bench `config` (field, amplifier range,
    a current monitor for the watchdog)."""
    amplifier = getattr(config, "amplifier", None)
    problems = protocol.max_field_problems(getattr(amplifier, "max_output_v", None))
    return problems + current_monitor_problems(config)[0]


def simulated_rig(bench: Any, clock: Clock) -> tuple[Any, Operator]:
    """Put a simulated strip in front of a simulated bench; return (camera, operator).

    The strip sees the bench plant's true HV output (its slew and faults included); the
    bench file's [simulation] gives the truth's modulus, deviations, noise and seed.
    """
    from dea_bench.core.errors import InstrumentError
    from dea_bench.simulators.uniaxial import (
        SimulatedOperator,
        SimulatedUniaxialCamera,
        UniaxialPlant,
        UniaxialSimConfig,
    )

    plant = bench.plant
    sim = bench.config.simulation
    scene = sim.camera
    config = UniaxialSimConfig(
        youngs_modulus_pa=sim.specimen_youngs_modulus_pa,
        modulus_deviation=sim.modulus_factor - 1.0,
        thickness_deviation=sim.thickness_factor - 1.0,
        noise_std=scene.noise_std,
        blur_px=scene.blur_px,
        lighting="uniform" if scene.lighting == "uniform" else "gradient",
        seed=sim.seed,
    )
    strip = UniaxialPlant(config, lambda: float(plant.hv_output_v))

    def before_grab() -> None:
        plant.count_command("camera")
        if plant.faults.camera_lost:
            raise InstrumentError("simulated camera: no frame (the camera stopped delivering)")

    return SimulatedUniaxialCamera(strip, clock, before_grab), SimulatedOperator(strip)
