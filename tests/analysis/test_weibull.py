"""Lifetime statistics: the censored Weibull fit (lifelines) against known laws, scipy and the
likelihood's closed form; median ranks; the simulator's seeded inverse-power-law lifetimes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from dea_bench.analysis.weibull import fit_weibull, median_ranks, plot_weibull, weibull_y
from dea_bench.simulators.lifetime import LifetimeLaw, damage_threshold, sample_lifetimes
from lifetime_study import FIELD_V_PER_M, LAW, study


# A DEA lifetime law: 1 h at 50 V/um, inverse power law n = 8, Weibull shape 2.
def test_ten_simulated_specimens_recover_the_simulated_law_within_the_intervals(tmp_path) -> None:
    durations, failed = study(seed=1)
    assert 2 <= failed.sum() < 10  # some failed, some survived to the test's end
    fit = fit_weibull(durations, failed)
    true_scale = LAW.scale_at(FIELD_V_PER_M)
    assert true_scale == pytest.approx(3600.0 * 1.1**-8)
    assert fit.shape_ci[0] <= LAW.shape <= fit.shape_ci[1]
    assert fit.scale_ci[0] <= true_scale <= fit.scale_ci[1]
    # The figures the closing note quotes (seed 1: 8 failed, 2 censored at 2000 s).
    assert (fit.specimens, fit.failures) == (10, 8)
    assert fit.shape == pytest.approx(1.938, abs=2e-3) and fit.scale == pytest.approx(1604.7, abs=0.5)
    png = plot_weibull(tmp_path / "weibull.png", durations, failed, fit, truth=(LAW.shape, true_scale))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_complete_sample_matches_scipys_maximum_likelihood() -> None:
    t = stats.weibull_min.rvs(1.7, scale=250.0, size=25, random_state=np.random.default_rng(5))
    fit = fit_weibull(t, np.ones(t.size, dtype=bool))
    shape, location, scale = stats.weibull_min.fit(t, floc=0.0)
    assert location == 0.0
    assert fit.shape == pytest.approx(shape, rel=1e-4) and fit.scale == pytest.approx(scale, rel=1e-4)
    assert fit.log_likelihood == pytest.approx(stats.weibull_min.logpdf(t, shape, scale=scale).sum(), rel=1e-6)


def test_the_scale_is_the_likelihoods_closed_form_at_the_fitted_shape() -> None:
    """d lnL / d eta = 0 gives eta = (sum over all n of t^beta / r)^(1 / beta), survivors included."""
    durations, failed = study(seed=2)
    fit = fit_weibull(durations, failed)
    closed = (np.sum(durations**fit.shape) / failed.sum()) ** (1.0 / fit.shape)
    assert fit.scale == pytest.approx(closed, rel=1e-5)


def test_a_censored_survivor_lengthens_the_fitted_life() -> None:
    failures = np.array([310.0, 520.0, 640.0, 800.0, 1020.0])
    alone = fit_weibull(failures, np.ones(5, dtype=bool))
    survivor = np.append(failures, 1500.0)
    censored = fit_weibull(survivor, np.append(np.ones(5, dtype=bool), False))
    as_failure = fit_weibull(survivor, np.ones(6, dtype=bool))
    # A specimen still whole at 1500 s says the life is longer than the failures alone say,
    # and longer than if it had failed there.
    assert censored.scale > alone.scale and censored.scale > as_failure.scale
    assert censored.quantile(0.5) > alone.quantile(0.5)
    assert censored.quantile(0.5) > as_failure.quantile(0.5)


def test_median_ranks_are_bernards_and_johnsons_adjusted_ranks() -> None:
    t, f = median_ranks([3.0, 1.0, 2.0, 4.0], [True] * 4)
    assert list(t) == [1.0, 2.0, 3.0, 4.0]
    assert f == pytest.approx([(i - 0.3) / 4.4 for i in (1, 2, 3, 4)])
    # 1 failed, 2 survived, 3 failed, 4 failed, 5 survived: ranks 1, 1 + 5/4, 2.25 + 3.75/3.
    t, f = median_ranks([1.0, 2.0, 3.0, 4.0, 5.0], [True, False, True, True, False])
    assert list(t) == [1.0, 3.0, 4.0]
    assert f == pytest.approx([(j - 0.3) / 5.4 for j in (1.0, 2.25, 3.5)])
    assert weibull_y(1.0 - math.exp(-1.0)) == pytest.approx(0.0)  # 63.2 %: t = scale


@pytest.mark.parametrize(
    "durations, failed, match",
    [
        ([1.0, 2.0, 3.0], [True, False, False], "at least 2 failures"),
        ([1.0, -2.0, 3.0], [True, True, True], "> 0 and finite"),
        ([1.0, math.nan, 3.0], [True, True, True], "> 0 and finite"),
        ([1.0, 2.0], [True, True, True], "one length"),
    ],
)
def test_bad_input_is_refused(durations, failed, match) -> None:
    with pytest.raises(ValueError, match=match):
        fit_weibull(durations, failed)


def test_the_simulated_lifetime_is_seeded_and_follows_its_law() -> None:
    a, b = sample_lifetimes(LAW, 60e6, 5, seed=7), sample_lifetimes(LAW, 60e6, 5, seed=7)
    assert list(a) == list(b)
    assert LAW.scale_at(100e6) == pytest.approx(3600.0 * 2.0**-8)
    assert LAW.scale_at(0.0) == math.inf and LAW.damage_rate_per_s(0.0) == 0.0
    # At a constant field the cumulative damage reaches its threshold at the sampled time.
    field = 70e6
    assert LAW.scale_at(field) * LAW.damage_rate_per_s(field) == pytest.approx(1.0)
    many = sample_lifetimes(LAW, field, 20000, seed=3)
    assert many.mean() == pytest.approx(LAW.scale_at(field) * math.gamma(1.0 + 1.0 / LAW.shape), rel=0.02)
    assert damage_threshold(LAW, np.random.default_rng(0)) > 0.0
    with pytest.raises(ValueError, match="shape"):
        LifetimeLaw(shape=0.0, scale_s=1.0, reference_field_v_per_m=1.0, exponent=1.0)
