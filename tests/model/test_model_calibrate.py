"""Fitting the effective modulus to one measured apex (model/calibrate.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dea_bench.model import Calibration, CalibrationError, Membrane, calibrate_modulus, predict
from dea_bench.model.calibrate import apex_along_modulus
from dea_bench.model.fast import ERROR_BOUND
from dea_bench.model.result import OK

NOMINAL = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)


@pytest.mark.parametrize("water_column", [False, True])
@pytest.mark.parametrize(
    ("ratio", "voltage_v"), [(0.9, 0.0), (1.2, 0.0), (0.85, 3000.0), (1.4, 4000.0), (0.55, 0.0), (3.0, 3000.0)]
)
def test_the_fit_recovers_the_modulus_that_made_the_apex(ratio: float, voltage_v: float, water_column: bool) -> None:
    truth = replace(NOMINAL, youngs_modulus_pa=ratio * NOMINAL.youngs_modulus_pa)
    measured = predict(truth, 1370.0, voltage_v, water_column=water_column).apex_deflection_m
    fit = calibrate_modulus(NOMINAL, 1370.0, voltage_v, measured, water_column=water_column)
    assert isinstance(fit, Calibration) and fit.status == OK
    # the wet fit solves the column at the measured apex, the forward model self-consistently
    assert fit.modulus_pa == pytest.approx(truth.youngs_modulus_pa, rel=1e-8 if not water_column else 1e-7)
    assert fit.membrane.thickness_m == NOMINAL.thickness_m  # thickness held
    assert fit.predict(1370.0, voltage_v).apex_deflection_m == pytest.approx(measured, rel=1e-8)


@pytest.mark.parametrize("voltage_v", [0.0, 3000.0])
def test_the_wet_residual_has_the_sign_of_the_full_apex_error(voltage_v: float) -> None:
    # the fit's one-look-up residual with the column must say "too large" exactly where the
    # self-consistent forward model's apex is larger than the measured one
    from dea_bench.model.calibrate import _residual_along_modulus

    apex = apex_along_modulus(NOMINAL, 1370.0, voltage_v, water_column=True)
    residual = _residual_along_modulus(NOMINAL, 1370.0, voltage_v, water_column=True)
    target = 8.3e-3 / NOMINAL.radius_m
    for k in np.geomspace(0.75, 1.5, 41):
        model, status = apex(k)
        if status != OK:
            continue
        assert np.sign(residual(k, target)[0]) == np.sign(model / NOMINAL.radius_m - target), k


def test_the_fit_agrees_with_the_full_solve_within_its_error_bound() -> None:
    truth = replace(NOMINAL, youngs_modulus_pa=0.7e6)
    measured = predict(truth, 1370.0, 2000.0, model="neo-hookean-full").apex_deflection_m
    fit = calibrate_modulus(NOMINAL, 1370.0, 2000.0, measured)
    # d0 ~ E^-(1/3 .. 1): an apex error of ERROR_BOUND is at most ~3x that in E
    assert fit.modulus_pa == pytest.approx(0.7e6, rel=3 * ERROR_BOUND)


def test_the_apex_falls_monotonically_as_the_membrane_stiffens() -> None:
    apex = apex_along_modulus(NOMINAL, 1370.0, 3000.0)
    ratios = np.geomspace(0.7, 20.0, 200)
    values = [apex(k) for k in ratios]
    taut = [v for v, s in values if s == OK]
    assert len(taut) == len(values)
    assert np.all(np.diff(taut) < 0.0)


def test_an_apex_beyond_what_any_modulus_gives_is_a_clear_error() -> None:
    fit = calibrate_modulus(NOMINAL, 1370.0, 3000.0, 8.99e-3)
    assert 8.99e-3 < fit.max_apex_m < 0.05
    with pytest.raises(CalibrationError, match="beyond what any modulus gives") as info:
        calibrate_modulus(NOMINAL, 1370.0, 3000.0, 1.01 * fit.max_apex_m)
    assert f"{fit.max_apex_m * 1e3:.4g} mm" in str(info.value)
    # just below the largest apex a fit still exists, and is softer than any other
    edge = calibrate_modulus(NOMINAL, 1370.0, 3000.0, 0.999 * fit.max_apex_m)
    assert edge.modulus_pa < fit.modulus_pa


@pytest.mark.parametrize("apex_m", [0.0, -1e-3, math.nan])
def test_a_non_positive_or_missing_apex_is_refused(apex_m: float) -> None:
    with pytest.raises(CalibrationError):
        calibrate_modulus(NOMINAL, 1370.0, 0.0, apex_m)


def test_the_modulus_uncertainty_follows_from_the_apex_uncertainty() -> None:
    sigma_m = 0.03e-3
    fit = calibrate_modulus(NOMINAL, 1370.0, 0.0, 7.84e-3, apex_sigma_m=sigma_m)
    low = calibrate_modulus(NOMINAL, 1370.0, 0.0, 7.84e-3 + sigma_m).modulus_pa
    high = calibrate_modulus(NOMINAL, 1370.0, 0.0, 7.84e-3 - sigma_m).modulus_pa
    assert fit.modulus_sigma_pa == pytest.approx(0.5 * (high - low), rel=1e-2)
    assert calibrate_modulus(NOMINAL, 1370.0, 0.0, 7.84e-3).modulus_sigma_pa is None
