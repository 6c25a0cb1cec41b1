"""`dea-bench fit-modulus FILE.csv`: Young's modulus from uniaxial data (Eqs. 1-2).

CSV columns (header row first; blank lines and lines starting with # are skipped;
the header's suffix gives the unit of every number in the column):
- voltage: voltage_v, voltage_kv (or voltage_mv)
- thickness: thickness_m, thickness_mm, thickness_um (or thickness_cm)
- either thickness_strain (a fraction), or the four electrode widths off and on,
  l1_off_<u>, l2_off_<u>, l1_on_<u>, l2_on_<u> with <u> one of m, cm, mm, um
  (thickness strain from Eq. 2 with the volume conserved)
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

from dea_bench.commands.about import about
from dea_bench.commands.paths import existing_file
from dea_bench.core.errors import ConfigError, ModelInputError, UsageError
from dea_bench.model.uniaxial import ModulusFit, fit_youngs_modulus, thickness_strain_from_widths

_LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6}
_UNITS = {
    "voltage": {"v": 1.0, "kv": 1e3, "mv": 1e-3},
    "thickness": _LENGTH_UNITS,
    "thickness_strain": {"": 1.0},
    "l1_off": _LENGTH_UNITS,
    "l2_off": _LENGTH_UNITS,
    "l1_on": _LENGTH_UNITS,
    "l2_on": _LENGTH_UNITS,
}
_WIDTHS = ("l1_off", "l2_off", "l1_on", "l2_on")
_MAX_PROBLEMS = 10  # a wholly wrong file should not print thousands of lines


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "fit-modulus",
        help="fit Young's modulus to uniaxial test data",
        description=__doc__.split("\n\n", 1)[1],
        **about("fit-modulus"),
    )
    parser.add_argument(
        "file", type=existing_file("CSV file", (".csv",)), help="CSV file with the columns listed above"
    )
    parser.add_argument("--permittivity", default=2.72, type=float, help="relative permittivity (default 2.72)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Read the file, fit E, print; return the exit code."""
    if not (0.0 < args.permittivity < math.inf):
        raise UsageError(f"--permittivity: {args.permittivity!r} must be > 0")
    columns, source = read_uniaxial_csv(args.file)
    try:
        fit = fit_youngs_modulus(
            columns["voltage"], columns["thickness"], columns["thickness_strain"], permittivity_rel=args.permittivity
        )
    except ModelInputError as exc:
        raise ConfigError(f"{args.file}: {exc}") from None
    if args.json:
        print(json.dumps({**fit.to_json(), "file": str(args.file), "strain_from": source}))
    else:
        print(format_fit(fit, source))
    return 0


def parse_header(name: str) -> tuple[str, float] | None:
    """Return (quantity, scale to SI) for a column header, or None if it is not one of ours."""
    key = name.strip().lower()
    if key in _UNITS and "" in _UNITS[key]:
        return key, _UNITS[key][""]
    quantity, _, suffix = key.rpartition("_")
    scale = _UNITS.get(quantity, {}).get(suffix)
    return None if scale is None else (quantity, scale)


def read_uniaxial_csv(path: Path) -> tuple[dict[str, list[float]], str]:
    """Return SI columns voltage, thickness, thickness_strain and where the strain came from.

    Raises ConfigError naming the file, row (file line number) and column of every problem.
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise UsageError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot be read: {exc}") from None
    rows = [(number, row) for number, row in _csv_rows(text) if row and not row[0].lstrip().startswith("#")]
    if not rows:
        raise ConfigError(f"{path}: no header row")
    header_line, header = rows[0]
    layout, problems = _layout(path, header_line, header)
    if problems:
        raise ConfigError(problems)
    values: dict[str, list[float]] = {quantity: [] for quantity in layout}
    for line, row in rows[1:]:
        if len(row) != len(header):
            problems.append(f"{path}: row {line}: {len(row)} cells, the header has {len(header)}")
            continue
        for quantity, (index, scale) in layout.items():
            cell = row[index].strip()
            try:
                number = float(cell) * scale
            except ValueError:
                number = math.nan
            if not _plausible(quantity, number):
                need = (
                    "a number >= 0"
                    if quantity == "voltage"
                    else "a finite number"
                    if quantity == "thickness_strain"
                    else "a number > 0"
                )
                problems.append(f"{path}: row {line}, column {header[index].strip()} = {cell!r}: expected {need}")
            values[quantity].append(number)
        if len(problems) >= _MAX_PROBLEMS:
            break
    if problems:
        raise ConfigError(problems[:_MAX_PROBLEMS])
    if len(rows) < 3:
        raise ConfigError(f"{path}: needs at least two data rows, found {len(rows) - 1}")
    if "thickness_strain" in values:
        return {k: values[k] for k in ("voltage", "thickness", "thickness_strain")}, "thickness_strain"
    strain = thickness_strain_from_widths(*(values[w] for w in _WIDTHS))
    return {
        "voltage": values["voltage"],
        "thickness": values["thickness"],
        "thickness_strain": list(strain),
    }, "electrode widths (Eq. 2)"


def _csv_rows(text: str):
    reader = csv.reader(text.splitlines())
    for row in reader:
        yield reader.line_num, row


def _layout(path: Path, line: int, header: list[str]) -> tuple[dict[str, tuple[int, float]], list[str]]:
    """Map each quantity to (column index, scale); list problems with the header."""
    layout: dict[str, tuple[int, float]] = {}
    problems = []
    for index, name in enumerate(header):
        parsed = parse_header(name)
        if parsed is None:
            continue  # extra columns (sample id, notes) are allowed
        quantity, scale = parsed
        if quantity in layout:
            problems.append(f"{path}: row {line}: column {name.strip()} repeats {header[layout[quantity][0]].strip()}")
        layout[quantity] = (index, scale)
    for needed, example in (("voltage", "voltage_v or voltage_kv"), ("thickness", "thickness_m or thickness_um")):
        if needed not in layout:
            problems.append(f"{path}: row {line}: no {needed} column ({example}); header is {','.join(header)}")
    widths = [w for w in _WIDTHS if w in layout]
    if "thickness_strain" in layout and widths:
        problems.append(f"{path}: row {line}: give thickness_strain or the electrode widths, not both")
    elif "thickness_strain" not in layout and len(widths) != len(_WIDTHS):
        missing = ", ".join(f"{w}_mm" for w in _WIDTHS if w not in layout)
        problems.append(f"{path}: row {line}: no thickness_strain column and missing widths {missing}")
    return layout, problems


def _plausible(quantity: str, number: float) -> bool:
    if quantity == "voltage":
        return 0.0 <= number < math.inf
    if quantity == "thickness_strain":
        return -math.inf < number < math.inf
    return 0.0 < number < math.inf


def format_fit(fit: ModulusFit, source: str) -> str:
    """Return the short human-readable result of a fit."""
    rows = [
        ("Young's modulus", f"{fit.youngs_modulus_pa / 1e6:.4g} MPa"),
        ("standard error", f"{fit.standard_error_pa / 1e6:.2g} MPa"),
        ("slope s_t vs V^2/t^2", f"{fit.slope_m2_per_v2:.4g} m^2/V^2"),
        ("points", str(fit.n_points)),
        ("residual std", f"{fit.residual_std:.3g}"),
        ("strain from", source),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)
