"""The simulated lifetime study the Weibull and `dea-bench lifetime` tests share: ten
specimens drawn from one law at one field, the survivors right-censored at the test's end."""

from __future__ import annotations

import numpy as np

from dea_bench.simulators.lifetime import LifetimeLaw, sample_lifetimes

LAW = LifetimeLaw(shape=2.0, scale_s=3600.0, reference_field_v_per_m=50e6, exponent=8.0)
FIELD_V_PER_M = 55e6  # the true field of the study: scale 3600 x 1.1^-8 = 1679 s
TEST_END_S = 2000.0  # the survivors are right-censored here


def study(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Ten specimens' (durations s, failed) for `seed`."""
    t = sample_lifetimes(LAW, FIELD_V_PER_M, 10, seed=seed)
    return np.minimum(t, TEST_END_S), t <= TEST_END_S
