"""Cyclic protocol files (`kind = "cyclic"`): waves and DC holds on an inflated membrane.

The membrane, its cases and margins are the balloon's tables (`dea_bench.protocols.specimen`);
instead of `[voltage]` steps a cyclic protocol lists `[[steps]]`, each a wave (square,
sine, triangle or ramp between a low and a high level, at a frequency, for a count of
cycles or a duration) or a DC hold (a level for a duration: creep). `[voltage]` keeps
only the DC ramp's rate and increment (to a hold's level and down). `repeats` runs the
step list again (a lifetime test cycles until the specimen breaks down or the list ends).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field, field_validator, model_validator

from dea_bench.core.fileio import FILE_MODEL_CONFIG, load_model, read_toml
from dea_bench.core.ranges import MAX_PRESSURE_PA, MAX_STEPS, MAX_VOLTAGE_V, MAX_WAIT_S
from dea_bench.core.timing import BenchTiming
from dea_bench.core.units import Duration, Frequency, Voltage, VoltageRate
from dea_bench.core.units import Pressure as PressureQ
from dea_bench.drivers.function_generator import BURST_CYCLES_RANGE
from dea_bench.drivers.hv_output import Wave
from dea_bench.model.membrane import Membrane
from dea_bench.protocols.common import MetadataSpec
from dea_bench.protocols.specimen import (
    Case,
    CaseSpec,
    PressureSpec,
    SafetySpec,
    SpecimenSpec,
    Step,
    Tolerances,
    case_gaps,
    cases_of,
    known_model,
    resolve_modulus,
    specimen_membrane,
)

# The frequencies a cyclic step may ask for, Hz: DEA actuation and lifetime tests run at
# 0.01-20 Hz; the ends leave room on both sides, and the pre-flight checks the bench's own.
FREQUENCY_RANGE_HZ = (1e-3, 100.0)
# What the file calls each shape, and the AFG3000 shape that makes it.
SHAPES = {"square": "SQU", "sine": "SIN", "triangle": "RAMP", "ramp": "RAMP"}
# A step's frames per cycle (the phases at which the apex is measured).
FRAMES_PER_CYCLE_RANGE = (2, 64)


class RampSpec(BaseModel):
    """`[voltage]` of a cyclic protocol: the DC ramp between holds (and to 0 V at the end)."""

    model_config = FILE_MODEL_CONFIG

    ramp_rate: VoltageRate = Field(default=500.0, ge=1.0, le=1e6, description="V/s between DC levels")
    ramp_step: Voltage = Field(default=50.0, ge=1.0, le=MAX_VOLTAGE_V, description="largest ramp increment, V")


class CyclicStepSpec(BaseModel):
    """One `[[steps]]` table: a wave (`waveform` square|sine|triangle|ramp) or a DC hold (`dc`)."""

    model_config = FILE_MODEL_CONFIG

    waveform: Literal["square", "sine", "triangle", "ramp", "dc"]
    low: Voltage = Field(default=0.0, ge=0.0, le=MAX_VOLTAGE_V, description="a wave's low level, V")
    high: Voltage | None = Field(default=None, gt=0.0, le=MAX_VOLTAGE_V, description="a wave's high level, V")
    level: Voltage | None = Field(default=None, ge=0.0, le=MAX_VOLTAGE_V, description="a DC hold's level, V")
    frequency: Frequency | None = Field(default=None, ge=FREQUENCY_RANGE_HZ[0], le=FREQUENCY_RANGE_HZ[1])
    duty: float = Field(default=0.5, gt=0.0, lt=1.0, description="a square's fraction of the period high")
    symmetry: float = Field(default=1.0, ge=0.0, le=1.0, description="a ramp's fraction of the period rising")
    cycles: int | None = Field(default=None, ge=BURST_CYCLES_RANGE[0], le=BURST_CYCLES_RANGE[1])
    duration: Duration | None = Field(default=None, gt=0.0, le=MAX_WAIT_S)
    frames_per_cycle: int = Field(default=8, ge=FRAMES_PER_CYCLE_RANGE[0], le=FRAMES_PER_CYCLE_RANGE[1])
    frame_interval: Duration = Field(default=1.0, gt=0.0, le=MAX_WAIT_S, description="a DC hold's time between frames")
    measure_every: int = Field(default=1, ge=1, le=1_000_000, description="measure one cycle in this many")
    label: str | None = None

    @model_validator(mode="after")
    def _complete(self) -> CyclicStepSpec:
        if self.waveform == "dc":
            extra = [name for name in ("high", "frequency", "cycles") if getattr(self, name) is not None]
            if extra:
                raise ValueError(f"a dc hold takes level and duration, not {', '.join(extra)}")
            if self.level is None or self.duration is None:
                raise ValueError('a dc hold needs level (e.g. "2kV") and duration (e.g. "10min")')
            return self
        if self.level is not None:
            raise ValueError("a wave takes low and high, not level")
        if self.high is None or self.frequency is None:
            raise ValueError(f'a {self.waveform} wave needs high (e.g. "2kV") and frequency (e.g. "1Hz")')
        if not (self.high > self.low):
            raise ValueError(f"high {self.high:g} V must be above low {self.low:g} V (the amplifier is positive only)")
        if (self.cycles is None) == (self.duration is None):
            raise ValueError("give exactly one of cycles (a count) or duration")
        if self.duration is not None:
            count = self.duration * self.frequency
            if not (BURST_CYCLES_RANGE[0] <= round(count) <= BURST_CYCLES_RANGE[1]):
                raise ValueError(
                    f"duration {self.duration:g} s at {self.frequency:g} Hz is {count:.4g} cycles, outside "
                    f"{BURST_CYCLES_RANGE[0]}..{BURST_CYCLES_RANGE[1]} per step (split it into steps)"
                )
        return self


class CyclicFile(BaseModel):
    """The whole cyclic protocol file, as written (units parsed to SI)."""

    model_config = FILE_MODEL_CONFIG

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9._-]+$")
    description: str = Field(default="", max_length=10_000)
    kind: Literal["cyclic"]
    model: str = "neo-hookean"
    pressure: PressureQ | None = Field(default=None, gt=0, le=MAX_PRESSURE_PA)
    water_column: bool | None = None
    relaxation_time: Duration | None = Field(
        default=None, gt=0.0, le=1e6, description="the elastomer's viscoelastic relaxation time, s, if known"
    )
    repeats: int = Field(default=1, ge=1, le=100_000, description="run the step list this many times")
    frames: Literal["all", "none", "on_warning"] = "on_warning"
    evidence_frames: int = Field(default=8, ge=0, le=100, description="last frames kept when a run aborts")
    specimen: SpecimenSpec
    cases: list[CaseSpec] = Field(default_factory=list, max_length=100)
    steps: list[CyclicStepSpec] = Field(min_length=1, max_length=1000)
    voltage: RampSpec = Field(default_factory=RampSpec)
    tolerances: Tolerances = Field(default_factory=Tolerances)
    safety: SafetySpec = Field(default_factory=SafetySpec)
    settling: PressureSpec = Field(default_factory=PressureSpec)
    metadata: MetadataSpec = Field(default_factory=MetadataSpec)

    @field_validator("model")
    @classmethod
    def _known_model(cls, value: str) -> str:
        return known_model(value)

    @model_validator(mode="after")
    def _cases_complete(self) -> CyclicFile:
        missing = case_gaps(self)
        if missing:
            raise ValueError("; ".join(missing))
        total = max(1, len(self.cases)) * len(self.steps) * self.repeats
        if not (total <= MAX_STEPS):
            raise ValueError(f"{total} steps (cases x steps x repeats), more than {MAX_STEPS} in one protocol")
        return self


@dataclass(frozen=True)
class CyclicStep:
    """One step of a run in SI: a wave (`wave`, cycles counted in it) or a DC hold (`wave` None)."""

    index: int
    case: int
    radius_m: float
    pressure_pa: float
    wave: Wave | None
    level_v: float  # a hold's level; a wave's peak
    duration_s: float  # a wave's cycles / f, or a hold's duration
    frames_per_cycle: int
    frame_interval_s: float
    measure_every: int
    waveform: str  # the file's name: "square", "sine", "triangle", "ramp" or "dc"
    label: str

    @property
    def peak_v(self) -> float:
        """The highest voltage of the step, V (the pre-flight's)."""
        return self.level_v


def _wave(spec: CyclicStepSpec, slew_v_per_s: float) -> Wave | None:
    if spec.waveform == "dc":
        return None
    assert spec.high is not None and spec.frequency is not None
    cycles = spec.cycles if spec.cycles is not None else round((spec.duration or 0.0) * spec.frequency)
    symmetry = 0.5 if spec.waveform == "triangle" else spec.symmetry
    return Wave(
        shape=SHAPES[spec.waveform],
        low_v=spec.low,
        high_v=spec.high,
        frequency_hz=spec.frequency,
        duty=spec.duty,
        symmetry=symmetry,
        cycles=cycles,
        slew_v_per_s=slew_v_per_s,
    )


@dataclass(frozen=True)
class CyclicProtocol:
    """A validated cyclic protocol, with its file text and the resolved modulus."""

    spec: CyclicFile
    path: Path
    text: str
    youngs_modulus_pa: float
    youngs_modulus_uncertainty_pa: float | None = None
    modulus_source: str = ""

    @property
    def name(self) -> str:
        """The protocol's name."""
        return self.spec.name

    @property
    def model(self) -> str:
        """The prediction model's name."""
        return self.spec.model

    def cases(self) -> list[Case]:
        """The cases in run order, defaults filled in."""
        return cases_of(self.spec)

    def membrane(self, radius_m: float) -> Membrane:
        """The specimen as a Membrane clamped at `radius_m` (m)."""
        return specimen_membrane(self.spec.specimen, self.youngs_modulus_pa, radius_m)

    def cyclic_steps(self, slew_v_per_s: float = math.inf) -> list[CyclicStep]:
        """Every step in run order: each case, then the step list `repeats` times. A square's
        edges slew at `slew_v_per_s` (the bench's amplifier)."""
        out: list[CyclicStep] = []
        for case in self.cases():
            for _ in range(self.spec.repeats):
                for spec in self.spec.steps:
                    wave = _wave(spec, slew_v_per_s)
                    if wave is None:
                        assert spec.level is not None and spec.duration is not None
                        level_v, duration_s = spec.level, spec.duration
                        label = spec.label or f"dc {level_v / 1e3:g} kV for {duration_s:g} s"
                    else:
                        level_v = wave.high_v
                        duration_s = (wave.cycles or 0) * wave.period_s
                        label = spec.label or (
                            f"{spec.waveform} {wave.low_v / 1e3:g}-{wave.high_v / 1e3:g} kV at "
                            f"{wave.frequency_hz:g} Hz x {wave.cycles}"
                        )
                    out.append(
                        CyclicStep(
                            index=len(out),
                            case=case.index,
                            radius_m=case.radius_m,
                            pressure_pa=case.pressure_pa,
                            wave=wave,
                            level_v=level_v,
                            duration_s=duration_s,
                            frames_per_cycle=spec.frames_per_cycle,
                            frame_interval_s=spec.frame_interval,
                            measure_every=spec.measure_every,
                            waveform=spec.waveform,
                            label=label,
                        )
                    )
        return out

    def steps(self) -> list[Step]:
        """Each step at its peak voltage, as the membrane's pre-flight checks it
        (`dea_bench.protocols.preflight`): every level a wave passes lies between 0 V and its peak."""
        return [
            Step(s.index, s.case, s.radius_m, s.pressure_pa, s.peak_v, s.duration_s, 1) for s in self.cyclic_steps()
        ]

    def ramp_time_s(self, from_v: float, to_v: float) -> float:
        """The DC ramp's time between two levels at the protocol's rate, s."""
        return abs(to_v - from_v) / self.spec.voltage.ramp_rate

    def estimated_duration_s(self, timing: BenchTiming | None = None) -> float:
        """The planned bench time of a whole run, s: pressures, ramps, holds and waves."""
        timing = timing or BenchTiming()
        total_s, previous_case, head_m, level_v = 0.0, None, timing.head_start_m, 0.0
        for step in self.cyclic_steps():
            if step.case != previous_case:
                height_m = step.pressure_pa / (timing.water_density_kg_m3 * timing.gravity_m_s2)
                move_s = abs(height_m - head_m) / timing.head_speed_m_per_s if timing.head_speed_m_per_s else 0.0
                total_s += self.ramp_time_s(level_v, 0.0) + move_s + timing.head_settle_s + self.spec.settling.settle
                previous_case, head_m, level_v = step.case, height_m, 0.0
            if step.wave is None:
                total_s += self.ramp_time_s(level_v, step.level_v) + step.duration_s
                level_v = step.level_v
            else:
                total_s += self.ramp_time_s(level_v, 0.0) + step.duration_s
                level_v = 0.0
        return total_s + self.ramp_time_s(level_v, 0.0)

    def metadata_json(self) -> dict[str, object]:
        """The `[metadata]` section for the run record."""
        return self.spec.metadata.to_json()

    def specimen_json(self) -> dict[str, object]:
        """The specimen for the run record, in SI with units in the keys."""
        specimen = self.spec.specimen
        return {
            "thickness_m": specimen.thickness,
            "youngs_modulus_pa": self.youngs_modulus_pa,
            "youngs_modulus_uncertainty_pa": self.youngs_modulus_uncertainty_pa,
            "modulus_source": self.modulus_source,
            "poisson_ratio": specimen.poisson_ratio,
            "permittivity_rel": specimen.permittivity_rel,
            "relaxation_time_s": self.spec.relaxation_time,
            "cases": [{"radius_m": c.radius_m, "pressure_pa": c.pressure_pa, "label": c.label} for c in self.cases()],
        }


def load_cyclic(path: Path | str) -> CyclicProtocol:
    """Load and validate a cyclic protocol file; ConfigError lists every problem (file, field, value)."""
    path = Path(path)
    raw = read_toml(path)
    text = path.read_text(encoding="utf-8")
    spec = load_model(path, CyclicFile, raw)
    modulus_pa, uncertainty_pa, source = resolve_modulus(path, spec.specimen)
    return CyclicProtocol(spec, path, text, modulus_pa, uncertainty_pa, source)
