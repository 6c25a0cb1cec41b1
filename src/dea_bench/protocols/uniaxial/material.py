"""Material files: Young's modulus, its uncertainty, the thickness it assumed and where it came from (TOML).

A balloon protocol names one as `[specimen] material = "..."` instead of a typed modulus;
`dea_bench.protocols.specimen` reads its `[material] youngs_modulus`, `youngs_modulus_uncertainty`
(each a quantity with its unit, such as "0.790MPa" or "79kPa"), `thickness` (the strips'
nominal t0, one or a list) with its relative `thickness_tolerance`, and `source` (one line
of text). The structured provenance (study, date, run folder, thicknesses, samples,
points, fits, what the uncertainty is made of) is in `[material.study]`, which the
balloon side ignores.

Numbers are written for a person to read and for `dea_bench.core.units` to read back: a
modulus in MPa with the digits its uncertainty justifies, an uncertainty with two
significant digits (`format_uncertainty`), a thickness in um, a tolerance in %.

    [material]
    name = "PDMS Silpot 184"
    youngs_modulus = "0.790MPa"
    youngs_modulus_uncertainty = "79kPa"    # 1 sigma: fit statistics and thickness in quadrature
    thickness = ["80um", "100um", "120um"]  # the strips' nominal t0 that E assumed
    thickness_tolerance = "5.0%"            # their relative 1-sigma uncertainty
    permittivity_rel = 2.72
    source = "uniaxial study paper-fig2-uniaxial, 2026-12-14T01:02:03Z, run runs/..., ..."

    [material.study]
    name = "paper-fig2-uniaxial"
    ...
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Field, field_validator

from dea_bench.core.fileio import FILE_MODEL_CONFIG, load_model, write_text_atomic
from dea_bench.core.units import Fraction, Length, Pressure, format_quantity, format_uncertainty

MODULUS_UNIT = "MPa"  # a PDMS modulus reads best in MPa, as the protocols write it
THICKNESS_UNIT = "um"


class StudyFitRecord(BaseModel):
    """One fit of the study (overall, or one thickness): E, its standard error and uncertainty, SI."""

    model_config = FILE_MODEL_CONFIG

    thickness: Length | None = None  # None: every thickness together
    youngs_modulus: Pressure
    standard_error: Pressure  # the fit's own
    uncertainty: Pressure | None = Field(default=None, ge=0)  # 1 sigma with the thickness's share
    thickness_tolerance: Fraction | None = Field(default=None, ge=0)  # the strips' relative 1 sigma
    slope_m2_per_v2: float
    n_points: int = Field(ge=0)


class StudyRecord(BaseModel):
    """`[material.study]`: where the modulus came from."""

    model_config = FILE_MODEL_CONFIG

    name: str
    date: str
    run_dir: str = ""
    simulated: bool = False
    thicknesses: list[Length] = Field(default_factory=list)
    samples: list[str] = Field(default_factory=list)
    n_points: int = Field(default=0, ge=0)
    n_outliers: int = Field(default=0, ge=0)
    n_excluded: int = Field(default=0, ge=0)
    thickness_basis: str = ""
    fit: str = ""
    between_sample_sem: Pressure | None = None
    statistical_uncertainty: Pressure | None = None  # the larger of the fit's SE and the SEM
    thickness_uncertainty: Pressure | None = None  # 2 x thickness_tolerance x E
    fits: list[StudyFitRecord] = Field(default_factory=list)


def one_or_list(value: Any) -> Any:
    """Read one thickness ("100um") as the list of one it means."""
    return [value] if isinstance(value, (str, int, float)) and not isinstance(value, bool) else value


class MaterialRecord(BaseModel):
    """`[material]`: the modulus, its uncertainty, the thickness it assumed, the permittivity, the provenance."""

    model_config = FILE_MODEL_CONFIG

    name: str = "PDMS"
    youngs_modulus: Pressure = Field(gt=0)
    youngs_modulus_uncertainty: Pressure | None = Field(default=None, ge=0)
    thickness: list[Length] | None = Field(default=None, min_length=1, description="the strips' nominal t0, m")
    thickness_tolerance: Fraction | None = Field(default=None, ge=0, lt=1, description="their relative 1 sigma")
    permittivity_rel: float = Field(default=2.72, gt=0, lt=1000)
    source: str = ""
    study: StudyRecord | None = None

    _one_thickness = field_validator("thickness", mode="before")(one_or_list)


class MaterialFileModel(BaseModel):
    """A whole material file."""

    model_config = FILE_MODEL_CONFIG

    material: MaterialRecord


def read_material(path: Path | str) -> MaterialRecord:
    """Read a material file; ConfigError names the file, field and value of every problem."""
    return load_model(Path(path), MaterialFileModel).material


def write_material(path: Path | str, material: MaterialRecord, header: str = "") -> Path:
    """Write `material` as TOML to `path` (atomically, through a synced temporary file).

    Each number with the digits its uncertainty justifies (see the module); what is written
    reads back with `read_material` to the same values within those digits.
    """
    path = Path(path)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    sigma = material.youngs_modulus_uncertainty
    lines += ["[material]"] + _table(
        material.model_dump(exclude={"study"}),
        {
            "youngs_modulus": partial(_modulus, uncertainty_pa=sigma),
            "youngs_modulus_uncertainty": _uncertainty,
            "thickness": lambda v: _thickness(v[0]) if len(v) == 1 else _list(v, _thickness),
            "thickness_tolerance": _percent,
        },
    )
    study = material.study
    if study is not None:
        lines += ["", "[material.study]"] + _table(
            study.model_dump(exclude={"fits"}),
            {
                "thicknesses": lambda v: _list(v, _thickness),
                "between_sample_sem": _uncertainty,
                "statistical_uncertainty": _uncertainty,
                "thickness_uncertainty": _uncertainty,
            },
        )
        for fit in study.fits:
            fit_sigma = fit.uncertainty if fit.uncertainty is not None else fit.standard_error
            # The slope is what the points say for the stated t: its digits are the fit's own.
            relative = fit.standard_error / fit.youngs_modulus if fit.youngs_modulus > 0 else None
            lines += ["", "[[material.study.fits]]"] + _table(
                fit.model_dump(),
                {
                    "thickness": _thickness,
                    "youngs_modulus": partial(_modulus, uncertainty_pa=fit_sigma),
                    "standard_error": _uncertainty,
                    "uncertainty": _uncertainty,
                    "thickness_tolerance": _percent,
                    "slope_m2_per_v2": partial(_number, relative_uncertainty=relative),
                },
            )
    text = "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, text)
    return path


def _table(values: dict[str, Any], formats: dict[str, Callable[[Any], str]]) -> list[str]:
    """Return the `key = value` lines of a table: the fields in `formats` by their own rule, the rest as they are."""
    lines = []
    for key, value in values.items():
        if value is None:
            continue  # TOML has no null: a missing key reads back as None
        lines.append(f"{key} = {formats.get(key, _value)(value)}")
    return lines


def _quoted(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a valid TOML basic string


def _modulus(value_pa: float, uncertainty_pa: float | None) -> str:
    return _quoted(format_quantity(value_pa, MODULUS_UNIT, uncertainty_pa))


def _uncertainty(value_pa: float) -> str:
    return _quoted(format_uncertainty(value_pa, "Pa"))


def _thickness(value_m: float) -> str:
    return _quoted(format_quantity(value_m, THICKNESS_UNIT))  # a stated t0: its own digits ("80um")


def _percent(value: float) -> str:
    return _quoted(format_quantity(value, "%", value))  # a tolerance: two significant digits ("5.0%")


def _list(values: list[Any], item: Callable[[Any], str]) -> str:
    return "[" + ", ".join(item(v) for v in values) + "]"


def _number(value: float, relative_uncertainty: float | None) -> str:
    """Return a bare float with the digits `relative_uncertainty` justifies (two of it), else repr."""
    if not math.isfinite(value):
        raise ValueError(f"cannot write the non-finite number {value!r} to a material file")
    if relative_uncertainty is None or not (relative_uncertainty > 0.0) or value == 0.0:
        return repr(float(value))
    digits = math.floor(math.log10(abs(value))) - math.floor(math.log10(relative_uncertainty * abs(value))) + 2
    return f"{value:.{min(max(digits, 2), 17) - 1}e}"


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return _list(value, _value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write the non-finite number {value!r} to a material file")
        return repr(value)
    return _quoted(str(value))


@dataclass(frozen=True)
class SourceSummary:
    """The pieces of the one-line `source` text."""

    study: str
    date: str
    run_dir: str
    thicknesses_m: list[float] = field(default_factory=list)
    n_samples: int = 0
    n_points: int = 0
    simulated: bool = False

    def text(self) -> str:
        """Return the one-line source the balloon side shows."""
        thicknesses = "/".join(f"{t * 1e6:g}" for t in self.thicknesses_m)
        kind = "SIMULATED uniaxial study" if self.simulated else "uniaxial study"
        return (
            f"{kind} {self.study}, {self.date}, run {self.run_dir}, {thicknesses} um, "
            f"{self.n_samples} samples, {self.n_points} points, Eq. 1 slope through the origin"
        )
