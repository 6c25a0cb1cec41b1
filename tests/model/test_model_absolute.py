"""Absolute large-strain values against an energy minimisation written apart (membrane_energy).

The table is checked against the full solve elsewhere; an error both share (the Phi^2
scale, eps0, mu = E/3) would pass those checks. These compare both with a discretised
energy minimum computed from SI constants in the tests, and show that a 1 % error in
any of those constants fails them.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from dea_bench.core.errors import ModelInputError
from dea_bench.model import Membrane, predict
from dea_bench.model import fast as fast_module
from dea_bench.model import groups as groups_module
from dea_bench.model import membrane as membrane_module
from membrane_energy import Disc, apex_extrapolated_m

RADIUS_M, THICKNESS_M, MODULUS_PA, PRESSURE_PA = 0.016, 100e-6, 0.8e6, 1370.0
VOLTAGES_V = (0.0, 3000.0, 4500.0)  # the last within 8 % of V_c = 4.85 kV, where d0 is sensitive
TOLERANCE = 2e-5  # the reference's own error is ~1e-6 (two meshes, Richardson)


@pytest.fixture(scope="module")
def reference_m() -> dict[float, float]:
    disc = Disc(RADIUS_M, THICKNESS_M, MODULUS_PA)
    return {v: apex_extrapolated_m(disc, PRESSURE_PA, v, guess_apex_m=0.5 * RADIUS_M) for v in VOLTAGES_V}


def _errors(reference_m: dict[float, float], model: str) -> list[float]:
    membrane = Membrane(RADIUS_M, THICKNESS_M, MODULUS_PA)
    return [predict(membrane, PRESSURE_PA, v, model=model).apex_deflection_m / reference_m[v] - 1.0 for v in VOLTAGES_V]


@pytest.mark.slow
@pytest.mark.parametrize("model", ["neo-hookean", "neo-hookean-full"])
def test_large_strain_models_match_the_energy_minimum(reference_m: dict[float, float], model: str) -> None:
    assert max(abs(e) for e in _errors(reference_m, model)) < TOLERANCE


def _scaled_phi2(monkeypatch: pytest.MonkeyPatch) -> None:
    original = groups_module.group_scales

    def group_scales(membrane: Membrane) -> tuple[float, float]:
        scale_p, scale_phi2 = original(membrane)
        return scale_p, 1.01 * scale_phi2

    monkeypatch.setattr(groups_module, "group_scales", group_scales)
    monkeypatch.setattr(fast_module, "group_scales", group_scales)


def _scaled_eps0(monkeypatch: pytest.MonkeyPatch) -> None:
    value = membrane_module.VACUUM_PERMITTIVITY_F_PER_M
    monkeypatch.setattr(membrane_module, "VACUUM_PERMITTIVITY_F_PER_M", 1.01 * value)


def _scaled_mu(monkeypatch: pytest.MonkeyPatch) -> None:
    original = groups_module.shear_modulus_pa
    monkeypatch.setattr(groups_module, "shear_modulus_pa", lambda membrane: 1.01 * original(membrane))


@pytest.mark.parametrize("mutate", [_scaled_phi2, _scaled_eps0, _scaled_mu], ids=["phi2", "eps0", "mu"])
def test_a_one_percent_error_in_a_constant_fails_the_absolute_check(
    reference_m: dict[float, float], monkeypatch: pytest.MonkeyPatch, mutate: Callable[[pytest.MonkeyPatch], None]
) -> None:
    assert max(abs(e) for e in _errors(reference_m, "neo-hookean")) < TOLERANCE  # unmutated: passes
    mutate(monkeypatch)
    assert max(abs(e) for e in _errors(reference_m, "neo-hookean")) > 20 * TOLERANCE  # mutated: caught


@pytest.mark.parametrize("prestretch", [1.005, 1.02])
def test_a_pre_stretched_clamp_matches_the_energy_minimum_on_the_smaller_stress_free_disc(prestretch: float) -> None:
    disc = Disc(RADIUS_M, THICKNESS_M, MODULUS_PA, prestretch=prestretch)
    reference = apex_extrapolated_m(disc, PRESSURE_PA, 3000.0, guess_apex_m=0.5 * RADIUS_M)
    membrane = Membrane(RADIUS_M, THICKNESS_M, MODULUS_PA)
    r = predict(membrane, PRESSURE_PA, 3000.0, model="neo-hookean-full", prestretch=prestretch)
    assert r.status == "ok" and r.apex_deflection_m == pytest.approx(reference, rel=TOLERANCE)
    assert r.apex_deflection_m < predict(membrane, PRESSURE_PA, 3000.0).apex_deflection_m  # pre-tension stiffens
    assert any("pre-stretch" in w for w in r.warnings)  # V_c is not computed, and it says so


def test_prestretch_is_refused_where_it_is_not_modelled() -> None:
    membrane = Membrane(RADIUS_M, THICKNESS_M, MODULUS_PA)
    with pytest.raises(ModelInputError, match="prestretch"):
        predict(membrane, PRESSURE_PA, 0.0, model="neo-hookean", prestretch=1.01)
    with pytest.raises(ModelInputError, match="prestretch"):
        predict(membrane, PRESSURE_PA, 0.0, model="neo-hookean-full", prestretch=0.99)
    flat = predict(membrane, 0.0, 1000.0, model="neo-hookean-full", prestretch=1.01)
    assert flat.status == "ok" and flat.apex_deflection_m == 0.0 and flat.pole_stretch == 1.01  # still taut
