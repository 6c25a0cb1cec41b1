"""Fit the specimen's effective modulus to one measured apex, by inverting the fast model.

At fixed thickness H, scaling the modulus E by k scales both groups the same way,
P = p a/(mu H) -> P/k and Phi^2 = eps V^2/(mu H^2) -> Phi^2/k: one measurement moves the
state along a ray in the (P, Phi^2) plane. Along it the apex falls monotonically as the
membrane stiffens (k up) on the taut branch, which ends on the soft side where the ray
leaves the valid domain (the snap-through fold, the limit pressure, or the wrinkling
boundary). So the fit is two bracketed scalar searches on the table path (fast.py),
microseconds per evaluation: a bracket from the nominal modulus by factors of two, then
the apex root by Brent's method; only where softening reaches the end of the branch first
is that end searched for (bisection on the status). A measured apex above the largest the
branch reaches is an error: no modulus gives it. With the water column each trial is one
dry-table look-up too (`_residual_along_modulus` says why).

Why the modulus and not the thickness: see docs/model-large.md ("Calibration").
The uncertainty of the fitted modulus is the apex uncertainty over the slope
|d apex / d E| at the fit (first order).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from scipy.optimize import brentq

from dea_bench.core.errors import ModelInputError
from dea_bench.model.groups import group_scales, water_group
from dea_bench.model.inputs import check_membrane, check_nonnegative
from dea_bench.model.lookup import load_table
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import (
    BEYOND_LIMIT_PRESSURE,
    BEYOND_SNAP_THROUGH,
    OK,
    OUTSIDE_VALIDITY,
    WRINKLED,
    Prediction,
)
from dea_bench.model.validity import flag_bending
from dea_bench.model.water import water_limit, water_status

# States that end the taut branch on the soft side (bending_dominated is a validity flag on
# the stiff side, where the membrane number still exists; it is reported, not refused). With
# the column, outside_validity is on the soft side too (next to its limit pressure, a large
# drop): the fast path is not within its bound there, so no modulus is fitted from it.
_BRANCH_ENDS = (BEYOND_SNAP_THROUGH, BEYOND_LIMIT_PRESSURE, WRINKLED, OUTSIDE_VALIDITY)
_RATIO_XTOL = 1e-12  # relative, on the modulus ratio k
_BISECTIONS = 30  # on log k for the soft end: k to 1e-9, the largest apex to ~1e-5
_STEPS = 40  # factor-of-two steps from nominal before giving up (2^40: no specimen)


class CalibrationError(ModelInputError):
    """The measured apex cannot be reached by any modulus (or the inputs are unusable)."""


@dataclass(frozen=True)
class Calibration:
    """A fitted effective modulus and the calibrated specimen, SI units.

    modulus_pa: E fitted (thickness held at nominal); modulus_sigma_pa: its 1-sigma
    uncertainty from apex_sigma_m (None without one); nominal_modulus_pa: E before.
    status: the fast model's status at the fitted state ("ok" or "bending_dominated").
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

    @functools.cached_property
    def max_apex_m(self) -> float:
        """Return the largest apex (m) any modulus gives at these loads: the branch's soft end.

        Searched for on first use (30 bisections): the fit itself does not need it.
        """
        nominal = replace(self.membrane, youngs_modulus_pa=self.nominal_modulus_pa)
        apex = apex_along_modulus(nominal, self.pressure_pa, self.voltage_v, self.water_column)
        return float(apex(_soft_end(apex, self.modulus_ratio))[0])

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
    residual = _residual_along_modulus(membrane, pressure_pa, voltage_v, water_column)
    target = apex_m / membrane.radius_m
    soft, stiff = _bracket(residual, target)
    if soft is None:
        apex = apex_along_modulus(membrane, pressure_pa, voltage_v, water_column)
        end = _soft_end(apex, stiff)
        end_apex_m = apex(end)[0]
        if not apex_m < end_apex_m:
            raise CalibrationError(
                f"measured apex {apex_m * 1e3:.4g} mm at p = {pressure_pa / 1e3:.4g} kPa, "
                f"V = {voltage_v / 1e3:.4g} kV is beyond what any modulus gives: the largest taut apex is "
                f"{end_apex_m * 1e3:.4g} mm, at E = {end * membrane.youngs_modulus_pa / 1e6:.4g} MPa, "
                f"where the branch ends ({apex(end * 0.999)[1]} below it)"
            )
        soft = end
    ratio = brentq(lambda k: residual(k, target)[0], soft, stiff, xtol=_RATIO_XTOL * soft, rtol=_RATIO_XTOL)
    modulus_pa = ratio * membrane.youngs_modulus_pa
    sigma = None
    if apex_sigma_m is not None:
        sigma = apex_sigma_m / membrane.radius_m * _ratio_per_apex(residual, ratio, target) * membrane.youngs_modulus_pa
    status, _ = flag_bending(residual(ratio, target)[1], apex_m, pressure_pa, voltage_v, membrane.thickness_m, 0.5)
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
        status=str(status),
    )


def _residual_along_modulus(
    membrane: Membrane, pressure_pa: float, voltage_v: float, water_column: bool
) -> Callable[[float, float], tuple[float, str]]:
    """Return r(k, d) -> (apex/a of the fast model at E scaled by k, minus d; status).

    With the water column the residual is taken at the measured apex d itself: the fast
    path's apex solves d = D(P_eff(d), Phi^2) with the dry table D and P_eff(d) = P -
    kappa G d (model/water.py), so at a trial k the sign of D(P_eff(d)) - d is the sign of
    (apex at k) - d (the map falls with d, so it crosses the diagonal once) and its zero is
    the same k. One dry look-up per trial instead of a self-consistent solve: the fit stays
    as cheap as without the column.
    """
    scale_p, scale_phi2 = group_scales(membrane)
    pressure, phi2 = pressure_pa * scale_p, voltage_v * voltage_v * scale_phi2
    table = load_table()
    if not water_column:

        def dry(ratio: float, target: float) -> tuple[float, str]:
            values = table.evaluate_scalar(pressure / ratio, phi2 / ratio)
            return values[0] - target, values[2]

        return dry
    water = water_group(membrane)
    beta = water / pressure  # the relative drop at the apex per unit apex/a; the same at every k

    def wet(ratio: float, target: float) -> tuple[float, str]:
        p, f, g = pressure / ratio, phi2 / ratio, water / ratio  # G scales like P: 1/k
        limit = water_limit(table, f, g)
        if p >= limit:
            return -target, water_status(table, p, f, g, limit, beta * target, OK)
        k0, k1 = table.kappa_scalar(p, f)
        p_eff = max(p - (k0 + k1 * beta * target) * g * target, 0.0)
        values = table.evaluate_scalar(min(p_eff, table.p_top * (1.0 - 1e-12)), f)
        return values[0] - target, water_status(table, p, f, g, limit, beta * target, values[2])

    return wet


def _bracket(residual: Callable[[float, float], tuple[float, str]], target: float) -> tuple[float | None, float]:
    """Return (soft, stiff) ratios with the root between; soft None where the branch ends first.

    From the nominal modulus (k = 1) by factors of two: the fit is normally within a few
    tens of percent of nominal, so two or three trials. Where softening reaches the end
    of the taut branch before the apex does, stiff is the last taut ratio and the caller
    looks for the branch's end (and whether the apex is reachable at all).
    """
    stiff = 1.0
    for _ in range(_STEPS):  # nominal already beyond the branch: stiffen until taut
        if residual(stiff, target)[1] not in _BRANCH_ENDS:
            break
        stiff *= 4.0
    else:
        raise CalibrationError(f"no taut state up to {stiff:.3g} times the nominal modulus")
    if residual(stiff, target)[0] > 0.0:  # the apex is too large here: stiffen
        for _ in range(_STEPS):
            soft, stiff = stiff, 2.0 * stiff
            if residual(stiff, target)[0] <= 0.0:
                return soft, stiff
        raise CalibrationError(f"the apex stays above the measured one up to {stiff:.3g} times the nominal modulus")
    for _ in range(_STEPS):
        value, status = residual(0.5 * stiff, target)
        if status in _BRANCH_ENDS:
            return _bracket_at_end(residual, target, 0.5 * stiff, stiff)
        if value > 0.0:
            return 0.5 * stiff, stiff
        stiff *= 0.5
    raise CalibrationError(f"the apex stays below the measured one down to {stiff:.3g} times the nominal modulus")


def _bracket_at_end(
    residual: Callable[[float, float], tuple[float, str]], target: float, end: float, taut: float
) -> tuple[float | None, float]:
    """Return (soft, stiff) between the branch's end and a taut ratio whose apex is too small.

    Bisection in log k: a taut midpoint whose apex is large enough closes the bracket;
    (None, taut) when the interval shrinks to the end without one (the apex may be
    unreachable: the caller decides with the full model).
    """
    for _ in range(_BISECTIONS):
        mid = math.sqrt(end * taut)
        value, status = residual(mid, target)
        if status in _BRANCH_ENDS:
            end = mid
        elif value > 0.0:
            return mid, taut
        else:
            taut = mid
    return None, taut


def _soft_end(apex: Callable[[float], tuple[float, str]], taut: float) -> float:
    """Return the soft end of the taut branch: bisect in log k on the status below `taut`."""
    low = taut
    while apex(low)[1] not in _BRANCH_ENDS:
        low *= 0.25
    high = low * 4.0  # low: no taut state; high: taut
    for _ in range(_BISECTIONS):
        mid = math.sqrt(low * high)
        if apex(mid)[1] in _BRANCH_ENDS:
            low = mid
        else:
            high = mid
    return high


def _ratio_per_apex(residual: Callable[[float, float], tuple[float, str]], ratio: float, target: float) -> float:
    """Return |dk / d(apex/a)| at the fit, from the residual's two partial derivatives."""
    step_k, step_d = 1e-6 * ratio, 1e-6 * target
    below, status = residual(ratio - step_k, target)
    if status in _BRANCH_ENDS:  # next to the soft end: one-sided
        below, step_k = residual(ratio, target)[0], 0.5 * step_k
    by_k = (residual(ratio + step_k, target)[0] - below) / (2.0 * step_k)
    by_d = (residual(ratio, target + step_d)[0] - residual(ratio, target - step_d)[0]) / (2.0 * step_d)
    return abs(by_d / by_k) if by_k != 0.0 else math.inf


def _scalar(name: str, value: Any) -> float:
    try:
        number = check_nonnegative(name, value)
    except ModelInputError as exc:
        raise CalibrationError(str(exc)) from None
    if not isinstance(number, float):
        raise CalibrationError(f"{name} must be one number for a calibration, got {value!r}")
    return number
