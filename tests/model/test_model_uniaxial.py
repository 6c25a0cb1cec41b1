"""Eqs. 1-3 and the Young's modulus fit, checked against data made from the equations."""

import math

import numpy as np
import pytest

from dea_bench.core.constants import VACUUM_PERMITTIVITY_F_PER_M
from dea_bench.core.errors import ModelInputError
from dea_bench.model.uniaxial import (
    fit_youngs_modulus,
    head_for_pressure_m,
    hydrostatic_pressure_pa,
    thickness_strain_from_widths,
    uniaxial_thickness_strain,
)

EPS = 2.72 * VACUUM_PERMITTIVITY_F_PER_M
VOLTAGES_V = np.linspace(0.0, 3000.0, 13)


def test_fit_of_exact_eq1_data_returns_the_modulus():
    thickness = np.full_like(VOLTAGES_V, 100e-6)
    strain = uniaxial_thickness_strain(VOLTAGES_V, thickness, 0.8e6)
    fit = fit_youngs_modulus(VOLTAGES_V, thickness, strain)
    assert fit.youngs_modulus_pa == pytest.approx(0.8e6, rel=1e-12)
    assert fit.standard_error_pa < 1e-6 * fit.youngs_modulus_pa
    assert fit.n_points == len(VOLTAGES_V)
    assert fit.slope_m2_per_v2 == pytest.approx(EPS / 0.8e6, rel=1e-12)


def test_noisy_fits_cover_the_true_modulus_as_often_as_their_standard_error_says():
    rng = np.random.default_rng(20210101)
    true_e = 1.0e6
    thickness = np.repeat([80e-6, 100e-6, 120e-6], 8)
    voltage = np.tile(np.linspace(500.0, 3000.0, 8), 3)
    clean = uniaxial_thickness_strain(voltage, thickness, true_e)
    noise = 0.1 * float(np.max(clean))
    estimates, errors = [], []
    for _ in range(400):
        fit = fit_youngs_modulus(voltage, thickness, clean + rng.normal(0, noise, clean.shape))
        estimates.append(fit.youngs_modulus_pa)
        errors.append(fit.standard_error_pa)
        assert fit.residual_std == pytest.approx(noise, rel=0.6)
    estimates, errors = np.array(estimates), np.array(errors)
    within_1se = np.mean(np.abs(estimates - true_e) < errors)
    within_2se = np.mean(np.abs(estimates - true_e) < 2 * errors)
    # binomial sigma at n = 400 is about 0.023 (1 SE) and 0.011 (2 SE); allow 3 sigma
    assert abs(within_1se - 0.683) < 0.07
    assert abs(within_2se - 0.954) < 0.035
    assert np.std(estimates) == pytest.approx(np.mean(errors), rel=0.15)


@pytest.mark.parametrize(
    ("slope_e17", "thickness_um", "printed_mpa"), [(1.98, 80, "1.22"), (2.60, 100, "0.93"), (1.78, 120, "1.35")]
)
def test_paper_slopes_give_these_moduli(slope_e17, thickness_um, printed_mpa):
    slope = slope_e17 * 1e-17
    thickness = np.full_like(VOLTAGES_V, thickness_um * 1e-6)
    strain = slope * (VOLTAGES_V / thickness) ** 2  # the paper's fitted line
    fit = fit_youngs_modulus(VOLTAGES_V, thickness, strain)
    assert fit.youngs_modulus_pa == pytest.approx(EPS / slope, rel=1e-12)
    assert abs(fit.youngs_modulus_pa / 1e6 - float(printed_mpa)) < 0.005


def test_the_printed_modulus_range_is_not_what_the_slopes_give():
    moduli = [EPS / (s * 1e-17) / 1e6 for s in (1.98, 2.60, 1.78)]
    assert abs(min(moduli) - 0.825) > 0.05  # printed "0.825 to 1.21 MPa"
    assert abs(max(moduli) - 1.21) > 0.05


def test_eq2_recovers_the_strain_of_an_incompressible_stretch():
    for strain in (0.0, 0.01, 0.1, 0.3):
        l1_off, l2_off, t_off = 0.02, 0.03, 100e-6
        volume = l1_off * l2_off * t_off
        t_on = t_off * (1 - strain)
        # stretch the electrode anisotropically; only the area matters
        l1_on = l1_off * (t_off / t_on) ** 0.7
        l2_on = volume / (t_on * l1_on)
        assert thickness_strain_from_widths(l1_off, l2_off, l1_on, l2_on) == pytest.approx(strain, abs=1e-14)


def test_eq2_refuses_a_zero_width():
    with pytest.raises(ModelInputError, match="l2_on_m"):
        thickness_strain_from_widths(0.02, 0.03, 0.02, 0.0)


def test_eq3_head_and_its_inverse():
    head = head_for_pressure_m(1370.0)
    assert hydrostatic_pressure_pa(0.5 + head, 0.5) == pytest.approx(1370.0, rel=1e-12)
    assert hydrostatic_pressure_pa(1.0, 0.0, density_kg_per_m3=1000.0, gravity_m_per_s2=10.0) == pytest.approx(1e4)
    assert 0.13 < head < 0.15  # about 14 cm of water for the paper's highest pressure
    assert np.allclose(hydrostatic_pressure_pa(np.array([0.1, 0.2]), 0.0), [978.8, 1957.6], rtol=1e-3)


@pytest.mark.parametrize(
    ("voltage", "thickness", "strain", "match"),
    [
        ([1000.0], [1e-4], [0.01], "at least two"),
        ([0.0, 0.0, 0.0], [1e-4] * 3, [0.0] * 3, "at least two"),
        ([1000.0, 2000.0], [1e-4, 0.0], [0.01, 0.04], r"thickness_m\[1\]"),
        ([1000.0, math.nan], [1e-4, 1e-4], [0.01, 0.04], r"voltage_v\[1\]"),
        ([1000.0, 2000.0], [1e-4, 1e-4], [0.01], "differ in length"),
        ([1000.0, 2000.0], [1e-4, 1e-4], [-0.01, -0.04], "not positive"),
    ],
)
def test_fit_refuses_bad_data(voltage, thickness, strain, match):
    with pytest.raises(ModelInputError, match=match):
        fit_youngs_modulus(voltage, thickness, strain)
