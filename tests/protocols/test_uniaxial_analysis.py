"""Eq. 2 per step, the study fit, outliers flagged, and the paper's slopes turned into E."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.core.constants import VACUUM_PERMITTIVITY_F_PER_M
from dea_bench.core.errors import ModelInputError
from dea_bench.protocols.uniaxial.analysis import (
    StudyPoint,
    analyse_study,
    loaded_thickness_m,
    points_from_rows,
    step_strain,
)

EPS_R = 2.72


def _points(
    slope_by_sample: dict[str, tuple[float, float]],
    voltages_v: np.ndarray,
    noise: float = 0.0,
    seed: int = 0,
    tolerance_by_sample: dict[str, float] | None = None,
    true_factor_by_sample: dict[str, float] | None = None,
) -> list[StudyPoint]:
    """Points on s = slope V^2/t_true^2 per sample (slope, stated thickness), strain noise optional.

    `tolerance_by_sample`: each strip's stated relative thickness uncertainty (else none
    recorded); `true_factor_by_sample`: the true thickness over the stated one (else 1).
    """
    rng = np.random.default_rng(seed)
    points = []
    for sample, (slope, thickness_m) in slope_by_sample.items():
        true_m = thickness_m * (true_factor_by_sample or {}).get(sample, 1.0)
        relative = (tolerance_by_sample or {}).get(sample, math.nan)
        for voltage_v in voltages_v:
            strain = slope * (voltage_v / true_m) ** 2 + noise * rng.standard_normal()
            points.append(
                StudyPoint(
                    len(points),
                    sample,
                    thickness_m,
                    thickness_m,
                    float(voltage_v),
                    strain,
                    "ok",
                    thickness_uncertainty_m=relative * thickness_m,
                )
            )
    return points


def test_strain_from_widths_is_eq2_with_volume_conserved() -> None:
    # Build the on-state from a known thickness strain: area grows by 1/(1 - s).
    strain_true, w1_off, w2_off = 0.031, 250.3, 190.7
    grow = 1.0 / math.sqrt(1.0 - strain_true)
    strain, sigma = step_strain(w1_off, w2_off, w1_off * grow, w2_off * grow, 0.01, 0.02)
    assert strain == pytest.approx(strain_true, rel=1e-12)
    # The volume is the same off and on: t_off A_off = t_on A_on with t_on = (1 - s) t_off.
    t0, l1, l2 = 100e-6, 260.0, 180.0
    t_off = loaded_thickness_m(t0, l1, l2, w1_off, w2_off)
    assert t_off * w1_off * w2_off == pytest.approx(t0 * l1 * l2)
    t_on = loaded_thickness_m(t0, l1, l2, w1_off * grow, w2_off * grow)
    assert (t_off - t_on) / t_off == pytest.approx(strain)
    expected_sigma = (1 - strain) * math.sqrt(
        (0.01 / w1_off) ** 2 + (0.02 / w2_off) ** 2 + (0.01 / (w1_off * grow)) ** 2 + (0.02 / (w2_off * grow)) ** 2
    )
    assert sigma == pytest.approx(expected_sigma)
    with pytest.raises(ModelInputError):
        loaded_thickness_m(t0, l1, 0.0, w1_off, w2_off)


def test_paper_slopes_give_the_moduli_of_physics_item_1() -> None:
    # Fig. 2's slopes, as printed, for 80, 100, 120 um; E = eps_r eps0 / slope by Eq. 1.
    printed = {80e-6: 1.98e-17, 100e-6: 2.60e-17, 120e-6: 1.78e-17}
    voltages_v = np.linspace(0.0, 3000.0, 13)
    points = _points({f"t{t * 1e6:g}": (s, t) for t, s in printed.items()}, voltages_v)
    fit = analyse_study(points, EPS_R)
    moduli_mpa = {t: fit.per_thickness[t].youngs_modulus_pa / 1e6 for t in printed}
    for thickness_m, slope in printed.items():
        assert moduli_mpa[thickness_m] == pytest.approx(EPS_R * VACUUM_PERMITTIVITY_F_PER_M / slope / 1e6, rel=1e-9)
    # E = eps_r eps0 / slope: 1.22, 0.93, 1.35 MPa, not the printed "0.825-1.21 MPa" (docs/model-paper.md).
    assert [round(moduli_mpa[t], 2) for t in sorted(printed)] == [1.22, 0.93, 1.35]
    assert max(moduli_mpa.values()) > 1.21 and min(moduli_mpa.values()) > 0.825


def test_noisy_study_recovers_e_within_its_uncertainty() -> None:
    modulus_pa = 0.95e6
    slope = EPS_R * VACUUM_PERMITTIVITY_F_PER_M / modulus_pa
    samples = {f"s{i}": (slope, t) for i, t in enumerate((80e-6, 100e-6, 120e-6))}
    fit = analyse_study(_points(samples, np.linspace(0, 3000, 13), noise=5e-4, seed=11), EPS_R)
    assert abs(fit.youngs_modulus_pa - modulus_pa) < 3 * fit.uncertainty_pa
    assert fit.uncertainty_pa < 0.05 * modulus_pa
    assert fit.outliers == [] and fit.excluded == {}
    assert set(fit.per_sample) == set(samples)


def test_outlier_is_flagged_listed_and_left_out() -> None:
    slope = EPS_R * VACUUM_PERMITTIVITY_F_PER_M / 1.0e6
    points = _points({"a": (slope, 100e-6), "b": (slope, 100e-6)}, np.linspace(0, 3000, 9), noise=2e-4, seed=2)
    clean = analyse_study(points, EPS_R)
    bad = points[5]
    points[5] = StudyPoint(
        bad.step, bad.sample, bad.thickness_m, bad.thickness_off_m, bad.voltage_v, bad.thickness_strain + 0.02, "ok"
    )
    flagged = analyse_study(points, EPS_R)
    assert flagged.outliers == [5]
    assert flagged.n_points_used == len(points) - 1
    assert abs(flagged.youngs_modulus_pa - clean.youngs_modulus_pa) < 2 * clean.overall.standard_error_pa
    # Without the flag the 2 % jump would pull E visibly: the flag matters.
    unflagged = analyse_study(points, EPS_R, outlier_sigma=math.inf)
    assert unflagged.outliers == []
    assert abs(unflagged.youngs_modulus_pa - clean.youngs_modulus_pa) > 3 * clean.overall.standard_error_pa


def test_bad_vision_quality_is_excluded_with_its_reason() -> None:
    slope = EPS_R * VACUUM_PERMITTIVITY_F_PER_M / 1.0e6
    points = _points({"a": (slope, 100e-6)}, np.linspace(0, 3000, 7))
    p = points[3]
    points[3] = StudyPoint(p.step, p.sample, p.thickness_m, p.thickness_off_m, p.voltage_v, math.nan, "weak_edge")
    fit = analyse_study(points, EPS_R)
    assert fit.excluded == {3: "vision quality weak_edge"}
    assert fit.youngs_modulus_pa == pytest.approx(1.0e6, rel=1e-9)
    with pytest.raises(ModelInputError):
        analyse_study([StudyPoint(0, "a", 1e-4, 1e-4, 1000.0, math.nan, "no_electrode")], EPS_R)


def test_between_sample_spread_sets_the_uncertainty() -> None:
    # Noise-free strips whose moduli differ by +-10 %: the fit error is ~0, the spread is not.
    eps = EPS_R * VACUUM_PERMITTIVITY_F_PER_M
    moduli = [0.9e6, 1.0e6, 1.1e6]
    samples = {f"s{i}": (eps / e, 100e-6) for i, e in enumerate(moduli)}
    fit = analyse_study(_points(samples, np.linspace(0, 3000, 7)), EPS_R)
    per_sample = [fit.per_sample[s].youngs_modulus_pa for s in samples]
    assert per_sample == pytest.approx(moduli)
    assert fit.between_sample_sem_pa == pytest.approx(np.std(moduli, ddof=1) / math.sqrt(3))
    assert fit.uncertainty_pa == fit.between_sample_sem_pa


def test_points_from_csv_rows() -> None:
    rows = [
        {
            "step": "4",
            "sample": "a",
            "thickness_um": "100.0",
            "thickness_off_um": "97.5",
            "voltage_set_v": "2000.0",
            "thickness_strain": "0.012",
            "quality": "ok",
        },
        {
            "step": "5",
            "sample": "a",
            "thickness_um": "100.0",
            "thickness_off_um": "97.5",
            "voltage_set_v": "2500.0",
            "thickness_strain": "",
            "quality": "clipped",
        },
    ]
    points = points_from_rows(rows)
    assert points[0].thickness_off_m == pytest.approx(97.5e-6)
    assert points[0].v2_over_t2_v2_per_m2 == pytest.approx((2000.0 / 97.5e-6) ** 2)
    assert math.isnan(points[1].thickness_strain) and points[1].quality == "clipped"


def test_thickness_tolerance_enters_the_uncertainty_as_twice_its_relative_size() -> None:
    # By hand: one strip, 5 % thickness at 1 sigma, a noisy fit. E goes as 1/t^2, so the
    # thickness gives 2 x 5 % = 10 % of E, combined in quadrature with the fit's own SE.
    eps = EPS_R * VACUUM_PERMITTIVITY_F_PER_M
    points = _points({"a": (eps / 0.84e6, 100e-6)}, np.linspace(0, 3000, 13), 5e-4, 3, {"a": 0.05})
    fit = analyse_study(points, EPS_R)
    e_pa, se_pa = fit.youngs_modulus_pa, fit.overall.standard_error_pa
    assert fit.between_sample_sem_pa is None and fit.statistical_uncertainty_pa == se_pa
    assert fit.thickness_tolerance == pytest.approx(0.05, rel=1e-12)
    assert fit.thickness_uncertainty_pa == pytest.approx(0.10 * e_pa, rel=1e-12)
    hand = e_pa * math.sqrt((se_pa / e_pa) ** 2 + (2 * 0.05) ** 2)
    assert fit.uncertainty_pa == pytest.approx(hand, rel=1e-12)
    assert fit.uncertainty_pa > fit.statistical_uncertainty_pa
    assert "2 x the strips' 5 % thickness uncertainty" in fit.uncertainty_text()


def test_a_thinner_strip_than_stated_is_covered_by_its_thickness_tolerance() -> None:
    # The simulated bench's case: strips 3 % thinner than stated read E low by 0.97^2,
    # hundreds of fit SEs off; the stated 5 % thickness brings the truth inside 1 sigma.
    eps = EPS_R * VACUUM_PERMITTIVITY_F_PER_M
    samples = {f"s{i}": (eps / 0.84e6, t) for i, t in enumerate((80e-6, 100e-6, 120e-6))}
    thinner = dict.fromkeys(samples, 0.97)
    points = _points(samples, np.linspace(0, 3000, 13), 2e-5, 5, dict.fromkeys(samples, 0.05), thinner)
    fit = analyse_study(points, EPS_R)
    assert fit.youngs_modulus_pa == pytest.approx(0.84e6 * 0.97**2, rel=2e-3)
    assert abs(fit.youngs_modulus_pa - 0.84e6) > 20 * fit.statistical_uncertainty_pa
    assert abs(fit.youngs_modulus_pa - 0.84e6) < fit.uncertainty_pa


def test_each_strips_share_of_the_thickness_follows_its_weight_in_the_fit() -> None:
    # Two strips, 80 and 120 um, 2 % and 8 %: the thinner strip's V^2/t^2 is larger, so it
    # weighs more, w = sum(x^2) of the strip / sum(x^2) = 1 / (1 + (80/120)^4).
    eps = EPS_R * VACUUM_PERMITTIVITY_F_PER_M
    samples = {"thin": (eps / 1e6, 80e-6), "thick": (eps / 1e6, 120e-6)}
    voltages_v = np.linspace(0, 3000, 7)
    tolerances = {"thin": 0.02, "thick": 0.08}
    fit = analyse_study(_points(samples, voltages_v, tolerance_by_sample=tolerances), EPS_R)
    w_thin = 1.0 / (1.0 + (80.0 / 120.0) ** 4)
    assert fit.thickness_tolerance == pytest.approx(w_thin * 0.02 + (1 - w_thin) * 0.08, rel=1e-12)
    assert fit.per_sample_tolerance == pytest.approx(tolerances)
    assert fit.per_thickness_tolerance == pytest.approx({80e-6: 0.02, 120e-6: 0.08})
    # The weight is the fit's own: a "thick" strip 1 % thicker than stated strains less than
    # its stated V^2/t^2 says, and raises E by 2 x w_thick x 1 % (first order), as the
    # propagation assumes. (Noise-free lines: nothing to flag as an outlier.)
    moved = analyse_study(
        _points(samples, voltages_v, true_factor_by_sample={"thick": 1.01}), EPS_R, outlier_sigma=math.inf
    )
    assert moved.youngs_modulus_pa / 1e6 - 1.0 == pytest.approx(2 * (1 - w_thin) * 0.01, rel=0.02)


def test_a_record_without_thickness_uncertainties_says_it_left_them_out() -> None:
    eps = EPS_R * VACUUM_PERMITTIVITY_F_PER_M
    fit = analyse_study(_points({"a": (eps / 1e6, 100e-6)}, np.linspace(0, 3000, 7), 1e-4, 1), EPS_R)
    assert fit.thickness_tolerance == 0.0 and fit.thickness_unstated == ["a"]
    assert fit.uncertainty_pa == fit.statistical_uncertainty_pa
    assert "no thickness uncertainty recorded for a" in fit.uncertainty_text()
