"""The prediction band from stated tolerances (model/band.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dea_bench.core.errors import ModelInputError
from dea_bench.model import Membrane, predict, prediction_band

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
TOLERANCES = {"thickness_tolerance": 0.05, "modulus_tolerance": 0.1, "pressure_resolution_pa": 10.0}


def test_the_band_holds_every_specimen_inside_the_stated_tolerances() -> None:
    volts = np.array([0.0, 1500.0, 3000.0])
    band = prediction_band(PAPER, 1370.0, volts, **TOLERANCES)
    assert np.all(band.low_m < band.nominal_m) and np.all(band.nominal_m < band.high_m)
    rng = np.random.default_rng(14)
    for _ in range(30):  # sampled independently of the corner argument
        t, e, p = rng.uniform(-1, 1, 3)
        specimen = replace(PAPER, thickness_m=100e-6 * (1 + 0.05 * t), youngs_modulus_pa=0.8e6 * (1 + 0.1 * e))
        apex = predict(specimen, 1370.0 + 10.0 * p, volts).apex_deflection_m
        assert np.all(band.contains(apex))


def test_no_tolerance_is_no_band_and_a_scalar_stays_a_scalar() -> None:
    band = prediction_band(PAPER, 1370.0, 3000.0)
    assert isinstance(band.low_m, float)
    assert band.low_m == band.nominal_m == band.high_m


def test_a_corner_beyond_the_fold_has_no_number_and_says_why() -> None:
    v_c = predict(PAPER, 1370.0).snap_through_voltage_v
    band = prediction_band(PAPER, 1370.0, 0.97 * v_c, modulus_tolerance=0.1)
    assert band.high_status == "beyond_snap_through" and np.isnan(band.high_m)
    assert band.low_status == "ok" and band.low_m < band.nominal_m
    assert not band.contains(band.nominal_m)  # an end without a number contains nothing


def test_the_band_with_the_water_column_sits_below_the_dry_one() -> None:
    dry = prediction_band(PAPER, 1370.0, 0.0, **TOLERANCES)
    wet = prediction_band(PAPER, 1370.0, 0.0, water_column=True, **TOLERANCES)
    assert wet.high_m < dry.high_m and wet.low_m < dry.low_m


@pytest.mark.parametrize(
    "bad", [{"thickness_tolerance": -0.1}, {"modulus_tolerance": 1.0}, {"pressure_resolution_pa": -1}]
)
def test_bad_tolerances_are_refused(bad: dict) -> None:
    with pytest.raises(ModelInputError):
        prediction_band(PAPER, 1370.0, 0.0, **bad)
