"""Hard corners of the full neo-Hookean solve: a bounded cost, tiny P, and wrinkled inputs."""

from __future__ import annotations

import math

import pytest

from dea_bench.model import budget, predict, stability
from dea_bench.model.fast import ERROR_BOUND
from dea_bench.model.groups import groups
from dea_bench.model.hencky import hencky_coefficient
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import NOT_CONVERGED, OK, WRINKLED

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)


def test_a_spent_budget_ends_the_solve_with_what_it_reached() -> None:
    pressure, phi2 = (float(g) for g in groups(PAPER, 1370.0, 2000.0))
    assert stability.equilibrium(pressure, phi2).status == OK  # caches the limits: the bound
    with budget.limit(10**7) as outer:  # below then falls on the pole-stretch root
        eq = stability.equilibrium(pressure, phi2, max_evaluations=3000)
    assert eq.status == NOT_CONVERGED and eq.state is None
    assert outer.used <= 3000  # the bound holds, counted by the enclosing budget
    assert "3,000" in eq.note and "pole stretch bracketed" in eq.note
    assert eq.fold is not None and eq.limit is not None  # what was reached is kept


def test_unconverged_prediction_says_so_and_gives_no_number(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(budget, "DEFAULT_EVALUATIONS", 500)
    r = predict(PAPER, 1371.5, 2100.0, model="neo-hookean-full")  # loads not solved before: not cached
    assert r.status == NOT_CONVERGED and math.isnan(r.apex_deflection_m)
    assert "not converged" in r.warnings[0] and "500" in r.warnings[0]


def test_vanishing_pressure_with_voltage_is_wrinkled_and_cheap() -> None:
    # p = 1e-6 Pa at 1 kV ran 25 s (1e-9 Pa over 9 min): the taut root sits next to a
    # slack, stiff pole. It is wrinkled: the answer is the boundary state, found cheaply.
    with budget.limit(budget.DEFAULT_EVALUATIONS) as spent:
        full = predict(PAPER, 1e-6, 1000.0, model="neo-hookean-full")
    fast = predict(PAPER, 1e-6, 1000.0, model="neo-hookean")
    assert full.status == WRINKLED == fast.status
    assert spent.used < budget.DEFAULT_EVALUATIONS / 4
    assert full.apex_deflection_m == pytest.approx(fast.apex_deflection_m, rel=ERROR_BOUND)


@pytest.mark.parametrize("pressure", [1e-13, 1e-11])
def test_tiny_pressure_is_resolved_relative_to_the_strain(pressure: float) -> None:
    # small-strain limit: d0/a = K (P/3)^(1/3) (Hencky at nu = 1/2, E = 3 mu), corrections
    # O(l0 - 1) ~ 1e-8 here; an absolute root tolerance on l0 misses it by 1e-5
    eq = stability.equilibrium(pressure, 0.0)
    assert eq.status == OK
    expected = hencky_coefficient(0.5) * (pressure / 3.0) ** (1.0 / 3.0)
    assert eq.state.apex == pytest.approx(expected, rel=1e-6)
    assert eq.state.pressure == pytest.approx(pressure, rel=1e-6)


def test_below_the_float_resolution_the_solve_says_not_converged() -> None:
    eq = stability.equilibrium(stability.MIN_PRESSURE_GROUP / 10.0, 0.0)
    assert eq.status == NOT_CONVERGED and "float resolution" in eq.note


@pytest.mark.slow
def test_wrinkled_input_gives_the_boundary_state_in_the_full_solve_and_the_table() -> None:
    # one meaning for "wrinkled": the taut state on the wrinkling boundary at this pressure
    full = predict(PAPER, 20.0, 2000.0, model="neo-hookean-full")
    fast = predict(PAPER, 20.0, 2000.0, model="neo-hookean")
    assert full.status == WRINKLED == fast.status
    assert full.apex_deflection_m == pytest.approx(fast.apex_deflection_m, rel=ERROR_BOUND)
    assert abs(full.extra["hoop_tension_clamp_n_per_m"]) < 1e-9  # on the boundary
    assert "wrinkling boundary" in full.warnings[0]
    # the boundary state is the taut state at a lower voltage, same pressure (cached solves)
    p, phi2 = (float(g) for g in groups(PAPER, 20.0, 2000.0))
    eq = stability.equilibrium(p, phi2)
    assert eq.state.phi2 < phi2 and eq.state.pressure == pytest.approx(p, rel=1e-9)
    taut = stability.equilibrium(p, eq.state.phi2 * (1 - 1e-4))
    assert taut.status == OK and taut.state.apex == pytest.approx(eq.state.apex, rel=1e-4)
