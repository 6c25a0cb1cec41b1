"""Protocol files: what a run does, as validated data (TOML in, SI floats and Steps out).

A protocol names the specimen (or a material file for its modulus), one or more cases
(a pipe radius and a pressure each), the voltage steps, their timing, the tolerances
that warn or abort, and the safety margins. `load_protocol(path)` reports every problem
at once as `FILE: field = VALUE: message`; `Protocol.steps()` expands it into the flat
list of steps the pre-flight checks and the runner executes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field, field_validator, model_validator

from dea_bench.core.fileio import FILE_MODEL_CONFIG, load_model, read_toml
from dea_bench.core.ranges import (
    MAX_PRESSURE_PA,
    MAX_STEPS,
)
from dea_bench.core.timing import BenchTiming
from dea_bench.core.units import Pressure
from dea_bench.model.membrane import Membrane
from dea_bench.protocols.common import MetadataSpec, VoltageSpec
from dea_bench.protocols.specimen import (
    Case,
    CaseSpec,
    FramePolicy,
    PressureSpec,
    SafetySpec,
    SpecimenSpec,
    Step,
    Tolerances,
    case_gaps,
    cases_of,
    implausible_band_note,
    known_model,
    material_thickness_note,
    resolve_material,
    specimen_membrane,
)


class ProtocolFile(BaseModel):
    """The whole protocol file, as written (units parsed to SI)."""

    model_config = FILE_MODEL_CONFIG

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9._-]+$")
    description: str = Field(default="", max_length=10_000)
    kind: Literal["balloon"] = "balloon"
    model: str = "neo-hookean"
    pressure: Pressure | None = Field(
        default=None, gt=0, le=MAX_PRESSURE_PA, description="default pressure for every case"
    )
    frames_per_step: int = Field(default=5, ge=1, le=1000)
    # Live calibration (dea_bench.protocols.balloon.calibration): fit the specimen's modulus after the
    # first measured step of each case ("first-step"), once on the first case and carried to the
    # others ("first-case"), after every one ("running"), or never.
    calibrate: Literal["first-step", "first-case", "none", "running"] = "first-step"
    # The water column inside the dome (model/water.py); None: from the bench's pressure_head.medium.
    water_column: bool | None = None
    frames: str = Field(
        default="auto",
        pattern=r"^(auto|all|on_warning|none|every [1-9][0-9]{0,5})$",
        description='which steps keep a frame: "auto", "all", "every N", "on_warning" or "none"',
    )
    frames_overlay: bool = Field(default=False, description="keep beside each kept frame what the vision found on it")
    specimen: SpecimenSpec
    cases: list[CaseSpec] = Field(default_factory=list, max_length=1000)
    voltage: VoltageSpec
    tolerances: Tolerances = Field(default_factory=Tolerances)
    safety: SafetySpec = Field(default_factory=SafetySpec)
    settling: PressureSpec = Field(default_factory=PressureSpec)
    metadata: MetadataSpec = Field(default_factory=MetadataSpec)

    @field_validator("model")
    @classmethod
    def _known_model(cls, value: str) -> str:
        return known_model(value)

    @model_validator(mode="after")
    def _cases_complete(self) -> ProtocolFile:
        cases = self.cases or [CaseSpec()]
        missing = case_gaps(self)
        if missing:
            raise ValueError("; ".join(missing))
        total = len(cases) * self.voltage.step_count()
        if not (total <= MAX_STEPS):
            raise ValueError(
                f"{len(cases)} case(s) x {self.voltage.step_count()} voltage steps = {total} steps, "
                f"more than {MAX_STEPS} in one protocol"
            )
        return self


@dataclass(frozen=True)
class BalloonProtocol:
    """A validated protocol, with its file text and the resolved modulus."""

    spec: ProtocolFile
    path: Path
    text: str
    youngs_modulus_pa: float
    youngs_modulus_uncertainty_pa: float | None = None
    modulus_source: str = ""
    material_thicknesses_m: tuple[float, ...] = ()  # the t0 its material file's E assumed, m
    material_thickness_tolerance: float | None = None  # their relative 1 sigma

    @property
    def name(self) -> str:
        """Return the protocol's name."""
        return self.spec.name

    @property
    def model(self) -> str:
        """Return the prediction model's name."""
        return self.spec.model

    def notes(self) -> list[str]:
        """Return what `dea-bench check` should say about the protocol beyond its problems:
        a material file whose E assumed another thickness than the specimen's; a band whose
        modulus tolerance is below what the thickness E was measured with allows
        (`implausible_band_note`); a live calibration per case where each case has one step
        (each point would be its own fit)."""
        note = material_thickness_note(
            self.spec.specimen, self.material_thicknesses_m, self.material_thickness_tolerance
        )
        notes = [note] if note else []
        specimen = self.spec.specimen
        modulus_tolerance = specimen.modulus_tolerance
        if modulus_tolerance is None and self.youngs_modulus_uncertainty_pa:  # the band's, as calibration.Tolerances
            modulus_tolerance = self.youngs_modulus_uncertainty_pa / self.youngs_modulus_pa
        narrow = implausible_band_note(
            float(modulus_tolerance or 0.0),
            float(specimen.thickness_tolerance or 0.0),
            specimen.material is not None,
            self.material_thickness_tolerance,
        )
        if narrow:
            notes.append(narrow)
        if self.spec.calibrate == "first-step" and self.spec.voltage.step_count() == 1 and len(self.cases()) > 1:
            notes.append(
                f'{self.path}: calibrate = "first-step" fits each case on its one step, so no case tests the '
                'calibration: calibrate = "first-case" fits the first case and tests the others'
            )
        return notes

    def cases(self) -> list[Case]:
        """The cases in run order, defaults filled in."""
        return cases_of(self.spec)

    def membrane(self, radius_m: float) -> Membrane:
        """The specimen as a Membrane clamped at `radius_m` (m)."""
        return specimen_membrane(self.spec.specimen, self.youngs_modulus_pa, radius_m)

    def steps(self) -> list[Step]:
        """Return every step of the run in order: each case, then its voltage sequence."""
        voltages_v = self.spec.voltage.sequence_v()
        steps: list[Step] = []
        for case in self.cases():
            for voltage_v in voltages_v:
                steps.append(
                    Step(
                        index=len(steps),
                        case=case.index,
                        radius_m=case.radius_m,
                        pressure_pa=case.pressure_pa,
                        voltage_v=voltage_v,
                        dwell_s=self.spec.voltage.dwell,
                        frames=self.spec.frames_per_step,
                    )
                )
        return steps

    def ramp_time_s(self, from_v: float, to_v: float) -> float:
        """Return the time in s to ramp between two voltages at the protocol's rate."""
        return abs(to_v - from_v) / self.spec.voltage.ramp_rate

    def planned_step_times_s(self, timing: BenchTiming | None = None) -> list[float]:
        """Return, per step, the bench time in s planned up to its end: the ramps, the
        dwells, each case's pressure (the reservoir's move at the bench's speed, its own
        settling and the protocol's) and, with a bench's `timing`, the frames' grabs."""
        timing = timing or BenchTiming()
        total_s = 0.0
        previous_v = 0.0
        previous_case = None
        head_m = timing.head_start_m
        ends = []
        for step in self.steps():
            if step.case != previous_case:  # the runner goes to 0 V before a new pressure
                height_m = step.pressure_pa / (timing.water_density_kg_m3 * timing.gravity_m_s2)
                move_s = abs(height_m - head_m) / timing.head_speed_m_per_s if timing.head_speed_m_per_s else 0.0
                total_s += self.ramp_time_s(previous_v, 0.0) + move_s + timing.head_settle_s
                total_s += self.spec.settling.settle
                previous_v, previous_case, head_m = 0.0, step.case, height_m
            total_s += self.ramp_time_s(previous_v, step.voltage_v) + step.dwell_s + step.frames * timing.frame_s
            previous_v = step.voltage_v
            ends.append(total_s)
        return ends

    def estimated_duration_s(self, timing: BenchTiming | None = None) -> float:
        """Return the planned bench time in s of a whole run, the final ramp down included."""
        ends = self.planned_step_times_s(timing)
        last_v = self.steps()[-1].voltage_v
        return (ends[-1] if ends else 0.0) + self.ramp_time_s(last_v, 0.0)

    def frame_policy(self) -> FramePolicy:
        """Which steps keep their frame in the record (see `FramePolicy`)."""
        return FramePolicy.parse(self.spec.frames, len(self.cases()) * self.spec.voltage.step_count())

    def metadata_json(self) -> dict[str, object]:
        """Return the `[metadata]` section for the run record."""
        return self.spec.metadata.to_json()

    def specimen_json(self) -> dict[str, object]:
        """Return the specimen for the run record, in SI with units in the keys."""
        specimen = self.spec.specimen
        return {
            "thickness_m": specimen.thickness,
            "youngs_modulus_pa": self.youngs_modulus_pa,
            "youngs_modulus_uncertainty_pa": self.youngs_modulus_uncertainty_pa,
            "modulus_source": self.modulus_source,
            "material_thickness_m": list(self.material_thicknesses_m) or None,
            "material_thickness_tolerance": self.material_thickness_tolerance,
            "notes": self.notes(),
            "poisson_ratio": specimen.poisson_ratio,
            "permittivity_rel": specimen.permittivity_rel,
            "cases": [{"radius_m": c.radius_m, "pressure_pa": c.pressure_pa, "label": c.label} for c in self.cases()],
        }


def load_protocol(path: Path | str) -> BalloonProtocol:
    """Load and validate a protocol file; ConfigError lists every problem (file, field, value)."""
    path = Path(path)
    raw = read_toml(path)
    text = path.read_text(encoding="utf-8")
    spec = load_model(path, ProtocolFile, raw)
    resolved = resolve_material(path, spec.specimen)
    return BalloonProtocol(
        spec,
        path,
        text,
        resolved.modulus_pa,
        resolved.uncertainty_pa,
        resolved.source,
        resolved.material_thicknesses_m,
        resolved.material_thickness_tolerance,
    )
