"""Uniaxial study files (`kind = "uniaxial"`): the strips, their load, the voltage steps.

The paper's first experiment (Koike & Hayakawa 2021, Figs. 1-2): a PDMS strip with
grease electrodes on both faces hangs under a weight; at each voltage the camera measures
the electrode's two widths off and on, Eq. 2 (volume conserved) gives the thickness
strain, and the slope of s_t against V^2/t^2 gives E by Eq. 1. One file is one study:
several thicknesses and samples, each mounted by the operator in turn. `load_uniaxial`
reports every problem at once as `FILE: field = VALUE: message`.

Its `[safety]` extends the run-time safety every HV run shares (`dea_bench.safety.settings`), which
the bench guard reads; `dea_bench.protocols.uniaxial.loop` is the study's step loop.
"""

from __future__ import annotations

import errno
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, field_validator, model_validator

from dea_bench.core.errors import ConfigError
from dea_bench.core.fileio import FILE_MODEL_CONFIG, load_model, read_toml
from dea_bench.core.pathnames import NAME_MAX, PATH_MAX, path_problem, shown_path
from dea_bench.core.units import UNITS, Fraction, Length, Mass
from dea_bench.core.units import Field as ElectricField
from dea_bench.protocols.common import (
    DEFAULT_BREAKDOWN_FIELD_V_PER_M,
    UNMEASURED_THICKNESS_TOLERANCE,
    MetadataSpec,
    VoltageSpec,
)
from dea_bench.safety.settings import RunSafety

_STRICT = FILE_MODEL_CONFIG

KIND = "uniaxial"
MODEL_NAME = "uniaxial-eq1"

# The thickness a study assumes when its file states no tolerance: an unmeasured film's
# (protocols/common.py says why 5 % at one sigma).
DEFAULT_THICKNESS_TOLERANCE = UNMEASURED_THICKNESS_TOLERANCE


def _not_a_length(value: object) -> object:
    """Refuse a length where a relative tolerance is asked, naming the field that takes one."""
    if isinstance(value, str):
        unit = value.strip().lstrip("0123456789.eE+- ")
        if unit and unit in UNITS["m"]:
            raise ValueError(
                f'{value.strip()!r} is a length; thickness_tolerance is relative (e.g. "5%" or 0.05): '
                "an absolute one is [[samples]] thickness_uncertainty"
            )
    return value


class SampleSpec(BaseModel):
    """One `[[samples]]` table: a strip thickness (and its uncertainty), its id, how many strips and sweeps."""

    model_config = _STRICT

    thickness: Length = Field(ge=1e-6, lt=5e-3, description="nominal (unloaded) thickness t0, m")
    id: str | None = Field(default=None, pattern=r"^[A-Za-z0-9._-]+$", description="default t<um>um")
    count: int = Field(default=1, ge=1, le=100, description="strips of this thickness (ids get -1, -2, ...)")
    repeats: int = Field(default=1, ge=1, le=100, description="voltage sweeps on each strip")
    thickness_tolerance: Fraction | None = Field(
        default=None, ge=0, le=0.5, description="relative 1-sigma uncertainty of t0 (default: the study's)"
    )
    thickness_uncertainty: Length | None = Field(
        default=None, ge=0, lt=5e-3, description="absolute 1-sigma uncertainty of t0 (a measured strip), m"
    )

    _length_refused = field_validator("thickness_tolerance", mode="before")(_not_a_length)

    @model_validator(mode="after")
    def _one_uncertainty(self) -> SampleSpec:
        if self.thickness_tolerance is not None and self.thickness_uncertainty is not None:
            raise ValueError("give thickness_tolerance (relative) or thickness_uncertainty (a length), not both")
        if self.thickness_uncertainty is not None and not (self.thickness_uncertainty <= 0.5 * self.thickness):
            raise ValueError(
                f"thickness_uncertainty {self.thickness_uncertainty * 1e6:g} um is more than half the thickness "
                f"{self.thickness * 1e6:g} um: no thickness is known"
            )
        return self


class LoadSpec(BaseModel):
    """`[load]`: the hanging weight (a mass, or the prestretch it gives), and the thickness basis.

    `reference = "unloaded"`: the electrode is measured before the weight is hung, so
    t_off = v / (l1_off l2_off) with v = l1 l2 t0 (Eq. 2) is the thickness in V^2/t^2;
    `"nominal"`: t0 itself (the weight's thinning ignored).
    """

    model_config = _STRICT

    mass: Mass | None = Field(default=None, ge=0, lt=100, description="hanging mass, kg")
    prestretch: float | None = Field(default=None, ge=1.0, lt=10.0, description="stretch along the load")
    reference: Literal["unloaded", "nominal"] = "unloaded"

    @model_validator(mode="after")
    def _one_load(self) -> LoadSpec:
        if self.mass is not None and self.prestretch is not None:
            raise ValueError("give mass or prestretch, not both")
        return self


class UniaxialSafety(RunSafety):
    """`[safety]`: the field limit checked before and during the run, and the runner's polls."""

    max_field: ElectricField = Field(default=DEFAULT_BREAKDOWN_FIELD_V_PER_M, gt=0, le=1e10, description="V / t, V/m")


class AnalysisSpec(BaseModel):
    """`[analysis]`: how far from its sample's line a point is flagged as an outlier."""

    model_config = _STRICT

    outlier_sigma: float = Field(default=4.0, gt=1.0, le=100.0, description="sigmas from its own strip's line")


class UniaxialFile(BaseModel):
    """The whole uniaxial study file, as written (units parsed to SI)."""

    model_config = _STRICT

    kind: Literal["uniaxial"]
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9._-]+$")
    description: str = ""
    material: str = Field(default="material.toml", min_length=1, description="material file to write")
    material_name: str = "PDMS"
    permittivity_rel: float = Field(default=2.72, gt=0, lt=1000)
    thickness_tolerance: Fraction = Field(
        default=DEFAULT_THICKNESS_TOLERANCE,
        ge=0,
        le=0.5,
        description="relative 1-sigma uncertainty of every strip's t0 that states none",
    )
    frames_per_step: int = Field(default=3, ge=1, le=100)
    off_reference: Literal["each-step", "sweep-start"] = "each-step"
    samples: list[SampleSpec] = Field(min_length=1, max_length=100)
    load: LoadSpec = Field(default_factory=LoadSpec)
    voltage: VoltageSpec
    safety: UniaxialSafety = Field(default_factory=UniaxialSafety)
    analysis: AnalysisSpec = Field(default_factory=AnalysisSpec)
    metadata: MetadataSpec = Field(default_factory=MetadataSpec)

    _length_refused = field_validator("thickness_tolerance", mode="before")(_not_a_length)

    @model_validator(mode="after")
    def _unique_ids(self) -> UniaxialFile:
        ids = [sample.sample_id for sample in expand_samples(self.samples, self.thickness_tolerance)]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"sample ids must be unique; repeated: {', '.join(duplicates)}")
        if max(self.voltage.sequence_v()) <= 0.0:
            raise ValueError("the voltage steps must include a voltage above 0 V")
        return self


@dataclass(frozen=True)
class Sample:
    """One strip of the study, in SI."""

    index: int
    sample_id: str
    thickness_m: float
    repeats: int
    thickness_uncertainty_m: float = 0.0  # one standard uncertainty of thickness_m, m

    @property
    def thickness_tolerance(self) -> float:
        """Return the relative 1-sigma uncertainty of the strip's t0 (dimensionless)."""
        return self.thickness_uncertainty_m / self.thickness_m


@dataclass(frozen=True)
class UniaxialStep:
    """One voltage step on one strip: measure off (0 V) and on (`voltage_v`)."""

    index: int
    sample: Sample
    repeat: int
    voltage_v: float
    dwell_s: float
    frames: int
    measure_off: bool  # False: reuse the sweep's first off measurement ("sweep-start")


def expand_samples(specs: list[SampleSpec], thickness_tolerance: float = DEFAULT_THICKNESS_TOLERANCE) -> list[Sample]:
    """Return every strip in mounting order (each `count` expanded to ids -1, -2, ...), each
    with its thickness uncertainty: its own, absolute or relative, else the study's
    `thickness_tolerance` (relative)."""
    out: list[Sample] = []
    for spec in specs:
        base = spec.id or f"t{spec.thickness * 1e6:g}um"
        if spec.thickness_uncertainty is not None:
            uncertainty_m = spec.thickness_uncertainty
        else:
            relative = spec.thickness_tolerance if spec.thickness_tolerance is not None else thickness_tolerance
            uncertainty_m = relative * spec.thickness
        for n in range(spec.count):
            sample_id = base if spec.count == 1 else f"{base}-{n + 1}"
            out.append(Sample(len(out), sample_id, spec.thickness, spec.repeats, uncertainty_m))
    return out


@dataclass(frozen=True)
class UniaxialProtocol:
    """A validated uniaxial study, with its file and text."""

    spec: UniaxialFile
    path: Path
    text: str

    @property
    def name(self) -> str:
        """Return the study's name."""
        return self.spec.name

    @property
    def model(self) -> str:
        """Return the model the study fits (Eq. 1 through Eq. 2)."""
        return MODEL_NAME

    @property
    def material_path(self) -> Path:
        """Return the material file to write, relative paths taken from the protocol's folder."""
        path = Path(self.spec.material)
        return path if path.is_absolute() else self.path.parent / path

    def samples(self) -> list[Sample]:
        """Return the strips in mounting order."""
        return expand_samples(self.spec.samples, self.spec.thickness_tolerance)

    def steps(self) -> list[UniaxialStep]:
        """Return every step in run order: each strip, each sweep, each voltage."""
        voltages_v = self.spec.voltage.sequence_v()
        steps: list[UniaxialStep] = []
        for sample in self.samples():
            for repeat in range(sample.repeats):
                for k, voltage_v in enumerate(voltages_v):
                    measure_off = self.spec.off_reference == "each-step" or k == 0
                    steps.append(
                        UniaxialStep(
                            len(steps),
                            sample,
                            repeat,
                            voltage_v,
                            self.spec.voltage.dwell,
                            self.spec.frames_per_step,
                            measure_off,
                        )
                    )
        return steps

    def max_field_problems(self, max_output_v: float | None = None) -> list[str]:
        """Return every step whose nominal field V / t0 (or / t_loaded) is over the limit."""
        problems = []
        limit = self.spec.safety.max_field
        stretch = self.spec.load.prestretch or 1.0
        for sample in self.samples():
            # The load thins the strip by sqrt(prestretch) (incompressible, uniaxial).
            thickness_m = sample.thickness_m / math.sqrt(stretch)
            peak_v = max(self.spec.voltage.sequence_v())
            field = peak_v / thickness_m
            # A relative 1e-9: "3kV" on "100um" is 30 V/um, not 30.000000000000004.
            if not (field <= limit * (1.0 + 1e-9)):
                problems.append(
                    f"{self.path}: samples {sample.sample_id}: {peak_v:.0f} V on {thickness_m * 1e6:.1f} um is "
                    f"{field / 1e6:.1f} V/um, over safety.max_field = {limit / 1e6:.1f} V/um"
                )
        if max_output_v is not None:
            peak_v = max(self.spec.voltage.sequence_v())
            if not (peak_v <= max_output_v):
                problems.append(
                    f"{self.path}: voltage: {peak_v:.0f} V is over the amplifier's max_output_v {max_output_v:.0f} V"
                )
        return problems

    def estimated_duration_s(self) -> float:
        """Return the bench time in s of the steps (ramps and dwells; not frames or the operator)."""
        rate = self.spec.voltage.ramp_rate
        # Each strip waits a dwell before its unloaded frames and one after the weight is hung.
        settles = 2 if self.spec.load.reference == "unloaded" else 1
        total_s = len(self.samples()) * settles * self.spec.voltage.dwell
        previous_v = 0.0
        for step in self.steps():
            if step.measure_off:
                total_s += previous_v / rate + step.dwell_s
                previous_v = 0.0
            total_s += abs(step.voltage_v - previous_v) / rate + step.dwell_s
            previous_v = step.voltage_v
        return total_s + previous_v / rate

    def metadata_json(self) -> dict[str, object]:
        """Return the `[metadata]` section for the run record."""
        return self.spec.metadata.to_json()

    def specimen_json(self) -> dict[str, Any]:
        """Return the strips and load for the run record, SI with units in the keys."""
        load = self.spec.load
        return {
            "kind": KIND,
            "material_name": self.spec.material_name,
            "permittivity_rel": self.spec.permittivity_rel,
            "samples": [
                {
                    "id": s.sample_id,
                    "thickness_m": s.thickness_m,
                    "thickness_uncertainty_m": s.thickness_uncertainty_m,
                    "repeats": s.repeats,
                }
                for s in self.samples()
            ],
            "load": {"mass_kg": load.mass, "prestretch": load.prestretch, "reference": load.reference},
            "off_reference": self.spec.off_reference,
            "material_file": str(self.material_path),
        }


def load_uniaxial(path: Path | str) -> UniaxialProtocol:
    """Load and validate a uniaxial study file; ConfigError lists every problem (file, field, value)."""
    path = Path(path)
    raw = read_toml(path)
    spec = load_model(path, UniaxialFile, raw)
    protocol = UniaxialProtocol(spec, path, path.read_text(encoding="utf-8"))
    problem = output_file_problem(protocol.material_path)
    if problem:  # found now, not after the study when the file is written
        raise ConfigError(f"{shown_path(path)}: material = {shown_path(spec.material, quoted=True)}: {problem}")
    return protocol


def output_file_problem(path: Path) -> str:
    """Why `path` cannot be a file to write, or "": a NUL byte, a name or path too long, or
    something there already that is not a regular file (a folder, a FIFO, a device)."""
    try:
        if any(len(os.fsencode(part)) > NAME_MAX for part in path.parts) or len(os.fsencode(path)) > PATH_MAX:
            raise OSError(errno.ENAMETOOLONG, "File name too long", str(path))
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return ""  # to be written: its folder is made then
    except (OSError, ValueError) as exc:
        if isinstance(exc, OSError) and exc.errno == errno.ENOTDIR:
            return "not a usable path (a part of it is a file, not a folder)"
        return path_problem(exc)
    return "" if stat.S_ISREG(mode) else "there is something there that is not a regular file: not written"
