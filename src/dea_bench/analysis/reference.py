"""Reference points from a CSV file (e.g. a paper's figure), to overlay on a run's report.

Two kinds of file, told apart by their columns (a header row first; blank lines and
lines starting with # are skipped; every header's suffix is its unit):

- apex points: one swept variable, `voltage_<u>` (v, kv), `radius_<u>` (m, mm) or
  `pressure_<u>` (pa, kpa, mmh2o, ...), and `apex_<u>` (m, mm, um), optionally
  `apex_uncertainty_<u>`; drawn on the apex plot of a run that swept that variable;
- a profile: `r_<u>` and `deflection_<u>` (m, mm, um); drawn on the profiles plot.

An optional `label` column names each point's series (default: the file's name).

    # Koike & Hayakawa 2021, measured apex (text of their Fig. 7 section)
    voltage_kv,apex_mm,label
    0,7.84,Koike & Hayakawa 2021
    3,8.99,Koike & Hayakawa 2021
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dea_bench.core.errors import ConfigError
from dea_bench.core.units import UNITS

# quantity in the header -> its SI dimension (a key of dea_bench.core.units.UNITS)
_QUANTITIES = {
    "voltage": "V",
    "radius": "m",
    "pressure": "Pa",
    "apex": "m",
    "apex_uncertainty": "m",
    "r": "m",
    "deflection": "m",
}
_AXES = ("voltage", "radius", "pressure")


@dataclass(frozen=True)
class ReferenceData:
    """Reference points in SI: `x_si` on `axis` ("voltage", "radius", "pressure" or "r")."""

    kind: str  # "apex" or "profile"
    axis: str
    x_si: np.ndarray
    y_m: np.ndarray
    yerr_m: np.ndarray | None
    labels: list[str]
    path: Path

    def groups(self) -> list[tuple[str, np.ndarray]]:
        """Return (label, row indices) per label, in file order."""
        return [(label, np.flatnonzero(np.array(self.labels) == label)) for label in dict.fromkeys(self.labels)]


def parse_header(name: str) -> tuple[str, float] | None:
    """Return (quantity, scale to SI) for a header such as "voltage_kv", or None if not ours.

    >>> parse_header("voltage_kv")
    ('voltage', 1000.0)
    >>> parse_header("apex_uncertainty_um")
    ('apex_uncertainty', 1e-06)
    """
    quantity, _, suffix = name.strip().lower().rpartition("_")
    dimension = _QUANTITIES.get(quantity)
    if dimension is None:
        return None
    scales = {unit.lower(): scale for unit, scale in UNITS[dimension].items() if unit}
    scale = scales.get(suffix)
    return None if scale is None else (quantity, scale)


def read_reference(path: Path | str) -> ReferenceData:
    """Read a reference CSV; ConfigError names the file, line and value of every problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the reference file: {exc.strerror}") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1) if line.strip() and not line.startswith("#")]
    if not lines:
        raise ConfigError(f"{path}: no header row and no points")
    reader = csv.reader([line for _, line in lines])
    header = [h.strip() for h in next(reader)]
    parsed = {h: parse_header(h) for h in header}
    found = {q[0]: (h, q[1]) for h, q in parsed.items() if q is not None}
    if "apex" in found:
        axes = [a for a in _AXES if a in found]
        if len(axes) != 1:
            raise ConfigError(
                f"{path}: header {','.join(header)}: an apex file needs exactly one of voltage_<unit>, "
                "radius_<unit>, pressure_<unit> (e.g. voltage_kv,apex_mm)"
            )
        kind, axis, y_name = "apex", axes[0], "apex"
    elif "r" in found and "deflection" in found:
        kind, axis, y_name = "profile", "r", "deflection"
    else:
        raise ConfigError(
            f"{path}: header {','.join(header)}: give voltage_kv,apex_mm (or radius_mm / pressure_kpa) "
            "for apex points, or r_mm,deflection_mm for a profile"
        )
    problems: list[str] = []
    x, y, yerr, labels = [], [], [], []
    for (line_number, _), cells in zip(lines[1:], reader, strict=False):
        row = dict(zip(header, (c.strip() for c in cells), strict=False))
        values = {}
        for quantity in (axis, y_name, "apex_uncertainty"):
            if quantity not in found:
                continue
            column, scale = found[quantity]
            try:
                values[quantity] = float(row.get(column, "")) * scale
            except ValueError:
                problems.append(f"{path}: line {line_number}: {column} = {row.get(column)!r} is not a number")
                continue
            if not math.isfinite(values[quantity]):
                problems.append(f"{path}: line {line_number}: {column} = {row.get(column)!r} is not finite")
        if len(values) == len([q for q in (axis, y_name, "apex_uncertainty") if q in found]):
            x.append(values[axis])
            y.append(values[y_name])
            yerr.append(values.get("apex_uncertainty", math.nan))
            labels.append(row.get("label") or path.stem)
    if problems:
        raise ConfigError(problems)
    if not x:
        raise ConfigError(f"{path}: no points below the header")
    error = np.array(yerr) if "apex_uncertainty" in found else None
    return ReferenceData(kind, axis, np.array(x), np.array(y), error, labels, path)
