"""`dea-bench predict`: the balloon's apex deflection, strain and field for one load.

Every dimensional value takes its unit (m, mm, um; Pa, kPa, MPa, mmH2O, cmH2O; V, kV):
a bare number is refused (only 0 and the dimensionless --poisson, --permittivity and
--tolerance go bare). Exit 0 when a prediction was made (its status says whether it is
usable), 2 on a bad value.
"""

from __future__ import annotations

import argparse
import json
import re
from typing import Any

from dea_bench.commands.about import about
from dea_bench.core.errors import ModelInputError, UsageError
from dea_bench.core.ranges import MAX_PRESSURE_PA, MAX_VOLTAGE_V, MODULUS_RANGE_PA, RADIUS_RANGE_M, THICKNESS_RANGE_M
from dea_bench.core.units import parse_quantity
from dea_bench.model import DEFAULT_MODEL, MODEL_NAMES, Membrane, Prediction, predict

# flag -> (SI unit, lowest allowed value, whether the lowest value itself is allowed)
# flag: (SI unit, lowest, lowest allowed, highest): the same bounds as the protocol file's.
_QUANTITIES = {
    "--radius": ("m", RADIUS_RANGE_M[0], True, RADIUS_RANGE_M[1]),
    "--thickness": ("m", THICKNESS_RANGE_M[0], True, THICKNESS_RANGE_M[1]),
    "--modulus": ("Pa", MODULUS_RANGE_PA[0], True, MODULUS_RANGE_PA[1]),
    "--pressure": ("Pa", 0.0, True, MAX_PRESSURE_PA),
    "--voltage": ("V", 0.0, True, MAX_VOLTAGE_V),
    "--permittivity": ("1", 0.0, False, 1000.0),
}

_ARGUMENT_FLAGS = {"pressure_pa": "--pressure", "voltage_v": "--voltage", "tolerance": "--tolerance"}


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "predict",
        help="predict the dome for a pressure and voltage",
        **about("predict"),
    )
    parser.add_argument("--radius", required=True, help="clamp (pipe inner) radius a, e.g. 16mm")
    parser.add_argument("--thickness", required=True, help="membrane thickness t, e.g. 100um")
    parser.add_argument("--modulus", required=True, help="Young's modulus E, e.g. 0.8MPa")
    parser.add_argument("--pressure", required=True, help="water pressure p, e.g. 1.37kPa or 140mmH2O")
    parser.add_argument("--voltage", default="0V", help="voltage V, e.g. 3kV (default 0 V)")
    parser.add_argument("--poisson", default="0.5", help="Poisson's ratio nu in [0, 0.5] (default 0.5)")
    parser.add_argument("--permittivity", default="2.72", help="relative permittivity (default 2.72)")
    parser.add_argument("--model", default=None, help=f"one of {', '.join(MODEL_NAMES)} (default {DEFAULT_MODEL})")
    parser.add_argument("--tolerance", default=None, help="relative accuracy for --model auto, e.g. 1%%")
    parser.add_argument("--profile", default="0", metavar="N", help="also give the profile at N points")
    parser.add_argument(
        "--water-column",
        action="store_true",
        help="the pressure is the head at the clamp plane and falls with height inside the dome (large-strain models)",
    )
    parser.add_argument(
        "--calibrate",
        default=None,
        metavar="V=APEX",
        help="fit the modulus to one measured apex at --pressure, e.g. 0kV=7.84mm (or 0kV=7.84mm+-0.02mm), "
        "then predict with it (large-strain models only)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    # Let "--pressure -1kPa" reach our range check (one line naming flag and value)
    # instead of argparse reading "-1kPa" as an unknown option; no flag here starts "-<digit>".
    parser._negative_number_matcher = re.compile(r"^-\.?\d")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Parse the flags, predict, print; return the exit code."""
    values = {flag: _quantity(flag, getattr(args, flag[2:])) for flag in _QUANTITIES}
    poisson = _number("--poisson", args.poisson)
    if not (0.0 <= poisson <= 0.5):
        raise UsageError(f"--poisson: {args.poisson!r} must be in [0, 0.5]")
    model = args.model
    if model is not None and model not in MODEL_NAMES:
        raise UsageError(f"--model: {model!r} is not one of {', '.join(MODEL_NAMES)}")
    tolerance = None
    if args.tolerance is not None:
        tolerance = _number("--tolerance", args.tolerance)
        if not (0.0 < tolerance < 1.0):
            raise UsageError(f"--tolerance: {args.tolerance!r} must be between 0 and 100 %")
    try:
        points = int(args.profile)
    except ValueError:
        raise UsageError(f"--profile: {args.profile!r} is not a whole number of points") from None
    if not (points == 0 or 2 <= points <= 100_000):
        raise UsageError(f"--profile: {args.profile!r} must be 0 or 2 to 100000 points")
    membrane = Membrane(
        radius_m=values["--radius"],
        thickness_m=values["--thickness"],
        youngs_modulus_pa=values["--modulus"],
        poisson_ratio=poisson,
        permittivity_rel=values["--permittivity"],
    )
    calibration = None
    if args.calibrate is not None:
        calibration = _calibrate(args.calibrate, membrane, values["--pressure"], model, args.water_column)
        membrane = calibration.membrane
    try:
        result = predict(
            membrane,
            values["--pressure"],
            values["--voltage"],
            model=model,
            profile_points=points,
            tolerance=tolerance,
            water_column=args.water_column,
        )
    except ModelInputError as exc:  # the library names its argument; say the flag instead
        message = str(exc)
        if "not available" in message:
            raise UsageError(f"--model: {message}") from None
        if "water column" in message:
            raise UsageError(f"--water-column: {message}") from None
        for argument, flag in _ARGUMENT_FLAGS.items():
            message = message.replace(argument, flag)
        raise UsageError(message) from None
    if args.json:
        out = result.to_json()
        if calibration is not None:
            out.update(_jsonable(calibration.to_json()))
        print(json.dumps(out))
    else:
        if calibration is not None:
            print(format_calibration(calibration))
        print(format_prediction(result))
    return 0


_CALIBRATED_MODELS = (None, "neo-hookean", "neo-hookean-full", "auto")


def _calibrate(text: str, membrane: Membrane, pressure_pa: float, model: str | None, water_column: bool) -> Any:
    """Parse "V=APEX[+-SIGMA]" and fit the modulus (thickness held) with the fast model."""
    from dea_bench.model.calibrate import CalibrationError, calibrate_modulus

    if model not in _CALIBRATED_MODELS:
        raise UsageError(f"--calibrate: the fit is the neo-Hookean model's, so --model {model} cannot use it")
    voltage_text, sep, apex_text = text.partition("=")
    if not sep:
        raise UsageError(f"--calibrate: {text!r} is not VOLTAGE=APEX, e.g. 0kV=7.84mm")
    apex_text, sigma_text = _split_sigma(apex_text)
    try:
        voltage_v = parse_quantity(voltage_text.strip(), "V", name="--calibrate voltage")
        apex_m = parse_quantity(apex_text.strip(), "m", name="--calibrate apex")
        sigma_m = None if sigma_text is None else parse_quantity(sigma_text.strip(), "m", name="--calibrate sigma")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        return calibrate_modulus(
            membrane, pressure_pa, voltage_v, apex_m, apex_sigma_m=sigma_m, water_column=water_column
        )
    except (CalibrationError, ModelInputError) as exc:
        raise UsageError(f"--calibrate {text}: {exc}") from None


def _split_sigma(text: str) -> tuple[str, str | None]:
    for mark in ("+-", "\u00b1"):
        if mark in text:
            apex, _, sigma = text.partition(mark)
            return apex, sigma
    return text, None


def format_calibration(calibration: Any) -> str:
    """Return the line that says what was fitted, to what."""
    sigma = calibration.modulus_sigma_pa
    spread = "" if sigma is None else f" +- {sigma / 1e6:.4f}"
    return (
        f"calibrated modulus  {calibration.modulus_pa / 1e6:.4f}{spread} MPa (fitted to "
        f"{calibration.apex_m * 1e3:.3f} mm at {calibration.voltage_v / 1e3:g} kV, "
        f"{calibration.pressure_pa / 1e3:g} kPa; nominal {calibration.nominal_modulus_pa / 1e6:g} MPa, "
        f"thickness held)"
    )


def _jsonable(values: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and v != v else v) for k, v in values.items()}


def _quantity(flag: str, text: str) -> float:
    unit, low, low_allowed, high = _QUANTITIES[flag]
    try:
        value = parse_quantity(text, unit, name=flag)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not (value >= low if low_allowed else value > low):
        relation = ">=" if low_allowed else ">"
        raise UsageError(f"{flag}: {text!r} must be {relation} {low:g} {unit}")
    if not (value <= high):
        raise UsageError(f"{flag}: {text!r} must be <= {high:g} {unit} (no bench or specimen is beyond that)")
    return value


def _number(flag: str, text: str) -> float:
    try:
        return parse_quantity(text, "1", name=flag)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def format_prediction(result: Prediction) -> str:
    """Return the short human-readable table for one prediction."""
    rows: list[tuple[str, Any]] = [
        ("model", result.model + (f" ({result.reason})" if result.reason else "")),
        ("status", result.status),
        ("apex deflection", _scaled(result.apex_deflection_m, 1e3, "mm", ".3f")),
        ("pole stretch", _scaled(result.pole_stretch, 1.0, "", ".4f")),
        ("pole thickness strain", _scaled(result.pole_thickness_strain, 100.0, "%", ".2f")),
        ("field, nominal V/t", _scaled(result.field_nominal_v_per_m, 1e-6, "V/um", ".2f")),
        ("field, true (thinned)", _scaled(result.field_true_v_per_m, 1e-6, "V/um", ".2f")),
    ]
    if result.snap_through_voltage_v is not None:
        rows.append(("snap-through voltage", _scaled(result.snap_through_voltage_v, 1e-3, "kV", ".3f")))
    if result.limit_pressure_pa is not None:
        rows.append(("limit pressure", _scaled(result.limit_pressure_pa, 1e-3, "kPa", ".3f")))
    for key, value in result.extra.items():
        if key.endswith("_m") and isinstance(value, float):
            rows.append((key.removesuffix("_m").replace("_", " "), _scaled(value, 1e3, "mm", ".3f")))
    width = max(len(name) for name, _ in rows)
    lines = [f"{name:<{width}}  {value}" for name, value in rows]
    lines += [f"warning: {text}" for text in result.warnings]
    if result.radius_m is not None and result.deflection_m is not None:
        lines.append("")
        lines.append(f"{'r (mm)':>10}  {'w (mm)':>10}")
        lines += [f"{r * 1e3:>10.4f}  {w * 1e3:>10.4f}" for r, w in zip(result.radius_m, result.deflection_m)]
    return "\n".join(lines)


def _scaled(value: Any, scale: float, unit: str, spec: str) -> str:
    if value is None or not isinstance(value, (int, float)) or value != value:
        return "n/a"
    return f"{value * scale:{spec}} {unit}".rstrip()
