"""The simulated specimen's stochastic lifetime ([simulation.lifetime]): a breakdown at the time
its seeded Weibull draw says, at the true field, and a dry-run lifetime study of ten
simulated specimens whose Weibull fit recovers the simulated law within its intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dea_bench.analysis.weibull import fit_weibull
from dea_bench.core.clock import VirtualClock
from dea_bench.model.membrane import Membrane
from dea_bench.simulators.config import LifetimeConfig, SimulationConfig
from dea_bench.simulators.plant import Plant, PlantSettings

SPECIMEN = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
LIFE = {"shape": 2.0, "scale": "1000s", "reference_field": "10V/um", "exponent": 8.0}
LEVEL_V = 2.0  # 1 kV at the amplifier: 10 V/um across the flat 100 um membrane (no head)
TEST_END_S = 1200.0


def plant(seed: int, lifetime: dict | None = LIFE) -> tuple[Plant, VirtualClock]:
    sim = SimulationConfig.model_validate({"seed": seed, "monitor_noise_v": 0.0, "lifetime": lifetime})
    clock = VirtualClock()
    return Plant(PlantSettings(membrane=SPECIMEN, sim=sim), clock), clock


def breakdown_time_s(p: Plant) -> float | None:
    return next((t for t, text in p.events if text.startswith("lifetime reached")), None)


def test_the_config_takes_units() -> None:
    config = LifetimeConfig.model_validate({"shape": 1.5, "scale": "2h", "reference_field": "60V/um"})
    assert (config.scale, config.reference_field, config.exponent) == (7200.0, 60e6, 8.0)
    with pytest.raises(ValueError):
        LifetimeConfig.model_validate({"shape": 0, "scale": "1s", "reference_field": "1V/um"})


def test_a_held_field_breaks_the_specimen_down_when_its_draw_says() -> None:
    p, clock = plant(seed=4)
    p.set_generator(LEVEL_V, True, math.inf)
    clock.sleep(1.0)
    field = p.true_field_v_per_m()
    assert field == pytest.approx(10e6, rel=1e-6)
    assert p.lifetime_law is not None
    expected_s = p.lifetime_law.scale_at(field) * p.lifetime_threshold
    clock.sleep(10 * expected_s)
    broke = breakdown_time_s(p)
    assert broke is not None
    # The 0.1 s slew to 1 kV at 10 kV/s ages it less than the hold: at most that late.
    assert expected_s <= broke <= expected_s + 0.1
    assert p.hv_output_v < 10.0 and p.membrane_state == "ruptured"


def test_no_field_no_ageing_and_the_noise_stream_is_untouched() -> None:
    aged, clock = plant(seed=4)
    clock.sleep(1e6)  # output off: no field, no damage
    assert aged.lifetime_damage == 0.0 and breakdown_time_s(aged) is None
    plain, _ = plant(seed=4, lifetime=None)
    assert plain.lifetime_law is None and plain.lifetime_threshold == math.inf
    assert aged.rng.bit_generator.state == plain.rng.bit_generator.state  # a seeded run's noise as before


def study(seeds: range) -> tuple[np.ndarray, np.ndarray]:
    """Specimens of these seeds held at 1 kV until they break down or the test ends."""
    durations, failed = [], []
    for seed in seeds:
        p, clock = plant(seed)
        p.set_generator(LEVEL_V, True, math.inf)
        clock.sleep(TEST_END_S)
        broke = breakdown_time_s(p)
        durations.append(TEST_END_S if broke is None else broke)
        failed.append(broke is not None)
    return np.array(durations), np.array(failed)


def test_dry_run_lifetime_studies_of_ten_simulated_specimens_recover_the_law() -> None:
    """Twenty studies of ten specimens (seeds 10 k .. 10 k + 9), survivors censored at 1200 s.

    A 95 % interval from ten specimens misses now and then (the first study, seeds 0-9,
    drew ten early failures: scale 787 s [641, 932] against the true 1000 s), so the
    assertion is on coverage: Wald intervals at n = 10 hold both true values in ~83 % of
    studies (docs/lifetime.md); at least 14 of 20 here (a chance below 1e-3 to fail if so).
    All 200 specimens together pin the law down to a few per cent."""
    true_shape, true_scale = 2.0, 1000.0  # held at the reference field itself
    covered, pooled_t, pooled_failed = 0, [], []
    for k in range(20):
        durations, failed = study(range(10 * k, 10 * k + 10))
        pooled_t.append(durations)
        pooled_failed.append(failed)
        fit = fit_weibull(durations, failed)
        covered += fit.shape_ci[0] <= true_shape <= fit.shape_ci[1] and fit.scale_ci[0] <= true_scale <= fit.scale_ci[1]
    assert covered >= 14
    pooled = fit_weibull(np.concatenate(pooled_t), np.concatenate(pooled_failed))
    assert pooled.shape == pytest.approx(true_shape, rel=0.12) and pooled.scale == pytest.approx(true_scale, rel=0.05)
    assert pooled.shape_ci[0] <= true_shape <= pooled.shape_ci[1]
    assert pooled.scale_ci[0] <= true_scale <= pooled.scale_ci[1]
