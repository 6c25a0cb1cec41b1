"""Parse quantities with units ("1.37kPa", "3 kV", "100um", "130mmH2O") into SI floats.

Units are parsed only at the edges (command line and files); everything inside is SI.
This module is the one home of the unit tables: the file fields, the command-line
flags, the pressure transducer's driver and its simulator all read them from here.

The rule at the edges: a dimensional value carries its unit. A bare number is refused
(`--pipe-radius 16` could be 16 m or 16 mm), except

- where the field or flag name ends in its SI unit (`timeout_s = 2`,
  `max_pressure_pa = 2000`, `--metres-per-pixel`): the name says the unit;
- zero, which is the same in every unit of a dimension;
- dimensionless values (unit "1": ratios, margins, counts), which may also be given as
  a percentage ("10%").

Python code constructing the pydantic models directly passes SI floats, as everywhere
inside; only the file loaders (`dea_bench.core.fileio.load_model`) ask for units.

Files the bench writes for people (material files) use `format_quantity` and
`format_uncertainty`: a value with the digits its uncertainty justifies ("0.790MPa"), the
uncertainty with two significant digits in steps of 1000 ("79kPa"), both readable by
`parse_quantity`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, TypeAlias

from dea_bench.core.constants import CONVENTIONAL_WATER_DENSITY_KG_M3, STANDARD_GRAVITY_M_S2

if TYPE_CHECKING:
    from pydantic import ValidationInfo

# Gauge pressure units, in Pa per unit. The water columns are the conventional ones
# (water at 4 C under standard gravity, 9.80665 Pa per mm), as pressure gauges use.
_PA_PER_M_H2O = CONVENTIONAL_WATER_DENSITY_KG_M3 * STANDARD_GRAVITY_M_S2
PRESSURE_UNITS_PA: dict[str, float] = {
    "Pa": 1.0,
    "hPa": 1e2,
    "kPa": 1e3,
    "MPa": 1e6,
    "GPa": 1e9,
    "mbar": 1e2,
    "bar": 1e5,
    "psi": 6894.757293168,
    "mmH2O": _PA_PER_M_H2O * 1e-3,
    "cmH2O": _PA_PER_M_H2O * 1e-2,
    "inH2O": _PA_PER_M_H2O * 0.0254,
}

# The units an Alicat-style transducer may be set to report in (the driver and the
# simulated transducer both take this table, so a unit the bench file accepts works on both).
TRANSDUCER_UNITS_PA: dict[str, float] = {
    name: PRESSURE_UNITS_PA[name]
    for name in ("Pa", "hPa", "kPa", "MPa", "mbar", "bar", "psi", "mmH2O", "cmH2O", "inH2O")
}

# Scale factors to the SI unit of each dimension; the spelling is exact (m vs M matters).
UNITS: dict[str, dict[str, float]] = {
    "m": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6, "nm": 1e-9},
    "Pa": PRESSURE_UNITS_PA,
    "V": {"V": 1.0, "mV": 1e-3, "kV": 1e3},
    "A": {"A": 1.0, "mA": 1e-3, "uA": 1e-6, "µA": 1e-6, "μA": 1e-6, "nA": 1e-9},
    "s": {"s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0},
    "V/s": {"V/s": 1.0, "kV/s": 1e3},
    "V/m": {"V/m": 1.0, "kV/m": 1e3, "MV/m": 1e6, "V/um": 1e6, "V/µm": 1e6, "kV/mm": 1e6},
    "Pa/s": {"Pa/s": 1.0, "kPa/s": 1e3, "Pa/min": 1.0 / 60.0},
    "kg/m3": {"kg/m3": 1.0, "kg/m^3": 1.0, "g/cm3": 1e3, "g/cm^3": 1e3},
    "m/s2": {"m/s2": 1.0, "m/s^2": 1.0},
    "m/s": {"m/s": 1.0, "mm/s": 1e-3},
    "kg": {"kg": 1.0, "g": 1e-3, "mg": 1e-6},
    "Hz": {"Hz": 1.0, "mHz": 1e-3, "kHz": 1e3},
    "1": {"": 1.0, "%": 1e-2},
}

# What a value of each dimension looks like, for the error message of a bare number.
EXAMPLES: dict[str, str] = {
    "m": '"16mm" or "100um"',
    "Pa": '"1.37kPa", "140mmH2O" or "0.8MPa"',
    "V": '"3kV" or "500V"',
    "A": '"20uA" or "1mA"',
    "s": '"2s" or "250ms"',
    "V/s": '"500V/s" or "10kV/s"',
    "V/m": '"60V/um"',
    "Pa/s": '"5Pa/s"',
    "kg/m3": '"998.2kg/m3"',
    "m/s2": '"9.81m/s2"',
    "m/s": '"5mm/s"',
    "kg": '"5g"',
    "Hz": '"1Hz" or "100mHz"',
    "1": '"0.1" or "10%"',
}

# The name suffix that says a field or flag is already in the SI unit ("timeout_s").
SI_SUFFIXES: dict[str, tuple[str, ...]] = {
    "m": ("_m", "metres-per-pixel", "metres_per_step"),
    "Pa": ("_pa",),
    "V": ("_v",),
    "A": ("_a",),
    "s": ("_s",),
    "V/s": ("_v_per_s",),
    "V/m": ("_v_per_m",),
    "Pa/s": ("_pa_per_s",),
    "kg/m3": ("_kg_m3",),
    "m/s2": ("_m_s2",),
    "m/s": ("_m_per_s", "_m_s"),
    "kg": ("_kg",),
    "Hz": ("_hz",),
}

# The pydantic validation context of a file: bare numbers refused where the name has no unit.
FILE_CONTEXT: dict[str, str] = {"units": "required"}

_NUMBER_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s][^\s]*)?\s*$")


def name_carries_unit(name: str, unit: str) -> bool:
    """Return True when `name` (a field or flag) ends in the SI `unit`, e.g. "timeout_s"."""
    return name.lower().endswith(SI_SUFFIXES.get(unit, ()))


def parse_quantity(value: Any, unit: str, name: str = "value", *, bare: bool = False) -> float:
    """Return `value` in the SI `unit` ("m", "Pa", "V", ...): text with a unit, e.g. "16mm".

    A bare number (a Python number, or text without a unit) is taken as SI only when
    `bare` is True, when it is zero, or when `unit` is "1" (dimensionless); otherwise
    ValueError names `name` and gives an example. ValueError also for text that does
    not parse, a unit of another dimension, or a number that is not finite.

    >>> parse_quantity("1.37kPa", "Pa")
    1370.0
    >>> round(parse_quantity("140mmH2O", "Pa"), 3)
    1372.931
    >>> parse_quantity("16", "m", "--pipe-radius")
    Traceback (most recent call last):
    ...
    ValueError: --pipe-radius = 16: a bare number has no unit; write it with one, e.g. "16mm" or "100um"
    """
    try:
        return _to_si(value, unit, bare)
    except ValueError as exc:
        shown = value.strip() if isinstance(value, str) else repr(value)
        raise ValueError(f"{name} = {shown}: {exc}") from None


def _to_si(value: Any, unit: str, bare: bool) -> float:
    """Return `value` in SI `unit`; ValueError says what is wrong (without naming the value)."""
    if unit not in UNITS:
        raise KeyError(f"unknown SI unit {unit!r}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number, suffix = float(value), ""
    elif isinstance(value, str) and (match := _NUMBER_UNIT.match(value)) is not None:
        number, suffix = float(match.group(1)), match.group(2) or ""
    else:
        raise ValueError(f"not a number with a unit (e.g. {EXAMPLES[unit]})")
    if not math.isfinite(number):
        raise ValueError("not finite")
    if suffix == "":
        if not (bare or unit == "1" or number == 0.0):
            raise ValueError(f"a bare number has no unit; write it with one, e.g. {EXAMPLES[unit]}")
        return number
    scale = UNITS[unit].get(suffix)
    if scale is None:
        raise ValueError(f"unit {suffix!r} is not one of {', '.join(k for k in UNITS[unit] if k)}")
    return number * scale


def unit_scale(name: str) -> tuple[str, float]:
    """Return (the SI unit, the scale to it) of a unit spelling in the tables, e.g. "MPa" -> ("Pa", 1e6).

    KeyError for a spelling no table has.
    """
    for si_unit, table in UNITS.items():
        if name in table:
            return si_unit, table[name]
    raise KeyError(f"unknown unit {name!r}")


def engineering_unit(value: float, si_unit: str) -> str:
    """Return the spelling of `si_unit` in steps of 1000 (ASCII: "um", not "µm") that puts
    |value| (SI) in [1, 1000), or the nearest end of the table ("Pa" for 0.5 Pa).

    >>> engineering_unit(79e3, "Pa"), engineering_unit(80e-6, "m"), engineering_unit(0.0, "V")
    ('kPa', 'um', 'V')
    """
    steps = sorted(
        (scale, name)
        for name, scale in UNITS[si_unit].items()
        if name.isascii() and name and math.isclose(math.log(scale, 1000.0), round(math.log(scale, 1000.0)))
    )
    if not steps:  # a table without steps of 1000 ("1"): its first spelling
        return next(iter(UNITS[si_unit]))
    magnitude = abs(float(value))
    if not (magnitude > 0.0 and math.isfinite(magnitude)):
        return si_unit
    chosen = steps[0][1]
    for scale, name in steps:
        if magnitude >= scale * (1.0 - 1e-12):
            chosen = name
    return chosen


def _quantum(uncertainty: float, significant: int = 2) -> tuple[float, float]:
    """Return (the uncertainty rounded to `significant` digits, the place of its last digit), SI."""
    place = 10.0 ** (math.floor(math.log10(uncertainty)) - (significant - 1))
    rounded = round(uncertainty / place) * place
    if rounded >= 10.0**significant * place * (1.0 - 1e-12):  # 0.0996 -> 0.10: one digit fewer
        place *= 10.0
        rounded = round(uncertainty / place) * place
    return rounded, place


def _digits_text(number: float, place: float) -> str:
    """Return `number` rounded to a multiple of `place` (both in the written unit), no exponent."""
    decimals = max(0, math.ceil(-math.log10(place) - 1e-9))
    text = f"{round(number / place) * place:.{decimals}f}"
    return "0" if text.lstrip("-").strip("0.") == "" else text  # no "-0" nor "0.000"


def format_quantity(value: float, unit: str, uncertainty: float | None = None, *, digits: int = 6) -> str:
    """Return `value` (SI) as text in the unit spelling `unit` that `parse_quantity` reads back.

    With an `uncertainty` (SI, > 0) the value keeps the digits down to the uncertainty's
    second significant digit (the uncertainty itself is written by `format_uncertainty`);
    without one, `digits` significant digits. No exponent, no trailing zeros without an
    uncertainty to justify them.

    >>> format_quantity(790341.396, "MPa", 79034.1), format_quantity(7.999999999999999e-05, "um")
    ('0.790MPa', '80um')
    >>> format_quantity(0.05, "%")
    '5%'
    """
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"cannot write the non-finite number {value!r} as a quantity")
    _, scale = unit_scale(unit)
    shown = number / scale
    if uncertainty is not None and math.isfinite(uncertainty) and uncertainty > 0.0:
        _, place = _quantum(float(uncertainty))
        return _digits_text(shown, place / scale) + unit
    if shown == 0.0:
        return "0" + unit
    import numpy as np

    text = np.format_float_positional(shown, precision=digits, unique=False, fractional=False, trim="-")
    return text + unit


def format_uncertainty(uncertainty: float, si_unit: str, *, significant: int = 2) -> str:
    """Return a standard uncertainty (SI, >= 0) with `significant` digits, in steps of 1000 of
    `si_unit` ("79kPa", "4.0um"); zero is "0" with the unit.

    >>> format_uncertainty(79034.1, "Pa"), format_uncertainty(4e-6, "m"), format_uncertainty(0.0995, "Pa")
    ('79kPa', '4.0um', '0.10Pa')
    """
    number = float(uncertainty)
    if not (math.isfinite(number) and number >= 0.0):
        raise ValueError(f"an uncertainty is finite and >= 0, got {uncertainty!r}")
    if number == 0.0:
        return "0" + si_unit
    rounded, place = _quantum(number, significant)
    unit = engineering_unit(rounded, si_unit)
    _, scale = unit_scale(unit)
    return _digits_text(rounded / scale, place / scale) + unit


def quantity(unit: str) -> Any:
    """Return a pydantic field type for a quantity in SI `unit`, parsed from text with a unit.

    Validated from a file (`load_model` passes the context {"units": "required"}), a
    bare number is refused unless the field's name ends in the SI unit; constructed in
    Python (no context), numbers are SI as everywhere inside.
    """

    from pydantic import BeforeValidator

    def _parse(value: Any, info: ValidationInfo) -> float:
        strict = (info.context or {}).get("units") == FILE_CONTEXT["units"]
        return _to_si(value, unit, bare=not strict or name_carries_unit(info.field_name or "", unit))

    return Annotated[float, BeforeValidator(_parse), SIUnit(unit)]


@dataclass(frozen=True)
class SIUnit:
    """Marks a quantity field with its SI unit, so that a message can say it (`core.fileio`)."""

    unit: str


# The pydantic field types, built on first use (`from dea_bench.core.units import Length`), so
# that the command line's parsing of flags does not import pydantic.
_FIELD_TYPES = {
    "Length": "m",
    "Pressure": "Pa",
    "Voltage": "V",
    "Current": "A",
    "Duration": "s",
    "VoltageRate": "V/s",
    "Field": "V/m",
    "PressureRate": "Pa/s",
    "Density": "kg/m3",
    "Acceleration": "m/s2",
    "Speed": "m/s",
    "Mass": "kg",
    "Frequency": "Hz",
    "Fraction": "1",
}

if TYPE_CHECKING:  # what the checkers see: SI floats
    Length: TypeAlias = float
    Pressure: TypeAlias = float
    Voltage: TypeAlias = float
    Current: TypeAlias = float
    Duration: TypeAlias = float
    VoltageRate: TypeAlias = float
    Field: TypeAlias = float
    PressureRate: TypeAlias = float
    Density: TypeAlias = float
    Acceleration: TypeAlias = float
    Speed: TypeAlias = float
    Mass: TypeAlias = float
    Frequency: TypeAlias = float
    Fraction: TypeAlias = float


def __getattr__(name: str) -> Any:
    unit = _FIELD_TYPES.get(name)
    if unit is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    field_type = quantity(unit)
    globals()[name] = field_type
    return field_type
