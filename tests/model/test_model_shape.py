"""The fast dome shape (model/fast.py `profile_shape`): one branch integration at the
table's pole stretch, drawn by the simulated camera and by `predict(..., profile_points=N)`
on the table path; against the full solve's profile."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.model import fast, predict, stability
from dea_bench.model import neo_hookean as nh
from dea_bench.model.fast import profile_shape, state_scalar
from dea_bench.model.groups import groups, water_group
from dea_bench.model.membrane import Membrane

PAPER = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
PROFILE_TOLERANCE_M = 1e-6  # the fast profile against the full solve's (issue 22)


def full_profile(
    membrane: Membrane, pressure_pa: float, voltage_v: float, points: int, water_column: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The full solve's profile (radius m, deflection m): its equilibrium, no V_c search."""
    group_p, group_phi2 = (float(g) for g in groups(membrane, pressure_pa, voltage_v))
    water = water_group(membrane) if water_column else 0.0
    eq = stability.equilibrium(group_p, group_phi2, dense=True, water=water)
    assert eq.state is not None
    prof = nh.profile(eq.state, points)
    return prof.radius * membrane.radius_m, prof.deflection * membrane.radius_m


@pytest.mark.parametrize(
    ("membrane", "pressure_pa", "voltage_v", "water_column"),
    [
        (PAPER, 1370.0, 0.0, False),
        (PAPER, 1370.0, 3000.0, False),
        (Membrane(12e-3, 60e-6, 1.0e6), 800.0, 1500.0, False),
        (PAPER, 1370.0, 0.0, True),
        (PAPER, 1370.0, 3000.0, True),  # the Fig. 7 sweep's last step: the largest error there (0.44 um)
        (Membrane(16e-3, 100e-6, 0.5e6), 1200.0, 2500.0, True),
        (PAPER, 2500.0, 0.0, True),
    ],
)
@pytest.mark.slow
def test_the_fast_models_profile_is_within_a_micrometre_of_the_full_solve(
    membrane: Membrane, pressure_pa: float, voltage_v: float, water_column: bool
) -> None:
    fast_result = predict(membrane, pressure_pa, voltage_v, water_column=water_column, profile_points=60)
    assert fast_result.status == "ok" and fast_result.radius_m is not None and fast_result.deflection_m is not None
    assert float(np.max(fast_result.deflection_m)) == pytest.approx(fast_result.apex_deflection_m, rel=1e-12)
    assert fast_result.deflection_m[-1] == 0.0
    radius_m, deflection_m = full_profile(membrane, pressure_pa, voltage_v, 60, water_column)
    grid_m = np.linspace(0.0, membrane.radius_m, 400)
    ours = np.interp(grid_m, fast_result.radius_m, fast_result.deflection_m)
    exact = np.interp(grid_m, radius_m, deflection_m)
    assert float(np.max(np.abs(ours - exact))) < PROFILE_TOLERANCE_M


@pytest.mark.parametrize("water_column", [False, True])
def test_the_fast_models_profile_is_not_the_full_solve(water_column: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """A taut dome's profile on the table path takes no full solve (the report's speed)."""

    def refused(*args: object, **kwargs: object) -> None:
        raise AssertionError("the full solve was called")

    monkeypatch.setattr(stability, "equilibrium", refused)
    result = predict(PAPER, 1370.0, 2000.0, water_column=water_column, profile_points=30)
    assert result.radius_m is not None and len(result.radius_m) == 30


def test_a_flat_membrane_still_has_its_flat_profile() -> None:
    """No taut dome (no pressure): the full solve's answer, as before the shape was fast."""
    result = predict(PAPER, 0.0, 0.0, profile_points=11)
    assert result.deflection_m is not None and np.all(result.deflection_m == 0.0)
    assert result.radius_m is not None and result.radius_m[-1] == pytest.approx(PAPER.radius_m)


@pytest.mark.slow
@pytest.mark.parametrize("voltage_v", [0.0, 1500.0, 3000.0])
def test_the_shape_from_one_integration_matches_the_full_solve(voltage_v: float) -> None:
    """The shape the simulated camera draws: one branch integration at the fast path's pole
    stretch, not the full solve; the two must agree far below a pixel (1e-5 of the apex)."""
    shape = profile_shape(PAPER, 1370.0, voltage_v, 64)
    assert shape is not None
    full = predict(PAPER, 1370.0, voltage_v, model="neo-hookean-full", profile_points=64)
    deflection = np.asarray(full.deflection_m)
    assert np.max(np.abs(shape[1] - deflection / deflection.max())) < 1e-5
    assert np.max(np.abs(shape[0] - np.asarray(full.radius_m))) < 1e-5 * PAPER.radius_m
    assert profile_shape(PAPER, 1e5, voltage_v, 64) is None  # beyond the limit pressure: no dome


@pytest.mark.parametrize("water_column", [False, True])
def test_the_shape_at_its_looser_tolerance_matches_the_reference_integration(
    water_column: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The shape is integrated at PROFILE_RTOL, not the reference 1e-10: still far below a pixel."""
    loose = profile_shape(PAPER, 1370.0, 2500.0, 200, water_column)
    monkeypatch.setattr(fast, "PROFILE_RTOL", 1e-10)
    tight = profile_shape(PAPER, 1370.0, 2500.0, 200, water_column)
    assert loose is not None and tight is not None
    grid_m = np.linspace(0.0, PAPER.radius_m, 300)
    shape_error = np.max(np.abs(np.interp(grid_m, *loose) - np.interp(grid_m, *tight)))  # in apex units
    assert 0.0 < shape_error < 1e-6  # the two differ (the tolerance is used), by < 1e-6 of the apex


@pytest.mark.parametrize(
    ("membrane", "pressure_pa", "voltage_v"),
    [(PAPER, 1370.0, 3000.0), (PAPER, 800.0, 0.0), (Membrane(16e-3, 100e-6, 0.5e6), 1200.0, 2500.0)],
)
def test_the_water_column_shape_is_the_column_state_at_the_applied_pressure(
    membrane: Membrane, pressure_pa: float, voltage_v: float
) -> None:
    """With the water column the shape is the column's state at the applied pressure
    (the pole stretch solved so that the clamp-plane pressure is P), to < 1e-4 of the apex;
    the column state at the fast path's own stretch (the dry table's) is ~5e-4 off."""
    from scipy.optimize import brentq

    _, stretch, _ = state_scalar(membrane, pressure_pa, voltage_v, True)
    pressure, phi2 = (float(g) for g in groups(membrane, pressure_pa, voltage_v))
    water = water_group(membrane)

    def clamp_pressure_error(l0: float) -> float:
        state = nh.integrate_branch(l0, phi2, water=water, rtol=1e-10)
        assert state is not None
        return state.pressure - pressure

    exact_l0 = brentq(clamp_pressure_error, stretch * 0.98, stretch * 1.02, xtol=1e-13)
    grid = np.linspace(0.0, 1.0, 400)

    def normalised(state: nh.BranchState | None) -> np.ndarray:
        assert state is not None
        prof = nh.profile(state, 400)
        return np.interp(grid, prof.radius, prof.deflection / prof.deflection.max())

    exact = normalised(nh.integrate_branch(exact_l0, phi2, water=water, rtol=1e-10, dense=True))
    shape = profile_shape(membrane, pressure_pa, voltage_v, 400, True)
    assert shape is not None
    assert np.max(np.abs(np.interp(grid, shape[0] / membrane.radius_m, shape[1]) - exact)) < 1e-4
    at_stretch = normalised(nh.integrate_branch(stretch, phi2, water=water, rtol=1e-7, dense=True))
    assert np.max(np.abs(at_stretch - exact)) > 2e-4  # what the shape was before: the test can tell
