"""The full neo-Hookean solve: series start, convergence, energy balance, limits, hard inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.model import full, stability
from dea_bench.model import neo_hookean as nh
from dea_bench.model.groups import groups
from dea_bench.model.hencky import hencky_coefficient, voltage_table
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import BENDING_DOMINATED, BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, OK, WRINKLED

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)


@pytest.mark.parametrize("l0, phi2", [(1.003, 0.0), (1.2, 0.0), (1.25, 0.1), (1.9, 0.05)])
def test_results_do_not_depend_on_the_series_start(l0: float, phi2: float) -> None:
    near = nh.integrate_branch(l0, phi2, start_fraction=1e-5)
    far = nh.integrate_branch(l0, phi2, start_fraction=1e-3)
    assert near is not None and far is not None
    assert far.pressure == pytest.approx(near.pressure, rel=1e-8)
    assert far.apex == pytest.approx(near.apex, rel=1e-8)


def test_series_start_satisfies_the_equations_to_second_order() -> None:
    # the residual of r' = l1 cos psi at the start point shrinks like R^3 (terms kept to R^2)
    l0, phi2 = 1.15, 0.08
    errors = []
    for radius in (1e-2, 5e-3):
        l1, l2, psi, _ = nh.series_start(l0, phi2, radius)
        h = radius * 1e-3
        l2_next = nh.series_start(l0, phi2, radius + h)[1]
        r_dot = ((radius + h) * l2_next - radius * l2) / h
        errors.append(abs(r_dot - l1 * math.cos(psi)))
    assert errors[1] < errors[0] / 4.0


def test_solution_converges_as_the_tolerance_tightens() -> None:
    reference = nh.integrate_branch(1.4, 0.1, rtol=1e-12)
    gaps = []
    for rtol in (1e-6, 1e-8, 1e-10):
        state = nh.integrate_branch(1.4, 0.1, rtol=rtol)
        gaps.append(abs(state.apex - reference.apex) + abs(state.pressure - reference.pressure))
    assert gaps[0] < 1e-5
    assert gaps[2] < gaps[0] and gaps[2] < 1e-9
    loose, tight = stability.limit_point(0.1, 1e-8), stability.limit_point(0.1)
    assert loose.pressure == pytest.approx(tight.pressure, rel=1e-7)


@pytest.mark.parametrize("phi2", [0.0, 0.12])
def test_energy_balance_free_energy_changes_by_p_dvolume(phi2: float) -> None:
    """Along the branch of equilibria dG/dl0 = P dVol/dl0, G including -Phi^2/2 (l1 l2)^2."""
    l0, h = 1.3, 1e-4
    plus = nh.integrate_branch(l0 + h, phi2, quadrature=True)
    minus = nh.integrate_branch(l0 - h, phi2, quadrature=True)
    mid = nh.integrate_branch(l0, phi2, quadrature=True)
    d_energy = (plus.energy - minus.energy) / (2 * h)
    d_volume = (plus.volume - minus.volume) / (2 * h)
    assert d_energy == pytest.approx(mid.pressure * d_volume, rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("m_group", [0.0, 0.2])
def test_small_strain_limit_is_hencky_at_nu_half(m_group: float) -> None:
    """As P -> 0 (E = 3 mu, nu = 1/2) d0/a -> K(m) (P/3)^(1/3); the gap shrinks like P^(2/3)."""
    table = voltage_table(0.5)
    gaps = []
    for pressure in (1e-3, 1e-5):
        q = pressure / 3.0  # p a / (E t) with E = 3 mu
        phi2 = 3.0 * m_group * q ** (2.0 / 3.0)  # Hencky's eps V^2/(E t^2) = Phi^2 / 3
        eq = stability.equilibrium(pressure, phi2)
        assert eq.status == OK
        k = float(table.evaluate(np.array([m_group]))[1][0]) if m_group else hencky_coefficient(0.5)
        gaps.append(abs(eq.state.apex / (k * q ** (1.0 / 3.0)) - 1.0))
    assert gaps[1] < 2e-3
    assert gaps[1] < gaps[0] / 10.0  # (1e-5/1e-3)^(2/3) = 0.046


def test_deflection_rises_with_pressure_and_voltage_below_the_fold() -> None:
    volts = np.array([0.0, 1500.0, 3000.0, 4500.0])
    by_voltage = full.predict_neo_hookean(PAPER, np.full(4, 1370.0), volts)
    assert np.all(by_voltage.status == OK)
    assert np.all(np.diff(by_voltage.apex_deflection_m) > 0)
    assert np.all(np.diff(by_voltage.pole_stretch) > 0)
    # at V = 0 the state needs no fold; P(l0) rising on the stable branch is monotonic d0(p)
    by_pressure = [stability.unloaded_stretch(p) for p in (0.2, 0.5, 0.8)]
    assert np.all(np.diff(by_pressure) > 0)
    apexes = [nh.integrate_branch(l0, 0.0).apex for l0 in by_pressure]
    assert np.all(np.diff(apexes) > 0)


def test_prediction_fields_are_consistent() -> None:
    r = full.predict_neo_hookean(PAPER, np.array([1370.0]), np.array([3000.0]), profile_points=41)
    l0 = float(r.pole_stretch[0])
    assert r.status[0] == OK
    assert r.pole_thickness_strain[0] == pytest.approx(1.0 - 1.0 / l0**2)
    assert r.field_true_v_per_m[0] == pytest.approx(3000.0 * l0**2 / PAPER.thickness_m)
    assert r.field_nominal_v_per_m[0] == pytest.approx(3000.0 / PAPER.thickness_m)
    # profile: apex at the pole, zero and r = a at the clamp, falling monotonically
    assert r.deflection_m[0] == pytest.approx(r.apex_deflection_m[0], rel=1e-9)
    assert r.deflection_m[-1] == 0.0
    assert r.radius_m[-1] == pytest.approx(PAPER.radius_m, rel=1e-9)
    assert np.all(np.diff(r.deflection_m) < 0)
    assert r.extra["pole_tension_n_per_m"][0] > 0 and r.extra["hoop_tension_clamp_n_per_m"][0] > 0
    assert 0 < r.snap_through_voltage_v[0] and 1370.0 < r.limit_pressure_pa[0]


def test_zero_pressure_is_flat_and_wrinkled_with_voltage() -> None:
    r = full.predict_neo_hookean(PAPER, np.zeros(2), np.array([0.0, 500.0]))
    assert list(r.status) == [OK, WRINKLED]
    assert np.all(r.apex_deflection_m == 0.0)
    assert np.all(r.pole_stretch == 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("radius_m, thickness_m", [(1e-6, 1e-9), (1e3, 1.0), (0.016, 100e-6)])
def test_extreme_sizes_scale_through_the_groups(radius_m: float, thickness_m: float) -> None:
    """Same groups, any size: the apex scales with a, no overflow or NaN."""
    m = Membrane(radius_m=radius_m, thickness_m=thickness_m, youngs_modulus_pa=0.8e6)
    pressure = 1370.0 * (0.016 / 100e-6) / (radius_m / thickness_m)
    voltage = 2000.0 * thickness_m / 100e-6
    r = full.predict_neo_hookean(m, np.array([pressure]), np.array([voltage]))
    ref = full.predict_neo_hookean(PAPER, np.array([1370.0]), np.array([2000.0]))
    assert r.status[0] == OK
    assert r.apex_deflection_m[0] / radius_m == pytest.approx(ref.apex_deflection_m[0] / 0.016, rel=1e-9)


def test_tiny_pressure_group_has_a_finite_answer() -> None:
    m = Membrane(radius_m=1e-4, thickness_m=1e-2, youngs_modulus_pa=1e9)
    r = full.predict_neo_hookean(m, np.array([1e-3]), np.array([0.0]))
    p, _ = groups(m, 1e-3, 0.0)
    assert r.status[0] == BENDING_DOMINATED  # d0 ~ 1e-9 t: a membrane answer, flagged
    expected = hencky_coefficient(0.5) * (float(p) / 3) ** (1 / 3)
    assert r.apex_deflection_m[0] / 1e-4 == pytest.approx(expected, rel=1e-3)


def test_mixed_array_has_per_element_status_and_nan_only_where_not_ok() -> None:
    p_lim = stability.unloaded_limit().pressure / float(groups(PAPER, 1.0, 0.0)[0])
    pressures = np.array([1370.0, 1.01 * p_lim, 1370.0, 20.0])
    volts = np.array([2000.0, 0.0, 6000.0, 2000.0])
    r = full.predict_neo_hookean(PAPER, pressures, volts)
    assert list(r.status) == [OK, BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, WRINKLED]
    assert np.isfinite(r.apex_deflection_m[[0, 3]]).all()
    assert np.isnan(r.apex_deflection_m[[1, 2]]).all()
    assert math.isnan(r.snap_through_voltage_v[1])  # no fold above p_lim(0)
    assert r.snap_through_voltage_v[2] < 6000.0
    assert len(r.warnings) == 3
