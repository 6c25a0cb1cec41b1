"""What each model cannot represent: wrinkled (buckled) states, and bending-dominated domes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dea_bench.model import Membrane, predict
from dea_bench.model.result import BENDING_DOMINATED, OK, WRINKLED
from dea_bench.model.ritz_shape import ritz_coefficients
from dea_bench.model.validity import BENDING_TOLERANCE, min_membrane_apex_m
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.preflight import preflight

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
THICK = Membrane(radius_m=0.002, thickness_m=1e-3, youngs_modulus_pa=0.8e6)  # a = 2 t


@pytest.mark.parametrize("model", ["ritz-maxwell", "hencky", "neo-hookean"])
def test_voltage_without_pressure_is_wrinkled_in_every_model_and_flat(model: str) -> None:
    # p = 0 at 1-3 kV: ritz-maxwell used to call its buckled root (0.9-2.7 mm) "ok"
    r = predict(PAPER, 0.0, np.array([1000.0, 2000.0, 3000.0]), model=model)
    assert list(r.status) == [WRINKLED] * 3
    assert np.all(r.apex_deflection_m == 0.0)  # the boundary state at p = 0: flat, taut
    assert "wrinkling boundary" in r.warnings[0]


def _ritz_clamp_hoop(membrane: Membrane, apex_m: float, voltage_v: float) -> float:
    """Total hoop tension at the clamp / (E t), from the shape written out here."""
    nu = membrane.poisson_ratio
    c = ritz_coefficients(nu)
    k = (1 + nu) / (5 + nu)
    slope = -2.0 * (1.0 - k)  # f'(1) of f = (1 - rho^2)(1 - k rho^2)
    radial = -(c.kappa0 + c.kappa1) + 0.5 * slope**2  # u'(1) + w'(1)^2/2 per (d0/a)^2; u(1) = 0
    y = apex_m / membrane.radius_m
    s_t = membrane.permittivity_f_per_m * voltage_v**2 / (membrane.youngs_modulus_pa * membrane.thickness_m**2)
    return nu / (1 - nu**2) * radial * y**2 - s_t


def _first_wrinkled_voltage(model: str, pressure_pa: float) -> float:
    low, high = 0.0, 20000.0
    for _ in range(60):
        mid = 0.5 * (low + high)
        status = predict(PAPER, pressure_pa, mid, model=model).status
        low, high = (mid, high) if status == OK else (low, mid)
    return low


@pytest.mark.parametrize("model", ["ritz-maxwell", "hencky"])
def test_a_wrinkled_input_gets_the_state_on_the_wrinkling_boundary(model: str) -> None:
    v_wr = _first_wrinkled_voltage(model, 200.0)
    assert 0.0 < v_wr < 20000.0
    edge = predict(PAPER, 200.0, v_wr, model=model)
    beyond = predict(PAPER, 200.0, np.array([1.2 * v_wr, 3.0 * v_wr]), model=model)
    assert list(beyond.status) == [WRINKLED, WRINKLED]
    assert beyond.apex_deflection_m == pytest.approx(edge.apex_deflection_m, rel=1e-9)
    if model == "ritz-maxwell":  # the boundary is where the hoop tension, computed here, vanishes
        assert _ritz_clamp_hoop(PAPER, edge.apex_deflection_m, v_wr) == pytest.approx(0.0, abs=1e-9)
    else:
        assert np.all(beyond.extra["hoop_tension_clamp_n_per_m"] == 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("model", ["paper", "ritz-maxwell", "hencky", "neo-hookean", "neo-hookean-full"])
def test_a_thick_small_membrane_is_bending_dominated(model: str) -> None:
    r = predict(THICK, 1370.0, 0.0, model=model)
    assert r.status == BENDING_DOMINATED
    assert r.apex_deflection_m < 0.5 * THICK.thickness_m
    assert "t" in r.warnings[0] and "bending" in r.warnings[0]


def test_the_membrane_bound_is_where_bending_changes_the_ritz_apex_by_the_tolerance() -> None:
    # Eq. 22 (no bending) against Eq. 21 (bending kept) where Eq. 22 gives d0 at the bound
    bound_m = min_membrane_apex_m(PAPER.thickness_m)
    c = ritz_coefficients(0.5)
    q = (bound_m / PAPER.radius_m / c.eq22) ** 3  # p a / (E t)
    pressure = q * PAPER.youngs_modulus_pa * PAPER.thickness_m / PAPER.radius_m
    r = predict(PAPER, pressure, 0.0, model="paper")
    assert r.apex_deflection_m == pytest.approx(bound_m, rel=1e-12)
    change = 1.0 - r.extra["apex_deflection_eq21_m"] / r.apex_deflection_m
    assert change == pytest.approx(BENDING_TOLERANCE, rel=0.1)  # first order in (t/d0)^2


def test_neo_hookean_flags_below_the_bound_only_in_both_paths() -> None:
    bound_m = min_membrane_apex_m(PAPER.thickness_m)
    pressures = np.geomspace(1e-3, 10.0, 40)
    vector = predict(PAPER, pressures, 0.0, model="neo-hookean")
    below = vector.apex_deflection_m < bound_m
    assert below.any() and (~below).any()
    assert np.all((vector.status == BENDING_DOMINATED) == below)
    for p, status in zip(pressures[::7], vector.status[::7]):
        assert predict(PAPER, float(p), 0.0, model="neo-hookean").status == status
    assert predict(PAPER, 0.0, 0.0, model="neo-hookean").status == OK  # flat and unloaded: exact


def test_preflight_refuses_a_bending_dominated_specimen_and_says_the_bound(tmp_path: Path) -> None:
    path = tmp_path / "thick.toml"
    path.write_text(
        'name = "thick"\npressure = "1.37kPa"\n[specimen]\nradius = "2mm"\nthickness = "1mm"\n'
        'modulus = "0.8MPa"\n[voltage]\nsteps = ["0V", "100V"]\n'
    )
    _, problems = preflight(load_protocol(path))
    flagged = [p for p in problems if "bending_dominated" in p]
    assert len(flagged) == 2
    bound = min_membrane_apex_m(1.0) / 1.0
    assert f"{bound:.2f} t" in flagged[0] and math.isfinite(bound)


@pytest.mark.parametrize("model", ["neo-hookean", "neo-hookean-full"])
def test_a_compressible_poisson_ratio_is_not_used_by_the_incompressible_model_and_it_says_so(model: str) -> None:
    compressible = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6, poisson_ratio=0.3)
    r = predict(compressible, 1370.0, 2000.0, model=model)
    assert r.apex_deflection_m == predict(PAPER, 1370.0, 2000.0, model=model).apex_deflection_m
    warning = next(w for w in r.warnings if "incompressible" in w)
    assert "nu = 0.5" in warning and "mu = E/3 = 0.2667 MPa" in warning and "0.3" in warning
    assert not any("incompressible" in w for w in predict(PAPER, 1370.0, 2000.0, model=model).warnings)


def test_a_full_solve_that_fails_gives_a_status_and_never_an_exception(monkeypatch):
    """A root finder without a bracket or a log outside its domain (seen at p <= 1 Pa with
    voltage, and for large columns) is the element's "not_converged", with the note."""
    from dea_bench.model import stability
    from dea_bench.model.result import NOT_CONVERGED

    def failing(*args, **kwargs):
        raise ValueError("math domain error")

    monkeypatch.setattr(stability, "equilibrium", failing)
    # (1 Pa itself is refused before any solve now: p/(rho g) is below the bending bound)
    result = predict(PAPER, 1370.0, 3000.0, model="neo-hookean-full", water_column=True)
    assert result.status == NOT_CONVERGED
    assert any("math domain error" in w for w in result.warnings)
