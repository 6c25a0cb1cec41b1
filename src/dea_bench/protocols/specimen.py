"""The membrane on its pipe as protocol files give it, for every kind that inflates one.

The `[specimen]`, `[[cases]]`, `[tolerances]`, `[safety]` and `[settling]` tables, the
material file a specimen may name (`resolve_modulus`, `resolve_material`, and the note when its
assumed thickness is not the specimen's), one case and one step in SI, and
which steps keep a frame. The balloon sweep and the cyclic kind read the same tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from dea_bench.core.errors import ConfigError
from dea_bench.core.fileio import FILE_MODEL_CONFIG, FileUnusable, load_model
from dea_bench.core.pathnames import path_problem, shown_path
from dea_bench.core.ranges import (
    MAX_PRESSURE_PA,
    MAX_WAIT_S,
    MODULUS_RANGE_PA,
    RADIUS_RANGE_M,
    THICKNESS_RANGE_M,
)
from dea_bench.core.units import Duration, Fraction, Length, Pressure
from dea_bench.core.units import Field as ElectricField
from dea_bench.model.membrane import Membrane
from dea_bench.protocols.common import DEFAULT_BREAKDOWN_FIELD_V_PER_M, UNMEASURED_THICKNESS_TOLERANCE
from dea_bench.safety.settings import RunSafety

_STRICT = FILE_MODEL_CONFIG


class SpecimenSpec(BaseModel):
    """`[specimen]`: the membrane. Either `modulus` or `material` (a material file)."""

    model_config = _STRICT

    radius: Length | None = Field(
        default=None, ge=RADIUS_RANGE_M[0], le=RADIUS_RANGE_M[1], description="pipe (clamp) radius a, m"
    )
    thickness: Length = Field(ge=THICKNESS_RANGE_M[0], le=THICKNESS_RANGE_M[1], description="undeformed thickness t, m")
    modulus: Pressure | None = Field(
        default=None, ge=MODULUS_RANGE_PA[0], le=MODULUS_RANGE_PA[1], description="Young's modulus E, Pa"
    )
    material: str | None = Field(default=None, description="material file, relative to the protocol")
    poisson_ratio: float = Field(default=0.5, ge=0.0, le=0.5)
    permittivity_rel: float = Field(default=2.72, gt=0, lt=1000)
    thickness_tolerance: Fraction | None = Field(default=None, ge=0, lt=1, description="relative, for the band")
    modulus_tolerance: Fraction | None = Field(default=None, ge=0, lt=1, description="relative, for the band")
    radius_tolerance: Fraction | None = Field(
        default=None, ge=0, lt=1, description="the pipe radius's, relative +-: the vision's scale from the footprint"
    )

    @model_validator(mode="after")
    def _modulus_or_material(self) -> SpecimenSpec:
        if (self.modulus is None) == (self.material is None):
            raise ValueError('give exactly one of modulus (e.g. "0.8MPa") or material (a material file)')
        return self


class CaseSpec(BaseModel):
    """One `[[cases]]` table: a pipe radius and/or a pressure that override the defaults."""

    model_config = _STRICT

    radius: Length | None = Field(default=None, ge=RADIUS_RANGE_M[0], le=RADIUS_RANGE_M[1])
    pressure: Pressure | None = Field(default=None, gt=0, le=MAX_PRESSURE_PA)
    label: str | None = None


class Tolerances(BaseModel):
    """`[tolerances]`: measured-vs-predicted apex deviation that warns and that aborts.

    A level trips when the deviation exceeds every threshold given for it (relative to
    the predicted apex, and absolute); a level with neither threshold never trips.
    Requiring both by default keeps a tiny apex from tripping on a relative error alone.
    """

    model_config = _STRICT

    warn_rel: Fraction | None = Field(default=0.10, gt=0, le=100)
    warn_abs: Length | None = Field(default=0.3e-3, gt=0, le=1.0)
    abort_rel: Fraction | None = Field(default=0.30, gt=0, le=100)
    abort_abs: Length | None = Field(default=1.0e-3, gt=0, le=1.0)


class SafetySpec(RunSafety):
    """`[safety]`: the margins the pre-flight enforces and the run-time abort thresholds."""

    snap_through_margin: Fraction = Field(default=0.15, ge=0, lt=1, description="fraction below V_c")
    limit_pressure_margin: Fraction = Field(default=0.10, ge=0, lt=1, description="fraction below p_lim")
    breakdown_field: ElectricField = Field(default=DEFAULT_BREAKDOWN_FIELD_V_PER_M, gt=0, le=1e10)
    max_jump: Length = Field(default=1.5e-3, gt=0, le=1.0, description="unexplained apex jump between steps")
    leak_threshold: Pressure = Field(
        default=100.0, gt=0, le=MAX_PRESSURE_PA, description="pressure loss below setpoint"
    )
    max_unmeasured_steps: int = Field(
        default=3, ge=1, le=1000, description="consecutive energized steps without a measurement before abort"
    )


class PressureSpec(BaseModel):
    """`[pressure]`: how long to wait for the head to settle, and how close is settled."""

    model_config = _STRICT

    settle: Duration = Field(default=2.0, ge=0, le=MAX_WAIT_S, description="extra wait after the head arrives")
    tolerance: Pressure = Field(
        default=20.0, gt=0, le=MAX_PRESSURE_PA, description="transducer within this of setpoint"
    )
    timeout: Duration = Field(default=120.0, gt=0, le=MAX_WAIT_S, description="give up settling after this")


def _one_or_list(value: object) -> object:
    """Read one thickness ("100um") as the tuple of one it means."""
    return (value,) if isinstance(value, (str, int, float)) and not isinstance(value, bool) else value


class MaterialSpec(BaseModel):
    """`[material]` of a material file: the modulus, its uncertainty, the thickness it assumed
    (optional: the nominal t0 of the strips it was measured on, one or a list, with their
    relative 1-sigma `thickness_tolerance`) and where it came from."""

    model_config = ConfigDict(extra="allow", frozen=True)

    youngs_modulus: Pressure = Field(gt=0)
    youngs_modulus_uncertainty: Pressure | None = Field(default=None, ge=0)
    thickness: tuple[Length, ...] | None = Field(default=None, min_length=1, description="assumed t0, m")
    thickness_tolerance: Fraction | None = Field(default=None, ge=0, lt=1, description="relative, 1 sigma")
    source: str = ""

    _one_thickness = field_validator("thickness", mode="before")(_one_or_list)


class MaterialFile(BaseModel):
    """A material file; only its `[material]` table is read here."""

    model_config = ConfigDict(extra="allow", frozen=True)

    material: MaterialSpec


def model_names() -> tuple[str, ...] | None:
    """Return the model registry's names, or None while the model package is missing."""
    try:
        from dea_bench.model import MODEL_NAMES
    except ImportError:
        return None
    return tuple(MODEL_NAMES)


# Frames a long run keeps at most by default ("auto"): enough to look at any part of the
# run, far from the 6 GB a 10,000-step soak wrote with one PNG a step.
MAX_AUTO_FRAMES = 1000


@dataclass(frozen=True)
class FramePolicy:
    """Which steps keep their frame: every `every`-th step (None: none), and every step that warned.

    Written in a protocol as `frames = "all" | "every N" | "on_warning" | "none" | "auto"`
    (auto: all for up to MAX_AUTO_FRAMES steps, else every N to stay near that many).
    The abort frame is always kept: it is the evidence of why the run ended.
    """

    every: int | None
    on_warning: bool

    @classmethod
    def parse(cls, text: str, n_steps: int) -> FramePolicy:
        """Return the policy that `text` names, for a run of `n_steps` steps."""
        if text == "all":
            return cls(1, True)
        if text == "none":
            return cls(None, False)
        if text == "on_warning":
            return cls(None, True)
        if text.startswith("every "):
            return cls(int(text.removeprefix("every ")), True)
        if text == "auto":
            return cls(max(1, math.ceil(n_steps / MAX_AUTO_FRAMES)), True)
        raise ValueError(f"unknown frames policy {text!r}")

    def keep(self, step_index: int, step_status: str) -> bool:
        """True when the frame of this step is to be written."""
        if self.every is not None and step_index % self.every == 0:
            return True
        return self.on_warning and step_status != "ok"

    def planned_frames(self, n_steps: int) -> int:
        """Frames written if no step warns (each warning adds one)."""
        return 0 if self.every is None else math.ceil(n_steps / self.every)


@dataclass(frozen=True)
class Case:
    """One pipe radius and pressure, in SI."""

    index: int
    radius_m: float
    pressure_pa: float
    label: str


@dataclass(frozen=True)
class Step:
    """One voltage step of a run: what to set, how long to wait, how many frames."""

    index: int
    case: int
    radius_m: float
    pressure_pa: float
    voltage_v: float
    dwell_s: float
    frames: int


@dataclass(frozen=True)
class ResolvedModulus:
    """A specimen's modulus as resolved: E and its uncertainty (Pa), where it came from, and
    the thickness the material file says E assumed (m, empty when it says none) with its
    relative tolerance."""

    modulus_pa: float
    uncertainty_pa: float | None
    source: str
    material_thicknesses_m: tuple[float, ...] = ()
    material_thickness_tolerance: float | None = None


# Thicknesses closer than this (relative) are the same: a material file writes t0 to six
# digits, far below any stated thickness tolerance.
SAME_THICKNESS_REL = 1e-3


def material_thickness_note(
    specimen: SpecimenSpec, thicknesses_m: tuple[float, ...], tolerance: float | None
) -> str | None:
    """Return a note when the specimen's thickness is none of those its material file's E
    assumed (None when they agree, or the file says none): E from a uniaxial study rests on
    the strips' stated t0 (it goes as 1/t^2), so a membrane of another thickness is likely
    another film, whose thickness error the modulus does not share."""
    if specimen.material is None or not thicknesses_m:
        return None
    if any(abs(t - specimen.thickness) <= SAME_THICKNESS_REL * t for t in thicknesses_m):
        return None
    assumed = "/".join(f"{t * 1e6:g}" for t in thicknesses_m)
    stated = "" if tolerance is None else f", stated to {tolerance * 100:.2g} %"
    return (
        f"note: specimen.material = {shown_path(specimen.material, quoted=True)} measured E assuming "
        f"{assumed} um thick strips{stated}; this membrane's [specimen] thickness is "
        f"{specimen.thickness * 1e6:g} um, none of them: the modulus and the membrane are likely "
        "different films, and the material's uncertainty does not cover this membrane's own thickness "
        "(give [specimen] thickness_tolerance for that)"
    )


# Every route to a film's modulus passes through the film's thickness, and none more gently
# than as 1/t: a tensile test's stress is F / (w t), the balloon's inflation measures E t,
# the electrostatic strip (Eq. 1, the uniaxial study) even 1/t^2. So E is known at best to
# the relative uncertainty of the thickness it was measured with: a modulus tolerance below
# that states more than was measured. Below half of it the band is said to be implausibly
# narrow: the factor 2 leaves room for one of the two tolerances being a +- limit and the
# other a standard uncertainty (sqrt(3) apart) and for rounding, so only what no reading of
# the tolerances explains is said (issue 24's 0.013 % on a film known to 5 % is 380 x below).
IMPLAUSIBLE_MODULUS_SHARE = 0.5


def implausible_band_note(
    modulus_tolerance: float,
    thickness_tolerance: float,
    from_material: bool,
    material_thickness_tolerance: float | None = None,
) -> str | None:
    """Return why a prediction band from these relative tolerances is implausibly narrow, or None.

    modulus_tolerance, thickness_tolerance: the band's (relative; 0: none stated; both 0: no
    band, None). from_material: E came from a material file, whose strips' relative thickness
    uncertainty is `material_thickness_tolerance` (None: not stated). E rests on the
    material's strips' thickness, or (a modulus typed in the protocol) on this membrane's; a
    thickness with no stated tolerance is taken as an unmeasured film's
    (UNMEASURED_THICKNESS_TOLERANCE).
    """
    if not (modulus_tolerance > 0.0 or thickness_tolerance > 0.0):
        return None
    if from_material:
        basis = material_thickness_tolerance
        why = "its strips' thickness_tolerance in the material file"
        if basis is None or not basis > 0.0:
            basis = UNMEASURED_THICKNESS_TOLERANCE
            why = "the material file states no thickness tolerance for its strips: an unmeasured film's"
    elif thickness_tolerance > 0.0:
        basis, why = thickness_tolerance, "[specimen] thickness_tolerance"
    else:
        basis, why = UNMEASURED_THICKNESS_TOLERANCE, "no [specimen] thickness_tolerance: an unmeasured film's"
    if not modulus_tolerance < IMPLAUSIBLE_MODULUS_SHARE * basis:
        return None
    stated = (
        f"a modulus known to {modulus_tolerance * 100:.2g} %"
        if modulus_tolerance > 0.0
        else "the modulus as exact (no modulus_tolerance)"
    )
    return (
        f"note: the prediction band is implausibly narrow: it takes {stated}, less than half the "
        f"{basis * 100:.2g} % uncertainty of the thickness E was measured with ({why}); E is measured "
        "through the film's thickness (at least as 1/t: a tensile stress F/(w t), the balloon's E t; a strip's "
        "Eq. 1 as 1/t^2), so it is known no better than that, and an outside_band warning from this band says "
        f"more about the tolerance than about the membrane: state modulus_tolerance (>= {basis * 100:.2g} %), "
        "or use a material file whose uncertainty carries its strips' thickness"
    )


def resolve_modulus(path: Path, specimen: SpecimenSpec) -> tuple[float, float | None, str]:
    """Return (E Pa, its uncertainty Pa or None, where it came from) for the `[specimen]` of
    the protocol file `path`: its `modulus`, or its `material` file's (read relative to it).

    ConfigError naming the protocol's field for a material file that is missing or unusable.
    """
    resolved = resolve_material(path, specimen)
    return resolved.modulus_pa, resolved.uncertainty_pa, resolved.source


def resolve_material(path: Path, specimen: SpecimenSpec) -> ResolvedModulus:
    """Return the `[specimen]`'s modulus as `resolve_modulus` does, with the thickness its
    material file says E assumed."""
    material = specimen.material
    if material is None:
        assert specimen.modulus is not None
        return ResolvedModulus(specimen.modulus, None, "protocol file")
    field = f"{shown_path(path)}: specimen.material = {shown_path(material, quoted=True)}"
    try:
        material_path = (path.parent / material).resolve()
        loaded = load_model(material_path, MaterialFile)
    except FileUnusable as exc:  # not a TOML file at all: one line, naming the protocol's field
        raise ConfigError(f"{field}: {exc.reason}") from None
    except (OSError, ValueError, RuntimeError) as exc:  # a NUL byte, a name too long, a loop of links
        raise ConfigError(f"{field}: {path_problem(exc)}") from None
    except ConfigError as exc:  # a material file with wrong fields: each named in it
        raise ConfigError([f"{field}: material file is not usable"] + exc.problems) from None
    m = loaded.material
    source = f"{material_path}" + (f" ({m.source})" if m.source else "")
    return ResolvedModulus(
        m.youngs_modulus, m.youngs_modulus_uncertainty, source, m.thickness or (), m.thickness_tolerance
    )


def cases_of(spec: Any) -> list[Case]:
    """The cases of a protocol file's `spec` (its `cases`, `specimen.radius` and `pressure`)
    in run order, defaults filled in (the file's validator has checked that each has both)."""
    out = []
    for i, case in enumerate(spec.cases or [CaseSpec()]):
        radius_m = case.radius if case.radius is not None else spec.specimen.radius
        pressure_pa = case.pressure if case.pressure is not None else spec.pressure
        assert radius_m is not None and pressure_pa is not None  # checked by the file's validator
        label = case.label or f"a = {radius_m * 1e3:g} mm, p = {pressure_pa / 1e3:g} kPa"
        out.append(Case(i, radius_m, pressure_pa, label))
    return out


def specimen_membrane(specimen: SpecimenSpec, youngs_modulus_pa: float, radius_m: float) -> Membrane:
    """The `[specimen]` with modulus `youngs_modulus_pa` (Pa) as a Membrane clamped at `radius_m` (m)."""
    return Membrane(
        radius_m=radius_m,
        thickness_m=specimen.thickness,
        youngs_modulus_pa=youngs_modulus_pa,
        poisson_ratio=specimen.poisson_ratio,
        permittivity_rel=specimen.permittivity_rel,
    )


def known_model(value: str) -> str:
    """A protocol file's `model`, checked against the model registry (ValueError naming them)."""
    names = model_names()
    if names is not None and value not in names:
        raise ValueError(f"unknown model {value!r}; use one of {', '.join(names)}")
    return value


def case_gaps(spec: Any) -> list[str]:
    """What each of a protocol file's cases lacks: a radius (its own or [specimen]'s), a pressure."""
    missing = []
    for i, case in enumerate(spec.cases or [CaseSpec()]):
        if case.radius is None and spec.specimen.radius is None:
            missing.append(f"cases[{i}] has no radius and [specimen] has none")
        if case.pressure is None and spec.pressure is None:
            missing.append(f"cases[{i}] has no pressure and there is no top-level pressure")
    return missing
