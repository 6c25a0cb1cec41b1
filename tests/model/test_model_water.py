"""The water column inside the dome: full solve, fast path, limits, selection, calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3
from dea_bench.core.errors import ModelInputError
from dea_bench.model import Membrane, calibrate_modulus, predict, stability
from dea_bench.model import neo_hookean as nh
from dea_bench.model.fast import ERROR_BOUND
from dea_bench.model.groups import group_scales, groups, water_group
from dea_bench.model.lookup import load_table
from dea_bench.model.neo_hookean import RTOL
from dea_bench.model.water import evaluate_water_scalar, water_limit
from membrane_energy import Disc, apex_extrapolated_m

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
RHO_G = WATER_DENSITY_KG_M3 * STANDARD_GRAVITY_M_S2


@pytest.fixture(scope="module")
def wet_states() -> dict[float, float]:
    """The full solve with the column at 1.37 kPa, apex / a, by voltage."""
    water = water_group(PAPER)
    out = {}
    for voltage in (0.0, 3000.0):
        pressure, phi2 = (float(g) for g in groups(PAPER, 1370.0, voltage))
        eq = stability.equilibrium(pressure, phi2, water=water)
        assert eq.status == "ok"
        out[voltage] = eq.state.apex
    return out


def test_the_group_is_rho_g_a2_over_mu_h() -> None:
    assert water_group(PAPER) == pytest.approx(RHO_G * 0.016**2 / (0.8e6 / 3 * 100e-6), rel=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("voltage", [0.0, 3000.0])
def test_full_solve_with_the_column_is_the_energy_minimum_with_the_waters_potential(
    wet_states: dict[float, float], voltage: float
) -> None:
    # independent: minimise membrane + electric energy - p Vol + rho g int z dV (membrane_energy)
    reference = apex_extrapolated_m(Disc(0.016, 100e-6, 0.8e6), 1370.0, voltage, 0.008, rho_g=RHO_G)
    assert wet_states[voltage] * 0.016 == pytest.approx(reference, rel=2e-5)
    dry = apex_extrapolated_m(Disc(0.016, 100e-6, 0.8e6), 1370.0, voltage, 0.008)
    assert reference < dry * 0.985  # ~80 Pa less at the apex: ~2.5 % lower (not a null test)


@pytest.mark.parametrize("voltage", [0.0, 3000.0])
def test_fast_path_with_the_column_is_within_its_bound(wet_states: dict[float, float], voltage: float) -> None:
    fast = predict(PAPER, 1370.0, voltage, water_column=True)
    assert fast.status == "ok" and fast.model == "neo-hookean"
    assert fast.apex_deflection_m / 0.016 == pytest.approx(wet_states[voltage], rel=ERROR_BOUND)


@pytest.mark.parametrize(
    ("pressure", "phi2", "water"), [(0.3, 0.05, 0.094), (1.5, 0.0, 0.2)]
)  # more states, and the fold band, in `dea-bench benchmark fidelity`
@pytest.mark.slow
def test_fast_path_across_the_domain(pressure: float, phi2: float, water: float) -> None:
    eq = stability.equilibrium(pressure, phi2, water=water)
    apex, _, status, _, _, beta = evaluate_water_scalar(load_table(), pressure, phi2, water)
    assert eq.status == status == "ok" and 0.0 < beta < 0.3
    assert apex == pytest.approx(eq.state.apex, rel=ERROR_BOUND)


def test_the_column_raises_the_limit_pressure_and_the_snap_through_voltage() -> None:
    water = water_group(PAPER)
    table = load_table()
    for phi2 in (0.0, 0.1):
        full = stability.limit_pressure_group(phi2, RTOL, water)
        assert full > stability.limit_pressure_group(phi2)  # the column helps hold the dome
        assert water_limit(table, phi2, water) == pytest.approx(full, rel=1e-4)
    wet = predict(PAPER, 1370.0, 0.0, water_column=True)
    dry = predict(PAPER, 1370.0, 0.0)
    assert wet.snap_through_voltage_v > dry.snap_through_voltage_v
    assert wet.limit_pressure_pa > dry.limit_pressure_pa
    # the fold and the limit-pressure curve are one curve, with the column too
    p_back = water_limit(table, float(groups(PAPER, 0.0, wet.snap_through_voltage_v)[1]), water)
    assert p_back == pytest.approx(float(groups(PAPER, 1370.0, 0.0)[0]), rel=1e-9)


def test_auto_includes_the_column_only_when_its_effect_exceeds_the_tolerance() -> None:
    included = predict(PAPER, 1370.0, 0.0, model="auto", tolerance=0.01, water_column=True)
    assert "included" in included.reason and included.model == "neo-hookean"
    wet = predict(PAPER, 1370.0, 0.0, water_column=True)
    assert included.apex_deflection_m == wet.apex_deflection_m
    left_out = predict(PAPER, 1370.0, 0.0, model="auto", tolerance=0.05, water_column=True)
    assert "left out" in left_out.reason
    effect = predict(PAPER, 1370.0, 0.0).apex_deflection_m / wet.apex_deflection_m - 1.0
    assert f"{effect:.3%}" in left_out.reason


def test_linear_models_refuse_the_column() -> None:
    for model in ("paper", "ritz-maxwell", "hencky"):
        with pytest.raises(ModelInputError, match="water column"):
            predict(PAPER, 1370.0, 0.0, model=model, water_column=True)


def test_calibration_with_the_column_recovers_the_modulus() -> None:
    truth = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.7e6)
    measured = predict(truth, 1370.0, 0.0, water_column=True).apex_deflection_m
    fit = calibrate_modulus(PAPER, 1370.0, 0.0, measured, water_column=True)
    assert fit.modulus_pa == pytest.approx(0.7e6, rel=1e-7) and fit.water_column
    assert fit.predict(1370.0, 0.0).apex_deflection_m == pytest.approx(measured, rel=1e-9)


def test_arrays_with_the_column_mix_statuses() -> None:
    r = predict(PAPER, np.array([1370.0, 1370.0, 0.0]), np.array([0.0, 9000.0, 0.0]), water_column=True)
    assert list(r.status) == ["ok", "beyond_snap_through", "ok"]
    assert math.isnan(r.apex_deflection_m[1]) and r.apex_deflection_m[2] == 0.0


@pytest.mark.parametrize("voltage_v", [0.0, 2500.0])
def test_the_secant_finds_the_same_pole_pressure_as_the_bracket_in_fewer_integrations(
    voltage_v: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The column's pole pressure: secant steps from the quarter-depth guess, else Brent's
    method in a bracket; both must land on one state, the secant with fewer integrations."""
    from dea_bench.model import neo_hookean as nh

    membrane = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    pressure, phi2 = (float(g) for g in groups(membrane, 1370.0, voltage_v))
    l0 = 1.25
    calls = []
    frame = nh._integrate_frame
    monkeypatch.setattr(nh, "_integrate_frame", lambda *a, **k: calls.append(1) or frame(*a, **k))

    def solve() -> tuple[object, int]:
        nh._WATER_RATIO.clear()  # no warm start from the other solve
        nh._WATER_SLOPE.clear()
        calls.clear()
        return nh.integrate_branch(l0, phi2, water=water_group(membrane)), len(calls)

    secant, secant_calls = solve()
    monkeypatch.setattr(nh, "_water_secant", lambda *args: None)
    bracketed, bracket_calls = solve()
    assert secant is not None and bracketed is not None
    assert secant.pole_pressure == pytest.approx(bracketed.pole_pressure, rel=1e-11)
    assert secant.apex == pytest.approx(bracketed.apex, rel=1e-10)
    assert secant_calls < bracket_calls


def test_a_warm_slope_makes_the_first_secant_step_newtons_and_lands_on_the_same_state(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Along a search the residual's slope in ln P_pole changes little: the last solve's makes
    the first step Newton's, one integration fewer, the same pole pressure to its tolerance."""
    from dea_bench.model import neo_hookean as nh

    membrane = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    pressure, phi2 = (float(g) for g in groups(membrane, 1370.0, 2000.0))
    water = water_group(membrane)
    calls = []
    frame = nh._integrate_frame
    monkeypatch.setattr(nh, "_integrate_frame", lambda *a, **k: calls.append(1) or frame(*a, **k))
    monkeypatch.setattr(nh, "_WATER_RATIO", {})
    monkeypatch.setattr(nh, "_WATER_SLOPE", {})
    nh.integrate_branch(1.25, phi2, water=water)  # a neighbour's solve: the warm ratio and slope
    ratio = dict(nh._WATER_RATIO)
    assert nh._WATER_SLOPE

    def solve(slope: bool) -> tuple[object, int]:
        nh._WATER_RATIO.clear()
        nh._WATER_RATIO.update(ratio)
        if not slope:
            nh._WATER_SLOPE.clear()
        calls.clear()
        return nh.integrate_branch(1.2501, phi2, water=water), len(calls)

    warm, warm_calls = solve(slope=True)
    cold, cold_calls = solve(slope=False)
    assert warm is not None and cold is not None
    assert warm.pole_pressure == pytest.approx(cold.pole_pressure, rel=1e-12)
    assert warm_calls < cold_calls


def test_the_effective_pressure_by_secant_steps_is_the_bracketed_root(monkeypatch: pytest.MonkeyPatch) -> None:
    """Over the table's domain, up to the fold where the fixed-point map barely contracts,
    the secant steps land on the bracketed root's P_eff (the same equation, two methods)."""
    from dea_bench.model import water

    table = load_table()
    cases = [
        (fraction * water.water_limit(table, phi2, g), phi2, g)
        for fraction in (0.2, 0.5, 0.8, 0.95, 0.995)  # of the limit pressure: up to the fold
        for phi2 in (0.0, 0.3, 0.6)
        for g in (0.03, 0.094, 0.23)
        if water.water_limit(table, phi2, g) > 0.0
    ]
    assert len(cases) >= 30
    secant = [water.effective_pressure(table, *case) for case in cases]
    monkeypatch.setattr(water, "_SECANT_STEPS", 0)  # straight to the bracketed root
    bracketed = [water.effective_pressure(table, *case) for case in cases]
    for case, (p_secant, beta_secant), (p_root, beta_root) in zip(cases, secant, bracketed):
        assert p_secant == pytest.approx(p_root, rel=1e-11, abs=1e-14), case
        assert beta_secant == pytest.approx(beta_root, rel=1e-9, abs=1e-14), case


@pytest.mark.parametrize("voltage_v", [0.0, 3000.0])
def test_the_state_at_a_given_pole_pressure_is_the_pole_search_s_state(voltage_v: float) -> None:
    """`water_state_at_pole` solves the other way round from `integrate_branch(water=...)`: the
    pole stretch for a pole pressure. Given the pole pressure of a state, it finds that state's
    stretch from a start 1e-3 off, within its accepted mismatch; with no steps it gives None."""
    from dea_bench.model import neo_hookean as nh

    pressure, phi2 = (float(g) for g in groups(PAPER, 1370.0, voltage_v))
    water = water_group(PAPER)
    state = nh.integrate_branch(1.25, phi2, water=water, rtol=1e-10)
    assert state is not None
    table = load_table()
    step = 1e-4 * state.pole_pressure
    slope = (
        table.evaluate_scalar(state.pole_pressure + step, phi2)[1]
        - table.evaluate_scalar(state.pole_pressure - step, phi2)[1]
    ) / (2 * step)
    found = nh.water_state_at_pole(
        1.25 * (1 + 1e-3), phi2, water, state.pole_pressure, slope, rtol=1e-10, mismatch=1e-8
    )
    assert found is not None and found.solution is not None
    assert found.l0 == pytest.approx(1.25, rel=1e-7)
    assert found.pressure == pytest.approx(state.pressure, rel=1e-7)  # the clamp-plane pressure
    assert found.apex == pytest.approx(state.apex, rel=1e-6)
    assert (
        nh.water_state_at_pole(1.25, phi2, water, state.pole_pressure, slope, rtol=1e-10, mismatch=1e-8, max_steps=0)
        is None
    )


def test_a_pole_pressure_whose_column_crushes_the_meridian_is_no_state_not_an_error() -> None:
    """A bracket's trial pole pressure far below the root (tiny P: the frame's depth group
    G / P_pole^2 is ~1e13) drives a stretch through zero: no state, where math.log1p raised
    ValueError out of the plant's profile (a = 16 mm dome at 150 Pa with the column)."""
    state = nh._integrate_frame(1.0000846744810148, 2.032e-4, 2.7e13, nh.RTOL, nh.START_FRACTION, False, False)
    assert state is None


def test_a_voltage_sweep_with_the_column_searches_its_fold_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """V_c depends on the pressure alone: a sweep at one pressure is one fold search (a
    report's 80-point curve: 80 before), its states each element's own to the last bit."""
    from dea_bench.model import water

    voltages = np.linspace(0.0, 3000.0, 80)
    pressures = np.array([1370.0] * 40 + [1170.0] * 40)
    searched: list[float] = []
    search = water.water_fold
    monkeypatch.setattr(water, "water_fold", lambda *args: searched.append(args[1]) or search(*args))
    sweep = predict(PAPER, pressures, voltages, model="neo-hookean", water_column=True)
    assert len(searched) == 2  # one a pressure
    table, g = load_table(), water_group(PAPER)
    scale_phi2 = group_scales(PAPER)[1]
    for k in (0, 39, 40, 79):
        pressure, phi2 = (float(x) for x in groups(PAPER, pressures[k], voltages[k]))
        apex, _, status, fold, _, _ = evaluate_water_scalar(table, pressure, phi2, g)  # fold searched
        assert sweep.apex_deflection_m[k] == apex * PAPER.radius_m and sweep.status[k] == status
        assert sweep.snap_through_voltage_v[k] == math.sqrt(fold / scale_phi2)
