"""Fit the specimen's effective modulus to one measured apex, by inverting the fast model.

At fixed thickness H, scaling the modulus E by k scales both groups the same way,
P = p a/(mu H) -> P/k and Phi^2 = eps V^2/(mu H^2) -> Phi^2/k: one measurement moves the
state along a ray in the (P, Phi^2) plane. Along it the apex falls monotonically as the
membrane stiffens (k up) on the taut branch, which ends on the soft side where the ray
leaves the valid domain (the snap-through fold, the limit pressure, or the wrinkling
boundary). So the fit is two bracketed scalar searches on the table path (fast.py),
microseconds per evaluation: the soft end of the branch by bisection on the status,
then the apex root by Brent's method. A measured apex above the largest the branch
reaches is an error: no modulus gives it.

Why the modulus and not the thickness: see docs/model-large.md ("Calibration").
The uncertainty of the fitted modulus is the apex uncertainty over the slope
|d apex / d E| at the fit (first order).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from scipy.optimize import brentq

from dea_bench.errors import ModelInputError
from dea_bench.model.fast import load_table
from dea_bench.model.groups import group_scales, water_group
from dea_bench.model.inputs import check_membrane, check_nonnegative
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, OK, WRINKLED, Prediction

# States that end the taut branch on the soft side (bending_dominated is a validity flag on
# the stiff side, where the membrane number still exists; it is reported, not refused).
_BRANCH_ENDS = (BEYOND_SNAP_THROUGH, BEYOND_LIMIT_PRESSURE, WRINKLED)
_RATIO_XTOL = 1e-12  # relative, on the modulus ratio k
_BISECTIONS = 30  # on log k for the soft end: k to 1e-9, the largest apex to ~1e-5


class CalibrationError(ModelInputError):
    """The measured apex cannot be reached by any modulus (or the inputs are unusable)."""


@dataclass(frozen=True)
class Calibration:
    """A fitted effective modulus and the calibrated specimen, SI units.

    modulus_pa: E fitted (thickness held at nominal); modulus_sigma_pa: its 1-sigma
    uncertainty from apex_sigma_m (None without one); nominal_modulus_pa: E before.
    status: the fast model's status at the fitted state ("ok" or "bending_dominated").
    max_apex_m: the largest apex any modulus gives at these loads (the soft end).
    """

    membrane: Membrane
    modulus_pa: float
    modulus_sigma_pa: float | None
    nominal_modulus_pa: float
    pressure_pa: float
    voltage_v: float
    apex_m: float
    apex_sigma_m: float | None
    water_column: bool
    status: str
    max_apex_m: float

    @property
    def modulus_ratio(self) -> float:
        """Return E_fitted / E_nominal."""
        return self.modulus_pa / self.nominal_modulus_pa

    def predict(self, pressure_pa: Any, voltage_v: Any = 0.0, **options: Any) -> Prediction:
        """Predict with the calibrated specimen (same options as `dea_bench.model.predict`)."""
        from dea_bench.model.registry import predict

        if self.water_column:
            options.setdefault("water_column", True)
        return predict(self.membrane, pressure_pa, voltage_v, **options)

    def to_json(self) -> dict[str, Any]:
        """Return the JSON fields of a calibration (SI, unit-suffixed)."""
        return {
            "calibrated_modulus_pa": self.modulus_pa,
            "calibrated_modulus_sigma_pa": self.modulus_sigma_pa,
            "nominal_modulus_pa": self.nominal_modulus_pa,
            "calibration_pressure_pa": self.pressure_pa,
            "calibration_voltage_v": self.voltage_v,
            "calibration_apex_m": self.apex_m,
            "calibration_apex_sigma_m": self.apex_sigma_m,
            "calibration_status": self.status,
            "water_column": self.water_column,
        }


def apex_along_modulus(membrane: Membrane, pressure_pa: float, voltage_v: float, water_column: bool = False) -> Any:
    """Return f(k) -> (apex m, status) of the fast model with E scaled by k (thickness fixed)."""
    scale_p, scale_phi2 = group_scales(membrane)
    pressure, phi2 = pressure_pa * scale_p, voltage_v * voltage_v * scale_phi2
    radius_m = membrane.radius_m
    table = load_table()
    evaluate: Callable[[float, float], tuple] = table.evaluate_scalar
    if water_column:
        from dea_bench.model.water import evaluate_water_scalar

        water = water_group(membrane)

        def wet(p: float, f: float) -> tuple:  # G scales like P: 1/k with the modulus
            return evaluate_water_scalar(table, p, f, water * p / pressure, with_fold=False)

        evaluate = wet

    def apex(ratio: float) -> tuple[float, str]:
        values = evaluate(pressure / ratio, phi2 / ratio)
        return values[0] * radius_m, values[2]

    return apex


def calibrate_modulus(
    membrane: Membrane,
    pressure_pa: float,
    voltage_v: float,
    apex_m: float,
    apex_sigma_m: float | None = None,
    water_column: bool = False,
) -> Calibration:
    """Fit Young's modulus (Pa) so the fast neo-Hookean model gives `apex_m` at (p, V).

    Thickness, radius and permittivity are held. Raises CalibrationError when the apex
    is not positive or is above the largest apex any modulus gives at these loads.

    >>> m = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    >>> fit = calibrate_modulus(m, 1370.0, 0.0, 7.84e-3)
    >>> round(fit.modulus_pa / 1e6, 3)
    0.757
    """
    check_membrane(membrane)
    pressure_pa = _scalar("pressure_pa", pressure_pa)
    voltage_v = _scalar("voltage_v", voltage_v)
    apex_m = _scalar("apex_m", apex_m)
    if not apex_m > 0.0 or not pressure_pa > 0.0:
        raise CalibrationError(
            f"calibration needs a positive pressure and apex, got pressure_pa = {pressure_pa!r}, apex_m = {apex_m!r}"
        )
    if apex_sigma_m is not None:
        apex_sigma_m = _scalar("apex_sigma_m", apex_sigma_m)
    apex = apex_along_modulus(membrane, pressure_pa, voltage_v, water_column)
    soft, stiff = _branch(apex, apex_m)
    soft_apex_m = apex(soft)[0]
    if not apex_m < soft_apex_m:
        raise CalibrationError(
            f"measured apex {apex_m * 1e3:.4g} mm at p = {pressure_pa / 1e3:.4g} kPa, V = {voltage_v / 1e3:.4g} kV "
            f"is beyond what any modulus gives: the largest taut apex is {soft_apex_m * 1e3:.4g} mm, at "
            f"E = {soft * membrane.youngs_modulus_pa / 1e6:.4g} MPa, where the branch ends "
            f"({apex(soft * 0.999)[1]} below it)"
        )
    ratio = brentq(lambda k: apex(k)[0] - apex_m, soft, stiff, xtol=_RATIO_XTOL * soft, rtol=_RATIO_XTOL)
    modulus_pa = ratio * membrane.youngs_modulus_pa
    sigma = None
    if apex_sigma_m is not None:
        slope = _slope(apex, ratio, soft) / membrane.youngs_modulus_pa  # m per Pa
        sigma = apex_sigma_m / abs(slope) if slope != 0.0 else math.inf
    return Calibration(
        membrane=replace(membrane, youngs_modulus_pa=modulus_pa),
        modulus_pa=modulus_pa,
        modulus_sigma_pa=sigma,
        nominal_modulus_pa=membrane.youngs_modulus_pa,
        pressure_pa=pressure_pa,
        voltage_v=voltage_v,
        apex_m=apex_m,
        apex_sigma_m=apex_sigma_m,
        water_column=water_column,
        status=_fitted_status(membrane, ratio, pressure_pa, voltage_v, water_column, apex(ratio)[1]),
        max_apex_m=soft_apex_m,
    )


def _scalar(name: str, value: Any) -> float:
    try:
        number = check_nonnegative(name, value)
    except ModelInputError as exc:
        raise CalibrationError(str(exc)) from None
    if not isinstance(number, float):
        raise CalibrationError(f"{name} must be one number for a calibration, got {value!r}")
    return number


def _branch(apex: Callable[[float], tuple[float, str]], apex_m: float) -> tuple[float, float]:
    """Return (soft, stiff) modulus ratios: the soft end of the taut branch and one above the fit.

    The soft end: from a ratio whose state has no taut equilibrium (P beyond the limit
    pressure), bisect in log k on the status to the last taut state.
    """
    stiff = 1.0
    while apex(stiff)[1] in _BRANCH_ENDS:  # nominal already soft beyond the branch: stiffen
        stiff *= 4.0
    soft = stiff
    while apex(soft)[1] not in _BRANCH_ENDS:
        soft *= 0.25
    low, high = soft, soft * 4.0  # low: no taut state; high: taut
    for _ in range(_BISECTIONS):
        mid = math.sqrt(low * high)
        if apex(mid)[1] in _BRANCH_ENDS:
            low = mid
        else:
            high = mid
    while not apex(stiff)[0] < apex_m:  # the apex falls as the membrane stiffens
        stiff *= 4.0
    return high, stiff


def _slope(apex: Callable[[float], tuple[float, str]], ratio: float, soft: float) -> float:
    """Return d apex / d k at the fit by a central difference (one-sided next to the soft end)."""
    step = 1e-4 * ratio
    if ratio - step <= soft:
        return (apex(ratio + step)[0] - apex(ratio)[0]) / step
    return (apex(ratio + step)[0] - apex(ratio - step)[0]) / (2.0 * step)


def _fitted_status(
    membrane: Membrane, ratio: float, pressure_pa: float, voltage_v: float, water_column: bool, status: str
) -> str:
    """Return the fitted state's status with the membrane validity flag applied."""
    if status != OK:
        return status
    from dea_bench.model.registry import predict

    fitted = replace(membrane, youngs_modulus_pa=ratio * membrane.youngs_modulus_pa)
    return str(predict(fitted, pressure_pa, voltage_v, water_column=water_column).status)
