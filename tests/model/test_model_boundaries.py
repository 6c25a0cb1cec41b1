"""Where a status changes, pinned to the numbers the docs state: the wrinkling boundary, the
membrane models' bending bound, the default breakdown field, and the calibration's refusal
of a wrinkled state (each test fails if its boundary moves by the amount named)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from dea_bench.model import CalibrationError, Membrane, calibrate_modulus, predict, stability
from dea_bench.model.calibrate import apex_along_modulus
from dea_bench.model.groups import group_scales
from dea_bench.model.result import BENDING_DOMINATED, OK, WRINKLED
from dea_bench.model.validity import min_membrane_apex_m

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
PHI2 = 0.1  # 2.7 kV on the paper's membrane: the branch wrinkles at low pressure (region B)
NEAR = 3e-3  # relative in Phi^2 on either side of the boundary (the table's is good to ~1e-5)


@pytest.fixture(scope="module")
def wrinkle_pressure_pa() -> float:
    """The full solve's wrinkling boundary at Phi^2 = 0.1: the clamp hoop tension vanishes there (Pa)."""
    scale_p, _ = group_scales(PAPER)
    return stability.wrinkle_pressure_group(PHI2) / scale_p


def _voltage_v(phi2: float) -> float:
    return math.sqrt(phi2 / group_scales(PAPER)[1])


@pytest.mark.parametrize("model", ["neo-hookean", "neo-hookean-full"])
def test_the_wrinkling_boundary_is_where_the_hoop_tension_vanishes(wrinkle_pressure_pa: float, model: str) -> None:
    """At that pressure, just below Phi^2 = 0.1 taut, just above wrinkled, in the table and the
    full solve (one pressure: the full solve's fold search is done once)."""
    voltages_v = [_voltage_v(PHI2 * (1.0 - NEAR)), _voltage_v(PHI2 * (1.0 + NEAR))]
    result = predict(PAPER, wrinkle_pressure_pa, voltages_v, model=model)
    assert list(result.status) == [OK, WRINKLED]
    if model == "neo-hookean":  # the table's scalar path (one input) decides it the same way
        assert [predict(PAPER, wrinkle_pressure_pa, v, model=model).status for v in voltages_v] == [OK, WRINKLED]
    if model == "neo-hookean-full":  # the taut state next to it has barely any hoop tension left
        hoop, pole = (result.extra[k][0] for k in ("hoop_tension_clamp_n_per_m", "pole_tension_n_per_m"))
        assert 0.0 < hoop < 0.01 * pole


def test_the_membrane_bound_is_d0_of_4_28_thicknesses() -> None:
    """docs/model-large.md: bending's Ritz estimate 0.183 (t/d0)^2 exceeds 1 % below d0 = 4.28 t;
    the table path flags "bending_dominated" below it and answers "ok" above."""
    assert min_membrane_apex_m(100e-6) == pytest.approx(4.28 * 100e-6, rel=2e-3)
    thick = Membrane(radius_m=0.004, thickness_m=200e-6, youngs_modulus_pa=0.8e6)  # a = 20 t
    low, high = 1300.0, 1700.0  # Pa: d0 = 3.9 t and 4.6 t
    assert predict(thick, low, 0.0).status == BENDING_DOMINATED and predict(thick, high, 0.0).status == OK
    for _ in range(40):  # the pressure where the flag stops, by bisection
        mid = 0.5 * (low + high)
        low, high = (mid, high) if predict(thick, mid, 0.0).status == BENDING_DOMINATED else (low, mid)
    assert predict(thick, high, 0.0).apex_deflection_m / thick.thickness_m == pytest.approx(4.28, rel=2e-3)


def test_the_default_breakdown_field_is_60_v_per_um(tmp_path: Path) -> None:
    """The safety default both study kinds start from (protocols.common): 63 V/um is refused."""
    from dea_bench.protocols.specimen import SafetySpec
    from dea_bench.protocols.uniaxial.protocol import load_uniaxial

    assert SafetySpec().breakdown_field == 60e6
    study = 'kind = "uniaxial"\nname = "mini"\n[[samples]]\nthickness = "100um"\n[voltage]\ndwell = "1s"\n'
    path = tmp_path / "study.toml"
    path.write_text(study + 'steps = ["0kV", "5.9kV"]\n', encoding="utf-8")
    assert load_uniaxial(path).max_field_problems() == []  # 59 V/um on the unloaded strip
    path.write_text(study + 'steps = ["0kV", "6.3kV"]\n', encoding="utf-8")
    problems = load_uniaxial(path).max_field_problems()
    assert any("63.0 V/um" in p and "max_field" in p for p in problems), problems


@pytest.mark.parametrize("water_column", [False, True])
def test_calibration_refuses_an_apex_only_a_wrinkled_state_would_give(water_column: bool) -> None:
    """At 300 Pa and 95 % of the voltage that wrinkles it, softening the membrane ends the taut
    branch at the wrinkling boundary, not the fold: an apex beyond the last taut one is
    refused, never fitted to a wrinkled state."""
    low, high = 0.0, 5000.0
    for _ in range(40):  # the first wrinkled voltage at 300 Pa on the table path
        mid = 0.5 * (low + high)
        low, high = (mid, high) if predict(PAPER, 300.0, mid, water_column=water_column).status == OK else (low, mid)
    voltage_v = 0.95 * low
    apex = apex_along_modulus(PAPER, 300.0, voltage_v, water_column)
    fit = calibrate_modulus(PAPER, 300.0, voltage_v, apex(1.0)[0], water_column=water_column)
    assert fit.status == OK and fit.modulus_pa == pytest.approx(PAPER.youngs_modulus_pa, rel=1e-6)
    with pytest.raises(CalibrationError, match=r"\(wrinkled below it\)"):
        calibrate_modulus(PAPER, 300.0, voltage_v, 1.01 * fit.max_apex_m, water_column=water_column)
