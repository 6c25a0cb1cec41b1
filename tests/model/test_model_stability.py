"""Fold, limit pressure and wrinkling of the neo-Hookean balloon, found explicitly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench import model
from dea_bench.model import full, stability
from dea_bench.model import neo_hookean as nh
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import BEYOND_LIMIT_PRESSURE, BEYOND_SNAP_THROUGH, OK, WRINKLED

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)


@pytest.mark.parametrize("phi2", [0.0, 0.1])
def test_limit_point_is_the_maximum_of_the_branch(phi2: float) -> None:
    point = stability.limit_point(phi2)
    for step in (-1e-2, -1e-3, 1e-3, 1e-2):
        assert nh.branch_pressure(point.l0 + step, phi2) < point.pressure
    # and the branch rises below it: the stable branch is P increasing in l0
    lows = [nh.branch_pressure(point.l0 * s, phi2) for s in (0.8, 0.9, 0.95)]
    assert np.all(np.diff(lows) > 0)


def test_fold_and_limit_pressure_are_one_curve_falling_with_voltage() -> None:
    phi2s = [0.0, 0.05, 0.15]
    limits = [stability.limit_pressure_group(f) for f in phi2s]
    assert np.all(np.diff(limits) < 0)
    assert stability.fold_group(limits[1]) == pytest.approx(phi2s[1], rel=1e-7)


def test_just_below_the_fold_is_ok_and_just_above_has_no_state() -> None:
    v_c = stability.snap_through_voltage(PAPER, 1370.0)
    r = full.predict_neo_hookean(PAPER, np.full(3, 1370.0), v_c * np.array([1 - 1e-3, 1 - 1e-5, 1 + 1e-3]))
    assert list(r.status) == [OK, OK, BEYOND_SNAP_THROUGH]
    assert np.isfinite(r.apex_deflection_m[:2]).all() and math.isnan(r.apex_deflection_m[2])
    # the deflection climbs steeply into the fold (d d0/dV -> infinity) but stays finite
    assert r.apex_deflection_m[1] > r.apex_deflection_m[0]
    assert r.snap_through_voltage_v[2] == pytest.approx(v_c)


def test_pressure_near_the_limit_pressure() -> None:
    p_lim = stability.limit_pressure(PAPER, 0.0)
    r = full.predict_neo_hookean(PAPER, p_lim * np.array([1 - 1e-4, 1 + 1e-4]), np.zeros(2))
    assert list(r.status) == [OK, BEYOND_LIMIT_PRESSURE]
    assert math.isfinite(r.apex_deflection_m[0]) and math.isnan(r.apex_deflection_m[1])
    assert r.limit_pressure_pa[1] == pytest.approx(p_lim)
    assert "no equilibrium" in r.warnings[0]


@pytest.mark.slow
def test_wrinkling_boundary_separates_taut_from_wrinkled() -> None:
    phi2 = 0.1
    p_wr = stability.wrinkle_pressure_group(phi2)
    assert 0.0 < p_wr < stability.limit_pressure_group(phi2)
    above = stability.equilibrium(p_wr * 1.01, phi2)
    below = stability.equilibrium(p_wr * 0.99, phi2)
    assert above.status == OK and above.state.hoop_clamp > 0.0
    # a wrinkled input answers with the boundary state at its pressure (a lower voltage)
    assert below.status == WRINKLED and abs(below.state.hoop_clamp) < 1e-9
    assert below.state.pressure == pytest.approx(p_wr * 0.99, rel=1e-9) and below.state.phi2 < phi2


def test_high_voltage_leaves_no_taut_branch_at_all() -> None:
    # above Phi^2 = 3/4^(4/3) no equibiaxial pole has tension: no state at any pressure
    assert stability.MAX_PHI2 == pytest.approx((1 - 4**-1) / 4 ** (1 / 3))
    assert nh.tension_free_stretch(stability.MAX_PHI2 * 1.001) != nh.tension_free_stretch(0.1)
    assert stability.limit_pressure_group(stability.MAX_PHI2 * 1.001) == 0.0
    assert stability.limit_point(stability.MAX_PHI2) is None


def test_public_functions_are_vectorised_and_exported() -> None:
    v = model.snap_through_voltage(PAPER, np.array([1270.0, 1370.0]))
    assert v.shape == (2,) and v[0] > v[1] > 0.0  # more pressure, lower fold
    p = model.limit_pressure(PAPER, np.array([0.0, 3000.0]))
    assert p[0] > p[1] > 1370.0
    assert math.isnan(model.snap_through_voltage(PAPER, 2.0 * p[0]))


@pytest.mark.parametrize("water", [0.0, 0.2])
def test_a_peak_started_from_a_neighbours_is_the_scans_peak_in_a_few_evaluations(
    water: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The warm start (two parabolas from the nearest peak found) finds the bounded scan's
    P_lim to the integration's noise, and is cheap: the fold search's P_lim are each a few
    branch states, not the scan's twenty-odd."""
    raw = stability.limit_point.__wrapped__
    key = (nh.RTOL, water)
    monkeypatch.setattr(stability, "_PEAKS", {})
    cold = raw(0.3, nh.RTOL, water)
    assert cold is not None
    stability._PEAKS[key] = [(0.315, cold.l0 - 0.015)]  # a neighbour's peak, 4 % of the gap off
    calls = []
    monkeypatch.setattr(nh, "branch_pressure", lambda *a, **k: calls.append(a) or _branch_pressure(*a, **k))
    warm = raw(0.3, nh.RTOL, water)
    assert warm is not None
    assert warm.pressure == pytest.approx(cold.pressure, rel=1e-11)
    assert warm.l0 == pytest.approx(cold.l0, abs=1e-5)
    assert len(calls) <= 12


def test_a_peak_with_no_neighbour_falls_back_to_the_scan(monkeypatch: pytest.MonkeyPatch) -> None:
    """A start too far off (or none, and none from the table) is the scan's job: the same
    peak, found the long way."""
    raw = stability.limit_point.__wrapped__
    monkeypatch.setattr(stability, "_PEAKS", {})
    monkeypatch.setattr(stability, "_table_peak", lambda phi2: None)
    cold = raw(0.2)
    stability._PEAKS[(nh.RTOL, 0.0)] = [(0.2 + 2.0 * stability._NEAR_PHI2, 1.05)]  # too far to be used
    assert stability._nearest_peak(0.2, nh.RTOL, 0.0) is None
    stability._PEAKS[(nh.RTOL, 0.0)] = [(0.2, 1.0001)]  # near, but the parabolas leave the branch
    again = raw(0.2)
    assert again is not None and cold is not None
    assert again.pressure == pytest.approx(cold.pressure, rel=1e-11)


_branch_pressure = nh.branch_pressure


def _integrations(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    calls: list[float] = []
    integrate = nh.integrate_branch
    monkeypatch.setattr(nh, "integrate_branch", lambda *a, **k: calls.append(a[1]) or integrate(*a, **k))
    return calls


@pytest.mark.parametrize(
    ("pressure", "water"),
    [(0.65, 0.0), (0.44, 0.0), (0.44, 0.0283)],
    ids=["dry, table's fold state", "dry, past the crossover", "9 mm pipe's water column"],
)
def test_the_fold_by_newton_from_the_table_is_the_bracketed_search_s_in_a_fraction_of_the_states(
    pressure: float, water: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Newton's method on P_lim(Phi^2) = P, from the fast table's fold, finds the bracketed
    root's fold to its tolerance (each searched from scratch), in at most a third of the
    branch integrations (the dry fold at the paper's pressure: 32 against 127)."""
    for cache in (stability.limit_point, stability.fold_point):
        monkeypatch.setattr(stability, cache.__name__, stability._cached(cache.__wrapped__))
    monkeypatch.setattr(stability, "_PEAKS", {})
    calls = _integrations(monkeypatch)
    newton = stability._fold_by_newton(pressure, nh.RTOL, water)
    used = len(calls)
    assert newton is not None  # the table's start is good enough: no fallback taken
    stability.limit_point.cache_clear()
    stability._PEAKS.clear()
    monkeypatch.setattr(stability, "_fold_by_newton", lambda *a: None)
    monkeypatch.setattr(stability, "_table_peak", lambda phi2: None)
    calls.clear()
    bracketed = stability.fold_point(pressure, nh.RTOL, water)
    assert bracketed is not None
    assert newton.phi2 == pytest.approx(bracketed.phi2, rel=1e-12, abs=2e-13)
    assert newton.pressure == pytest.approx(pressure, rel=1e-11)
    assert used <= len(calls) / 3


def test_a_fold_the_table_does_not_start_is_the_bracketed_search_s(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the table (while it is being built) the fold is found the bracketed way."""
    monkeypatch.setattr(stability, "_table", lambda: None)
    assert stability._fold_by_newton(0.44, nh.RTOL, 0.0) is None
    point = stability.fold_point.__wrapped__(0.44, nh.RTOL, 0.0)
    assert point is not None and point.pressure == pytest.approx(0.44, rel=1e-11)


@pytest.mark.parametrize(
    ("pressure", "phi2_max", "water"),
    [(0.2, 0.3, 0.0), (0.46286, 0.30964, 0.179)],
    ids=["dry", "16 mm pipe, 50 um, 405 Pa, 3 kV with its column"],
)
def test_the_wrinkling_boundary_by_newton_is_the_nested_search_s_in_a_fraction_of_the_states(
    pressure: float, phi2_max: float, water: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Newton's method in (l0, Phi^2) from the table's boundary finds the nested bracketed
    search's boundary state (P to its tolerance, a zero hoop tension), in at most a fifth of
    the branch integrations (with the 16 mm pipe's column: 12 against 88)."""
    calls = _integrations(monkeypatch)
    newton = stability._wrinkle_by_newton(pressure, phi2_max, nh.RTOL, water)
    used = len(calls)
    assert newton is not None
    monkeypatch.setattr(stability, "_wrinkle_by_newton", lambda *a: None)
    calls.clear()
    nested = stability.wrinkle_boundary(pressure, phi2_max, nh.RTOL, water=water)
    assert nested is not None
    assert newton.phi2 == pytest.approx(nested.phi2, rel=3e-9)
    assert newton.l0 == pytest.approx(nested.l0, rel=1e-9)
    assert newton.pressure == pytest.approx(pressure, rel=1e-9)
    assert abs(newton.hoop_clamp) < 1e-9
    assert used <= len(calls) / 5


def test_root_near_is_a_root_within_its_range_or_none() -> None:
    """Secant steps from a start find a rising function's root to the tolerance; a step out
    of (low, high), or a start outside it, is None: the caller's bracketed search instead."""
    root = stability._root_near(lambda x: x**3 - 2.0, 1.2, 1e-3, 1.0, 2.0, 1e-13)
    assert root == pytest.approx(2.0 ** (1.0 / 3.0), abs=1e-12)
    assert stability._root_near(lambda x: math.atan(x - 5.0), 1.5, 1e-3, 1.0, 2.0, 1e-13) is None
    assert stability._root_near(lambda x: x - 1.5, 2.5, 1e-3, 1.0, 2.0, 1e-13) is None


@pytest.mark.parametrize("phi2", [0.009, 0.2])
def test_a_water_state_started_from_the_table_is_the_bracketed_roots_in_fewer_states(
    phi2: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The taut state with the 16 mm pipe's column (1370 Pa), its wrinkling boundary and pole
    stretch each by secant steps from the fast table's states: the bracketed roots' state
    (to their tolerance) in fewer branch integrations."""
    pressure, water = 0.822, 0.09397
    stability.limit_point(phi2, nh.RTOL, water)  # shared by both solves: not counted
    calls = _integrations(monkeypatch)
    started = stability.equilibrium(pressure, phi2, water=water)
    used = len(calls)
    monkeypatch.setattr(stability, "_root_near", lambda *a: None)
    stability.taut_boundary.cache_clear()
    calls.clear()
    bracketed = stability.equilibrium(pressure, phi2, water=water)
    assert started.status == bracketed.status == OK
    assert started.state is not None and bracketed.state is not None
    assert started.state.l0 == pytest.approx(bracketed.state.l0, rel=1e-12)
    assert started.state.apex == pytest.approx(bracketed.state.apex, rel=1e-10)
    assert used <= 0.75 * len(calls)


@pytest.mark.parametrize("phi2", [0.05, 0.2, 0.3, 0.4, 0.46])
def test_the_tables_start_for_a_dry_peak_is_one_the_parabolas_take(phi2: float) -> None:
    """Below the crossover the table's fold state, above it the ratio to sqrt(MAX_PHI2 -
    Phi^2) carried on: the parabolas walk from either to the scan's peak (a start they refused
    would cost the 20-odd states of the scan)."""
    low, high = nh.tension_free_stretch(phi2), stability._upper_l0(phi2)
    start = stability._table_peak(phi2)
    assert start is not None

    def negative(l0: float) -> float:
        return -nh.branch_pressure(l0, phi2)

    walked = stability._peak_near(negative, start, low, high)
    scanned = stability._scan_peak(negative, low, high)
    assert walked is not None
    assert -negative(walked) == pytest.approx(-float(scanned.fun), rel=1e-11)
