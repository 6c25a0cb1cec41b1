"""Material files: Young's modulus, its uncertainty and where it came from (TOML).

A balloon protocol names one as `[specimen] material = "..."` instead of a typed modulus;
`dea_bench.protocols.balloon.protocol` reads its `[material] youngs_modulus`, `youngs_modulus_uncertainty`
(each a quantity with its unit, such as "1.23e6Pa" or "1.23MPa") and `source` (one line of text).
The structured provenance (study, date, run folder, thicknesses, samples, points, fits)
is in `[material.study]`, which the balloon side ignores.

    [material]
    name = "PDMS Silpot 184"
    youngs_modulus = "1052300.0Pa"
    youngs_modulus_uncertainty = "31000.0Pa"
    permittivity_rel = 2.72
    source = "uniaxial study paper-fig2-uniaxial, 2026-12-14T01:02:03Z, run runs/..., ..."

    [material.study]
    name = "paper-fig2-uniaxial"
    ...
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Field

from dea_bench.core.fileio import FILE_MODEL_CONFIG, load_model, write_text_atomic
from dea_bench.core.units import Length, Pressure


class StudyFitRecord(BaseModel):
    """One fit of the study (overall, or one thickness): E and its standard error, SI."""

    model_config = FILE_MODEL_CONFIG

    thickness: Length | None = None  # None: every thickness together
    youngs_modulus: Pressure
    standard_error: Pressure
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
    fits: list[StudyFitRecord] = Field(default_factory=list)


class MaterialRecord(BaseModel):
    """`[material]`: the modulus, its uncertainty, the permittivity and the provenance."""

    model_config = FILE_MODEL_CONFIG

    name: str = "PDMS"
    youngs_modulus: Pressure = Field(gt=0)
    youngs_modulus_uncertainty: Pressure | None = Field(default=None, ge=0)
    permittivity_rel: float = Field(default=2.72, gt=0, lt=1000)
    source: str = ""
    study: StudyRecord | None = None


class MaterialFileModel(BaseModel):
    """A whole material file."""

    model_config = FILE_MODEL_CONFIG

    material: MaterialRecord


def read_material(path: Path | str) -> MaterialRecord:
    """Read a material file; ConfigError names the file, field and value of every problem."""
    return load_model(Path(path), MaterialFileModel).material


def write_material(path: Path | str, material: MaterialRecord, header: str = "") -> Path:
    """Write `material` as TOML to `path` (atomically, through a synced temporary file)."""
    path = Path(path)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines += ["[material]"] + _table(material.model_dump(exclude={"study"}), _PA_FIELDS)
    if material.study is not None:
        study = material.study.model_dump(exclude={"fits"})
        lines += ["", "[material.study]"] + _table(study, _STUDY_UNITS)
        for fit in material.study.fits:
            lines += ["", "[[material.study.fits]]"] + _table(fit.model_dump(), _FIT_UNITS)
    text = "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, text)
    return path


# Fields written as quantities with their unit (so the file reads as it means).
_PA_FIELDS = {"youngs_modulus": "Pa", "youngs_modulus_uncertainty": "Pa"}
_STUDY_UNITS = {"thicknesses": "m", "between_sample_sem": "Pa"}
_FIT_UNITS = {"thickness": "m", "youngs_modulus": "Pa", "standard_error": "Pa"}


def _table(values: dict[str, Any], units: dict[str, str]) -> list[str]:
    lines = []
    for key, value in values.items():
        if value is None:
            continue  # TOML has no null: a missing key reads back as None
        lines.append(f"{key} = {_value(value, units.get(key))}")
    return lines


def _value(value: Any, unit: str | None) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_value(v, unit) for v in value) + "]"
    if isinstance(value, (int, float)) and unit is not None:
        # repr: the shortest text that reads back as the same float (a lossless round trip).
        return json.dumps(f"{float(value)!r}{unit}")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write the non-finite number {value!r} to a material file")
        return repr(value)
    return json.dumps(str(value), ensure_ascii=False)  # a JSON string is a valid TOML basic string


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
