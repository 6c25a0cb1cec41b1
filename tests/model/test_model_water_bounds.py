"""The water column's fast path says ok only where it is within its bound: the band past the
dry fold, next to the column's limit pressure, past its range in beta (model/water.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from dea_bench.model import CalibrationError, Membrane, calibrate_modulus, predict, stability
from dea_bench.model.fast import ERROR_BOUND
from dea_bench.model.groups import group_scales, groups, water_group
from dea_bench.model.lookup import load_table
from dea_bench.model.neo_hookean import RTOL
from dea_bench.model.result import OK, OUTSIDE_VALIDITY, Prediction
from dea_bench.model.water import LIMIT_MARGIN_PER_BETA, effective_pressure, evaluate_water_scalar, water_limit

THIN = Membrane(radius_m=0.016, thickness_m=50e-6, youngs_modulus_pa=0.8e6)  # G = 0.19
THINNER = replace(THIN, thickness_m=25e-6)  # G = 0.38


def test_a_state_past_the_dry_fold_at_the_effective_pressure_is_not_ok() -> None:
    """a = 16 mm, t = 50 um, 405 Pa, 3 kV: the column holds a state the dry map cannot reach
    (the full solve finds it wrinkled); the fast path used to call it ok, the dry fold's apex."""
    pressure, phi2 = (float(g) for g in groups(THIN, 405.0, 3000.0))
    table = load_table()
    p_eff, _ = effective_pressure(table, pressure, phi2, water_group(THIN))
    assert table.evaluate_scalar(p_eff, phi2)[2] == "beyond_snap_through"  # the band
    assert pressure < water_limit(table, phi2, water_group(THIN))  # but below the column's limit
    r = predict(THIN, 405.0, 3000.0, water_column=True)
    assert r.status == OUTSIDE_VALIDITY and math.isfinite(r.apex_deflection_m)
    assert "neo-hookean-full" in r.warnings[0]


def test_next_to_the_columns_limit_pressure_the_fast_path_is_outside_validity() -> None:
    """t = 50 um, 0 V: 1.68 kPa is 99.4 % of the limit pressure with the column, where the map
    was 2.4 % low; the fast path answers ok only below (1 - beta) P_lim,water."""
    limit_pa = predict(THIN, 1000.0, 0.0, water_column=True).limit_pressure_pa
    near = predict(THIN, 1680.0, 0.0, water_column=True)
    assert 1680.0 / limit_pa > 0.99 and near.status == OUTSIDE_VALIDITY
    assert "of the limit pressure with the water column" in near.warnings[0]
    beta = near.extra["water_column_drop"]  # ~0.1
    assert predict(THIN, (1.0 - LIMIT_MARGIN_PER_BETA * beta - 0.01) * limit_pa, 0.0, water_column=True).status == OK


def test_past_the_range_of_the_columns_fit_the_fast_path_is_outside_validity() -> None:
    """kappa is fitted at beta = 0.02 and 0.2 and used up to BETA_MAX = 0.3 (docs/model-large.md):
    at 0.3-0.4 (t = 25 um, a tenth of the limit pressure) the state is taut and not ok."""
    limit_pa = predict(THINNER, 100.0, 0.0, water_column=True).limit_pressure_pa
    wide = predict(THINNER, 0.1 * limit_pa, 0.0, water_column=True)
    assert 0.3 < wide.extra["water_column_drop"] < 0.45 and wide.status == OUTSIDE_VALIDITY
    assert "beyond the fast path's range (30%)" in wide.warnings[0]
    assert predict(THINNER, 0.3 * limit_pa, 0.0, water_column=True).extra["water_column_drop"] < 0.3


@pytest.mark.parametrize(("membrane", "phi2"), [(THIN, 0.0), (THIN, 0.2), (THINNER, 0.1)])
def test_at_the_edge_of_the_ok_domain_the_fast_path_is_within_its_bound(membrane: Membrane, phi2: float) -> None:
    """Just inside (1 - beta) P_lim,water, where the error grows fastest, against the full solve."""
    water = water_group(membrane)
    table = load_table()
    limit = water_limit(table, phi2, water)
    pressure = limit
    for _ in range(4):  # P = (1 - beta(P)) P_lim, beta taken at P: a short fixed point
        pressure = (1.0 - LIMIT_MARGIN_PER_BETA * effective_pressure(table, pressure, phi2, water)[1]) * limit
    pressure *= 0.999
    apex, _, status, _, _, _ = evaluate_water_scalar(table, pressure, phi2, water, with_fold=False)
    assert status == OK
    eq = stability.equilibrium(pressure, phi2, water=water)
    assert eq.status == OK and eq.state is not None
    assert apex == pytest.approx(eq.state.apex, rel=ERROR_BOUND)


def test_auto_with_a_tolerance_leaves_the_table_where_it_is_outside_validity(monkeypatch: pytest.MonkeyPatch) -> None:
    """The table's bound is not met there: auto hands those loads to the full solve."""
    from dea_bench.model import full

    calls = []

    def stub(membrane: Membrane, pressure_pa: object, voltage_v: object, **options: object) -> Prediction:
        calls.append(options)
        return predict(membrane, 1000.0, 0.0, water_column=True)  # a stand-in: the full solve takes a minute

    monkeypatch.setattr(full, "predict_neo_hookean", stub)
    r = predict(THIN, 1680.0, 0.0, model="auto", tolerance=0.01, water_column=True)
    assert r.model == "neo-hookean-full" and calls == [{"profile_points": 0, "water_column": True}]
    assert "outside its validity at 1 of 1 points" in r.reason
    kept = predict(THIN, 1000.0, 0.0, model="auto", tolerance=0.01, water_column=True)
    assert kept.model == "neo-hookean" and not calls[1:]


def test_calibration_with_the_column_refuses_an_apex_next_to_its_limit_pressure() -> None:
    """The soft end of the branch with the column is where the fast path stops being ok."""
    fit = calibrate_modulus(
        THIN, 1000.0, 0.0, predict(THIN, 1000.0, 0.0, water_column=True).apex_deflection_m, water_column=True
    )
    assert fit.modulus_pa == pytest.approx(THIN.youngs_modulus_pa, rel=1e-7)
    with pytest.raises(CalibrationError, match=r"\(outside_validity below it\)"):
        calibrate_modulus(THIN, 1000.0, 0.0, 1.001 * fit.max_apex_m, water_column=True)


def test_the_limit_with_the_column_is_the_full_solve_s_for_a_thin_membrane() -> None:
    """t = 50 um (G = 0.19), 0 V: the column's limit pressure from the table against the full solve."""
    water = water_group(THIN)
    full = stability.limit_pressure_group(0.0, RTOL, water)
    assert water_limit(load_table(), 0.0, water) == pytest.approx(full, rel=1e-4)
    scale_p, _ = group_scales(THIN)
    assert predict(THIN, 1000.0, 0.0, water_column=True).limit_pressure_pa == pytest.approx(full / scale_p, rel=1e-4)


def test_a_head_too_low_for_any_valid_membrane_state_is_refused_at_once() -> None:
    """1 Pa holds at most 0.10 mm of water over the clamp plane (the apex pressure p - rho g d0 must
    stay positive), below the bending bound 4.28 t = 0.43 mm: the full solve used to search the
    wrinkling boundary through nearly slack states for ~1 min and fail (math domain error)."""
    import time

    paper = replace(THIN, thickness_m=100e-6)
    start = time.perf_counter()
    r = predict(paper, [1.0, 0.5], 3000.0, model="neo-hookean-full", water_column=True)
    assert time.perf_counter() - start < 1.0
    assert list(r.status) == [OUTSIDE_VALIDITY] * 2
    assert "at most p/(rho g) = 0.102 mm high" in r.warnings[0] and "0.428 mm" in r.warnings[0]


def test_a_pole_pressure_without_a_bracket_is_no_state_not_an_exception() -> None:
    """A large column (t = 10 um, E = 0.1 MPa: G = 7.5) can leave no clamp at R = a even at the
    dry pressure; the bracket used to go to Brent's method anyway ("f(a) and f(b) must have
    different signs")."""
    from dea_bench.model.neo_hookean import _water_bracketed

    assert _water_bracketed(lambda pole: 0.5, 0.9, 1.0, 1e-10) is None


def test_a_column_far_beyond_the_measured_ones_is_refused_by_the_full_solve() -> None:
    """t = 10 um, E = 0.1 MPa: G = 7.5, where the solve failed after ~1 min ("f(a) and f(b)
    must have different signs", then a math domain error)."""
    large = Membrane(radius_m=0.016, thickness_m=10e-6, youngs_modulus_pa=0.1e6)
    assert water_group(large) > 7.0
    r = predict(large, [20.0, 0.0], 0.0, model="neo-hookean-full", water_column=True)
    # even unloaded: its V_c and p_lim with this column are not solved (the search took 27 s)
    assert list(r.status) == [OUTSIDE_VALIDITY] * 2 and "G = rho g a^2/(mu H) = 7.52" in r.warnings[0]


def test_the_limit_with_the_column_near_the_top_voltage_is_the_full_solve_s() -> None:
    """Phi^2 = 0.44, t = 200 um: the dry limit apex d_lim changes fast there, and the 10 nodes it
    was stored on put the column's limit pressure 2.3e-3 high (16 nodes: 2e-5)."""
    water = water_group(replace(THIN, thickness_m=200e-6))
    full = stability.limit_pressure_group(0.44, RTOL, water)
    assert water_limit(load_table(), 0.44, water) == pytest.approx(full, rel=2e-4)


def test_a_limit_pressure_beyond_the_column_fit_s_range_says_so() -> None:
    """kappa_lim is fitted at beta = 0.02 and 0.2: where the drop at the limit point passes 0.3
    (t = 50 um, Phi^2 = 0.44: 0.7, the limit pressure 0.8 % high) the prediction warns."""
    voltage_v = math.sqrt(0.44 / group_scales(THIN)[1])
    warned = predict(THIN, 50.0, voltage_v, water_column=True)
    assert any("limit pressure with the water column is extrapolated" in w and "70%" in w for w in warned.warnings)
    paper = predict(replace(THIN, thickness_m=100e-6), 1370.0, 3000.0, water_column=True)
    assert paper.status == OK and paper.warnings == ()
