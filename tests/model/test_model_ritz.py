"""The Ritz model: coefficients re-derived independently, the cubic, its branches, flags."""

import math
import warnings

import numpy as np
import pytest
from scipy import integrate, optimize

from dea_bench.core.errors import ModelInputError
from dea_bench.model import Membrane, predict
from dea_bench.model.result import BENDING_DOMINATED, OK, OUTSIDE_VALIDITY
from dea_bench.model.ritz import (
    MAX_POLE_STRAIN,
    MIN_APEX_TO_THICKNESS,
    apex_eq22_m,
    apex_ritz_maxwell_m,
    cubic_coefficients,
    largest_cubic_root,
    largest_cubic_root_scalar,
    ritz_energy_j,
)
from dea_bench.model.ritz_shape import (
    deflection_shape,
    eq13_as_printed,
    eq13_zero_crossing,
    membrane_energy_integral,
    ritz_coefficients,
)

WORKED = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.80e6)
WORKED_PRESSURE_PA = 1.37e3


def _printed_match(derived: float, printed: str) -> bool:
    """True when `derived` agrees with `printed` to one unit of its last printed digit."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return abs(derived - float(printed)) <= 10.0**-decimals


@pytest.mark.parametrize(
    ("attribute", "printed"),
    [
        ("kappa0", "0.799"),  # Eq. 16, c0
        ("alpha", "0.441"),  # Eq. 17
        ("beta", "0.402"),  # Eq. 18
        ("eq21_bending", "0.882"),  # Eq. 21
        ("eq21_stretching", "1.61"),  # Eq. 21
        ("eq22", "0.657"),  # Eq. 22
    ],
)
def test_derived_coefficients_reproduce_the_printed_ones(attribute, printed):
    assert _printed_match(getattr(ritz_coefficients(0.5), attribute), printed)


def test_load_work_coefficient_is_five_elevenths():
    assert ritz_coefficients(0.5).gamma == pytest.approx(5.0 / 11.0, rel=1e-13)


def test_printed_c1_is_not_reproduced():
    c = ritz_coefficients(0.5)
    assert not _printed_match(c.kappa1, "-0.148")
    assert c.kappa1 < -0.2  # the derived c1 is about -0.258 d0^2/a^4
    # the printed pair is not the minimiser: it stores clearly more energy, and its
    # gradient along c1 is far from zero.
    i2_min = membrane_energy_integral(0.5, c.kappa0, c.kappa1)
    i2_printed = membrane_energy_integral(0.5, 0.799, -0.148)
    assert i2_printed > i2_min * 1.001
    step = 1e-4
    slope = (
        membrane_energy_integral(0.5, 0.799, -0.148 + step) - membrane_energy_integral(0.5, 0.799, -0.148 - step)
    ) / (2 * step)
    assert abs(slope) > 1e-3


def _hand_shape(nu):
    """f, f', f'' written out by hand (independent of numpy.polynomial)."""
    k = (1 + nu) / (5 + nu)
    return (
        lambda r: (1 - r * r) * (1 - k * r * r),
        lambda r: -2 * (1 + k) * r + 4 * k * r**3,
        lambda r: -2 * (1 + k) + 12 * k * r * r,
    )


@pytest.mark.parametrize("nu", [0.5, 0.3, 0.0])
def test_coefficients_agree_with_quadrature_and_numerical_minimisation(nu):
    f, fp, fpp = _hand_shape(nu)

    def i2(kappa):
        k0, k1 = kappa

        def integrand(r):
            g_over_r = (1 - r) * (k0 + k1 * r)
            g_prime = k0 + 2 * (k1 - k0) * r - 3 * k1 * r * r
            e_r = g_prime + fp(r) ** 2 / 2
            return (e_r**2 + g_over_r**2 + 2 * nu * e_r * g_over_r) * r

        return integrate.quad(integrand, 0, 1, epsabs=1e-13, epsrel=1e-13)[0]

    found = optimize.minimize(i2, x0=[0.5, 0.0], method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-15})
    c = ritz_coefficients(nu)
    assert found.x == pytest.approx([c.kappa0, c.kappa1], abs=1e-6)
    assert found.fun / (1 - nu**2) == pytest.approx(c.beta, rel=1e-9)
    bending = integrate.quad(lambda r: (fpp(r) ** 2 + (fp(r) / r) ** 2 + 2 * nu * fpp(r) * fp(r) / r) * r, 1e-12, 1)[0]
    assert bending / (12 * (1 - nu**2)) == pytest.approx(c.alpha, rel=1e-9)
    assert 2 * integrate.quad(lambda r: f(r) * r, 0, 1)[0] == pytest.approx(c.gamma, rel=1e-12)
    assert integrate.quad(lambda r: fp(r) ** 2 * r, 0, 1)[0] == pytest.approx(c.maxwell_j, rel=1e-12)


def test_shape_is_positive_inside_and_zero_at_the_clamp():
    rho = np.linspace(0, 1, 2001)[:-1]
    for nu in (0.0, 0.3, 0.5):
        assert np.all(deflection_shape(rho, nu) > 0)
        assert deflection_shape(np.array([1.0]), nu)[0] == 0.0
        assert deflection_shape(np.array([0.0]), nu)[0] == 1.0


def test_printed_eq13_dips_below_the_clamp_plane():
    rho_cross = eq13_zero_crossing(0.5)
    inside = np.linspace(rho_cross + 1e-3, 1 - 1e-3, 50)
    assert np.all(eq13_as_printed(inside, 0.5) < 0)
    assert rho_cross == pytest.approx(math.sqrt(3 / 11))


def test_worked_example_gives_what_eq22_really_gives_not_the_printed_value():
    d0 = predict(WORKED, WORKED_PRESSURE_PA, model="paper").apex_deflection_m
    assert abs(d0 - 7.71e-3) > 0.5e-3
    # With the printed 0.657 Eq. 22 gives 6.83 mm; the derived 0.6566 gives 6.82 (docs/model-paper.md)
    assert d0 == pytest.approx(6.83e-3, abs=0.01e-3)
    load = WORKED_PRESSURE_PA * WORKED.radius_m / (WORKED.youngs_modulus_pa * WORKED.thickness_m)
    assert 0.657 * WORKED.radius_m * load ** (1 / 3) == pytest.approx(6.83e-3, abs=0.005e-3)
    # the printed 7.71 mm would need t of about 69 um at E = 0.80 MPa
    c = ritz_coefficients(0.5)
    needed_t = (
        WORKED_PRESSURE_PA * WORKED.radius_m / WORKED.youngs_modulus_pa * (c.eq22 * WORKED.radius_m / 7.71e-3) ** 3
    )
    assert needed_t == pytest.approx(69e-6, abs=1e-6)


def test_eq21_tends_to_eq22_as_the_thickness_goes_to_zero():
    group = WORKED_PRESSURE_PA * WORKED.radius_m / (WORKED.youngs_modulus_pa * WORKED.thickness_m)
    errors = []
    for t in (1e-3, 1e-4, 1e-5):
        m = Membrane(radius_m=0.016, thickness_m=t, youngs_modulus_pa=0.8e6)
        pressure = group * WORKED.youngs_modulus_pa * t / WORKED.radius_m  # keep p a / E t fixed
        eq21 = predict(m, pressure, model="ritz-maxwell").apex_deflection_m
        eq22 = apex_eq22_m(m, pressure)
        errors.append(abs(eq22 - eq21) / eq22)
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] / errors[2] == pytest.approx(100, rel=0.05)  # bending is an O(t^2) correction


CASES = [(1370.0, 0.0), (1370.0, 3000.0), (200.0, 1500.0), (1e-3, 3000.0), (5000.0, 10.0), (0.0, 3000.0)]


@pytest.mark.parametrize(("pressure_pa", "voltage_v"), CASES)
def test_root_satisfies_the_cubic_and_is_the_energy_minimum(pressure_pa, voltage_v):
    d0 = apex_ritz_maxwell_m(WORKED, pressure_pa, voltage_v)  # the energy minimum, taut or not
    linear, constant = cubic_coefficients(WORKED, pressure_pa, voltage_v)
    y = d0 / WORKED.radius_m
    scale = max(y**3, abs(linear * y), constant, 1e-300)
    assert abs(y**3 + linear * y - constant) <= 1e-12 * scale
    h = 1e-6 * max(d0, 1e-6)

    def energy(x):
        return ritz_energy_j(WORKED, x, pressure_pa, voltage_v)

    derivative = (energy(d0 + h) - energy(d0 - h)) / (2 * h)
    curvature = (energy(d0 + h) - 2 * energy(d0) + energy(d0 - h)) / h**2
    force_scale = math.pi * 0.5 * WORKED.youngs_modulus_pa * WORKED.thickness_m * max(y, 1e-3) ** 3 * WORKED.radius_m
    assert abs(derivative) < 1e-5 * force_scale
    assert curvature > 0
    grid = np.linspace(-3 * WORKED.radius_m, 3 * WORKED.radius_m, 6001)
    assert energy(d0) <= min(energy(x) for x in grid) + 1e-12 * abs(energy(d0))


def test_closed_form_root_is_the_largest_real_root():
    rng = np.random.default_rng(7)
    linear = rng.normal(0, 1, 400) * 10.0 ** rng.uniform(-6, 2, 400)
    constant = rng.uniform(0, 1, 400) * 10.0 ** rng.uniform(-6, 2, 400)
    roots = largest_cubic_root(linear, constant)
    for p, q, y in zip(linear, constant, roots):
        reference = max(r.real for r in np.roots([1, 0, p, -q]) if abs(r.imag) < 1e-7 * max(1, abs(r)))
        assert y == pytest.approx(reference, rel=1e-6, abs=1e-9)
        assert largest_cubic_root_scalar(float(p), float(q)) == pytest.approx(y, rel=1e-13, abs=1e-300)


def test_sign_change_of_the_linear_coefficient_at_p_to_zero_is_continuous_and_finite():
    linear_at_0, _ = cubic_coefficients(WORKED, 0.0, 0.0)
    c = ritz_coefficients(0.5)
    # the voltage where the linear coefficient vanishes (flat-plate electrostatic buckling)
    v_buckle = math.sqrt(
        c.alpha
        * WORKED.youngs_modulus_pa
        * WORKED.thickness_m**4
        / (c.maxwell_j * WORKED.permittivity_f_per_m * WORKED.radius_m**2)
    )
    assert linear_at_0 > 0 and 1.0 < v_buckle < 1000.0
    voltages = np.linspace(0, 3 * v_buckle, 30001)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for pressure in (0.0, 1e-9, 1e-3):
            d0 = apex_ritz_maxwell_m(WORKED, pressure, voltages)  # the root itself (all wrinkled)
            assert np.all(np.isfinite(d0)) and np.all(d0 >= 0)
            assert np.all(np.diff(d0) >= -1e-18)  # never decreases with voltage
            # continuity: no jump larger than the sqrt-onset allows on this grid
            assert np.max(np.diff(d0)) < 0.02 * d0[-1]
            below = voltages < 0.999 * v_buckle
            if pressure == 0.0:
                assert np.all(d0[below] == 0.0) and d0[-1] > 0
    linear_above, _ = cubic_coefficients(WORKED, 0.0, 1.001 * v_buckle)
    assert linear_above < 0


def test_vectorised_result_equals_the_scalar_loop():
    rng = np.random.default_rng(3)
    pressures = np.concatenate([[0.0, 0.0, 1e-6], rng.uniform(0, 3000, 40)])
    voltages = np.concatenate([[0.0, 3000.0, 50.0], rng.uniform(0, 4000, 40)])
    for model in ("paper", "ritz-maxwell"):
        whole = predict(WORKED, pressures, voltages, model=model)
        for i, (p, v) in enumerate(zip(pressures, voltages)):
            one = predict(WORKED, float(p), float(v), model=model)
            assert one.apex_deflection_m == pytest.approx(whole.apex_deflection_m[i], rel=1e-12, abs=1e-18)
            assert one.pole_thickness_strain == pytest.approx(whole.pole_thickness_strain[i], rel=1e-12, abs=1e-18)
            assert one.field_true_v_per_m == pytest.approx(whole.field_true_v_per_m[i], rel=1e-12)
            assert one.status == whole.status[i]


def test_pole_stretch_matches_the_profile_slope_at_the_pole():
    points = 4001
    result = predict(WORKED, WORKED_PRESSURE_PA, 3000.0, model="ritz-maxwell", profile_points=points)
    undeformed_step = WORKED.radius_m / (points - 1)
    radial_stretch = (result.radius_m[1] - result.radius_m[0]) / undeformed_step
    hoop_stretch = result.radius_m[1] / undeformed_step
    assert radial_stretch == pytest.approx(result.pole_stretch, rel=1e-3)
    assert hoop_stretch == pytest.approx(result.pole_stretch, rel=1e-3)
    assert result.pole_thickness_strain == pytest.approx(1 - 1 / result.pole_stretch**2)
    assert result.field_true_v_per_m == pytest.approx(3000.0 * result.pole_stretch**2 / WORKED.thickness_m)
    assert result.field_nominal_v_per_m == pytest.approx(3000.0 / WORKED.thickness_m)


def test_profile_runs_from_apex_at_the_pole_to_zero_at_the_clamp():
    result = predict(WORKED, WORKED_PRESSURE_PA, 0.0, model="paper", profile_points=101)
    assert result.deflection_m[0] == result.apex_deflection_m
    assert result.deflection_m[-1] == 0.0
    assert result.radius_m[-1] == pytest.approx(WORKED.radius_m, rel=1e-15)
    assert np.all(np.diff(result.radius_m) > 0) and np.all(np.diff(result.deflection_m) < 0)


def test_voltage_raises_the_ritz_maxwell_dome_and_paper_refuses_the_voltage():
    at_0 = predict(WORKED, WORKED_PRESSURE_PA, 0.0, model="ritz-maxwell")
    at_3kv = predict(WORKED, WORKED_PRESSURE_PA, 3000.0, model="ritz-maxwell")
    assert at_3kv.apex_deflection_m > at_0.apex_deflection_m
    paper = predict(WORKED, WORKED_PRESSURE_PA, 3000.0, model="paper")
    assert paper.status == OUTSIDE_VALIDITY
    assert any("Eqs. 24-28" in w for w in paper.warnings)
    assert paper.apex_deflection_m == predict(WORKED, WORKED_PRESSURE_PA, model="paper").apex_deflection_m
    assert paper.extra["apex_deflection_eq21_m"] == pytest.approx(at_0.apex_deflection_m, rel=1e-14)


def test_strain_threshold_is_where_neo_hookean_stress_falls_20_percent_below_hooke():
    stretch = 1.0 + MAX_POLE_STRAIN
    neo_hookean = stretch**2 - stretch**-4  # equibiaxial Cauchy stress / mu
    hooke = 6.0 * (stretch - 1.0)  # E / (1 - nu) * strain with E = 3 mu, nu = 1/2
    assert neo_hookean / hooke == pytest.approx(0.80, abs=0.005)


def test_validity_flags_for_large_strain_small_deflection_and_the_unloaded_state():
    c = ritz_coefficients(0.5)
    # pressure at which the pole strain reaches the limit (from Eq. 22 with t -> 0 inverted)
    y_limit = math.sqrt(MAX_POLE_STRAIN / c.kappa0)
    p_limit = (y_limit / c.eq22) ** 3 * WORKED.youngs_modulus_pa * WORKED.thickness_m / WORKED.radius_m
    strained = predict(WORKED, 1.05 * p_limit, model="ritz-maxwell")
    assert strained.status == OUTSIDE_VALIDITY and "strain" in strained.warnings[0]
    assert predict(WORKED, 0.95 * p_limit, model="ritz-maxwell").status == OK
    thin = predict(WORKED, 1e-4, model="ritz-maxwell")
    assert thin.apex_deflection_m < MIN_APEX_TO_THICKNESS * WORKED.thickness_m
    assert thin.status == BENDING_DOMINATED and "bending" in thin.warnings[0]
    flat = predict(WORKED, 0.0, 0.0, model="ritz-maxwell")
    assert flat.apex_deflection_m == 0.0 and flat.status == OK and flat.pole_thickness_strain == 0.0


@pytest.mark.parametrize(
    ("pressure", "voltage", "name"),
    [(1e300, 0.0, "pressure_pa"), (0.0, 1e200, "voltage_v"), ([1.0, 1e250], 0.0, "pressure_pa")],
)
def test_absurd_loads_are_refused_by_name(pressure, voltage, name):
    for model in ("paper", "ritz-maxwell"):
        with pytest.raises(ModelInputError, match=name):
            predict(WORKED, pressure, voltage, model=model)


def test_tiny_loads_give_finite_values_and_an_explicit_status():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for model in ("paper", "ritz-maxwell"):
            result = predict(WORKED, np.array([5e-324, 1e-300, 1e-30]), np.array([1e-300, 0.0, 1e-3]), model=model)
            assert np.all(np.isfinite(result.apex_deflection_m)) and np.all(result.apex_deflection_m >= 0)
            # far below d0 = 2 t: bending, or outranked by a voltage the model cannot take
            assert np.all(result.status != OK) and BENDING_DOMINATED in result.status
