"""The table path against the full solve: stated error bound, statuses, speed-free checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.model import neo_hookean as nh
from dea_bench.model import predict, stability
from dea_bench.model.fast import ERROR_BOUND, group_scales, predict_neo_hookean_fast
from dea_bench.model.lookup import TABLE_PATH, load_table
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import BENDING_DOMINATED, BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, OK, WRINKLED

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
FOLD_BAND = 1e-6  # relative pressure margin to P_lim within which a status may differ
HOOP_BAND = 1e-4  # hoop tension (units mu H) within which ok/wrinkled may differ


def _branch_sample(seed: int) -> np.ndarray:
    """Exact states from the branch: rows (P, Phi^2, d0/a, l0, hoop, P_lim(Phi^2))."""
    rng = np.random.default_rng(seed)
    rows = []
    phi2s = np.concatenate([[0.0], rng.uniform(0.0, 0.3, 7), rng.uniform(0.0, 0.01, 2)])
    for phi2 in phi2s:
        limit = stability.limit_point(float(phi2))
        base = nh.tension_free_stretch(float(phi2))
        # uniform over the branch, plus states crowding the fold (1e-5 .. 1e-2 in l0)
        fractions = np.concatenate([rng.uniform(0.0, 1.0, 7), 1.0 - 10.0 ** rng.uniform(-5, -2, 4)])
        for u in fractions:
            state = nh.integrate_branch(float(base + (limit.l0 - base) * u), float(phi2))
            if state is not None:
                rows.append((state.pressure, phi2, state.apex, state.l0, state.hoop_clamp, limit.pressure))
    return np.array(rows)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [20261214, 5])
def test_error_bound_holds_against_the_full_solve_near_the_fold_included(seed: int) -> None:
    rows = _branch_sample(seed=seed)
    apex, stretch, status, fold, _ = load_table().evaluate(rows[:, 0].copy(), rows[:, 1].copy())
    truth_ok = rows[:, 4] > 0.0
    fast_ok = status == OK
    both = truth_ok & fast_ok
    assert both.sum() > 50
    error = np.abs(apex[both] / rows[both, 2] - 1.0)
    assert error.max() <= ERROR_BOUND
    assert np.abs(stretch[both] - rows[both, 3]).max() <= ERROR_BOUND * 0.1
    # a status differs only within a thin band of a boundary
    differ = truth_ok != fast_ok
    near_fold = (rows[:, 5] - rows[:, 0]) <= FOLD_BAND * rows[:, 5]
    near_wrinkle = np.abs(rows[:, 4]) <= HOOP_BAND
    assert np.all(near_fold[differ] | near_wrinkle[differ])
    # where the truth is wrinkled the fast path never calls it ok (outside the band)
    assert not np.any(fast_ok & (rows[:, 4] < -HOOP_BAND))


def test_no_state_beyond_the_fold_is_reported_ok() -> None:
    phi2 = np.array([0.0, 0.02, 0.1, 0.2, 0.21])
    p_lim = np.array([stability.limit_pressure_group(float(f)) for f in phi2])
    _, _, status, _, limit = load_table().evaluate(p_lim * (1.0 + 1e-5), phi2)
    assert np.all(status != OK)
    assert np.all((status == BEYOND_SNAP_THROUGH) | (status == BEYOND_LIMIT_PRESSURE))
    assert limit == pytest.approx(p_lim, rel=1e-5)


def test_snap_through_voltage_matches_the_full_fold() -> None:
    fast = predict(PAPER, 1370.0, 0.0, model="neo-hookean")
    full = stability.snap_through_voltage(PAPER, 1370.0)
    assert fast.snap_through_voltage_v == pytest.approx(full, rel=1e-6)
    below = predict(PAPER, 1370.0, full * (1 - 1e-3), model="neo-hookean")
    above = predict(PAPER, 1370.0, full * (1 + 1e-3), model="neo-hookean")
    assert below.status == OK and math.isfinite(below.apex_deflection_m)
    assert above.status == BEYOND_SNAP_THROUGH and math.isnan(above.apex_deflection_m)
    assert f"{full:.6g}" in above.warnings[0]


def test_scalar_and_array_calls_agree_and_mix_statuses() -> None:
    scale_p, _ = group_scales(PAPER)
    p_top = load_table().p_top / scale_p
    pressures = np.array([1370.0, 1.001 * p_top, 1370.0, 30.0, 0.0, 0.0])
    volts = np.array([3000.0, 0.0, 7000.0, 3000.0, 0.0, 100.0])
    r = predict(PAPER, pressures, volts, model="neo-hookean")
    assert list(r.status) == [OK, BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, WRINKLED, OK, WRINKLED]
    assert np.isnan(r.apex_deflection_m[[1, 2]]).all() and np.isfinite(r.apex_deflection_m[[0, 3, 4, 5]]).all()
    assert r.apex_deflection_m[4] == 0.0
    one = predict(PAPER, 1370.0, 3000.0, model="neo-hookean")
    assert isinstance(one.apex_deflection_m, float) and one.status == OK
    assert one.apex_deflection_m == r.apex_deflection_m[0]
    assert len(r.warnings) == 3


def test_tiny_and_huge_pressure_groups_stay_finite() -> None:
    for radius_m, thickness_m in ((1e-7, 1.0), (1e4, 1e-9)):
        m = Membrane(radius_m=radius_m, thickness_m=thickness_m, youngs_modulus_pa=1e6)
        r = predict(m, np.array([1e-6, 1.0, 1e6]), 0.0, model="neo-hookean")
        assert all(s in (OK, BEYOND_LIMIT_PRESSURE, BENDING_DOMINATED) for s in r.status)
        assert np.all(np.isfinite(r.apex_deflection_m[r.status != BEYOND_LIMIT_PRESSURE]))


def test_small_pressure_follows_the_small_strain_limit() -> None:
    from dea_bench.model.hencky import hencky_coefficient

    pressure = 1e-7  # below the first table row: the Hencky row governs
    apex, _, status, _, _ = load_table().evaluate(np.array([pressure]), np.array([0.0]))
    assert status[0] == OK
    assert apex[0] == pytest.approx(hencky_coefficient(0.5) * (pressure / 3) ** (1 / 3), rel=1e-4)


def test_profile_is_the_fast_shape_at_the_tables_apex_when_asked() -> None:
    """Against the full solve: tests/model/test_model_shape.py."""
    r = predict(PAPER, 1370.0, 0.0, model="neo-hookean", profile_points=11)
    assert r.deflection_m[0] == pytest.approx(r.apex_deflection_m, rel=1e-12)
    assert r.deflection_m[-1] == 0.0


def test_shipped_table_is_small_and_matches_the_solver() -> None:
    assert TABLE_PATH.stat().st_size < 2_000_000
    with np.load(TABLE_PATH) as data:
        assert float(data["p_top"]) == pytest.approx(stability.unloaded_limit().pressure, rel=1e-10)
        x = float(data["xa_fold"][20])
        p = float(data["p_top"]) - (float(data["p_top"]) - float(data["p_star"])) * x * x
        assert float(data["fold_a_fine"][20]) == pytest.approx(stability.fold_group(p), rel=1e-9)


def test_fast_prediction_has_the_full_fields() -> None:
    r = predict(PAPER, 1270.0, 2500.0, model="neo-hookean")
    full = predict(PAPER, 1270.0, 2500.0, model="neo-hookean-full")
    assert r.apex_deflection_m == pytest.approx(full.apex_deflection_m, rel=ERROR_BOUND)
    assert r.pole_thickness_strain == pytest.approx(full.pole_thickness_strain, rel=1e-3)
    assert r.limit_pressure_pa == pytest.approx(full.limit_pressure_pa, rel=1e-5)
    assert r.snap_through_voltage_v == pytest.approx(full.snap_through_voltage_v, rel=1e-6)


def test_scalar_path_agrees_with_the_vectorised_path() -> None:
    rng = np.random.default_rng(7)
    table = load_table()
    pressure = np.concatenate([rng.uniform(0.0, 2.0, 300), [0.0, 0.0, table.p_star, table.p_top]])
    phi2 = np.concatenate([rng.uniform(0.0, 0.5, 300) ** 2, [0.0, 0.1, 0.1, 0.0]])
    apex, stretch, status, fold, limit = table.evaluate(pressure, phi2)
    for i in range(pressure.size):
        one = table.evaluate_scalar(float(pressure[i]), float(phi2[i]))
        assert one[2] == status[i]
        if status[i] in (OK, WRINKLED):
            assert one[0] == pytest.approx(apex[i], rel=1e-12, abs=1e-300)
            assert one[1] == pytest.approx(stretch[i], rel=1e-12)
        assert one[4] == pytest.approx(limit[i], rel=1e-12)
        assert one[3] == pytest.approx(fold[i], rel=1e-12, nan_ok=True)
    scalar = predict_neo_hookean_fast(PAPER, np.array([1370.0]), np.array([7000.0]))
    vector = predict_neo_hookean_fast(PAPER, np.array([1370.0, 1370.0]), np.array([7000.0, 7000.0]))
    assert scalar.status == vector.status[0] == BEYOND_SNAP_THROUGH
    assert scalar.warnings[0] in vector.warnings[0]


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 2.2), st.floats(0.0, 0.5), st.floats(1e-4, 0.05))
def test_table_states_are_finite_and_monotone_where_ok(pressure: float, phi2: float, step: float) -> None:
    table = load_table()
    p = np.array([pressure, pressure, pressure * (1 + step)])
    f = np.array([phi2, phi2 * (1 + step), phi2])
    apex, stretch, status, fold, limit = table.evaluate(p, f)
    one = table.evaluate_scalar(pressure, phi2)
    assert one[2] == status[0]
    assert one[0] == pytest.approx(apex[0], rel=1e-12, abs=1e-300)
    for i in range(3):
        if status[i] == OK:
            assert np.isfinite(apex[i]) and apex[i] >= 0.0 and stretch[i] >= 1.0
            assert f[i] < fold[i] and p[i] < table.p_top
            assert p[i] < limit[i] * (1 + 1e-6)  # ok only below p_lim(Phi^2)
    if status[0] == status[1] == OK and f[1] > f[0]:
        # More voltage, more deflection (below the fold), to within the rounding of the
        # interpolation: a step of 1e-16 moves the apex by less than one ulp.
        assert apex[1] >= apex[0] * (1.0 - 8 * np.finfo(float).eps)
    if status[0] == status[2] == OK and p[2] > p[0]:
        assert apex[2] >= apex[0] * (1.0 - 8 * np.finfo(float).eps)  # more pressure, more deflection
