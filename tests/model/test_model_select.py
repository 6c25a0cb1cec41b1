"""Model "auto": the cheapest model whose error bound meets the tolerance."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.model import predict
from dea_bench.model.fast import ERROR_BOUND
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import BEYOND_SNAP_THROUGH, OK
from dea_bench.model.select import CHEAPER_MODELS

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
LOADS = (np.array([1170.0, 1370.0]), np.array([0.0, 2000.0]))


def _bounds() -> dict[str, float]:
    """Each cheaper model's worst relative error on LOADS against the full solve, plus the table's."""
    full = predict(PAPER, *LOADS, model="neo-hookean-full").apex_deflection_m
    out = {}
    for name in CHEAPER_MODELS:
        r = predict(PAPER, *LOADS, model=name)
        error = np.abs(r.apex_deflection_m / full - 1.0)
        out[name] = float(np.max(np.where(r.status == OK, error, np.inf)))
    return out


@pytest.mark.parametrize("tolerance", [0.5, 0.2, 0.1, 0.01, 0.002])
def test_picks_the_first_model_in_cost_order_that_meets_the_tolerance(tolerance: float) -> None:
    true_errors = _bounds()
    r = predict(PAPER, *LOADS, model="auto", tolerance=tolerance)
    order = [*CHEAPER_MODELS, "neo-hookean"]
    assert r.model in order
    assert r.reason.startswith(r.model + ":")
    picked = order.index(r.model)
    # the picked model truly meets the tolerance against the full solve
    if r.model != "neo-hookean":
        assert true_errors[r.model] <= tolerance
    # every cheaper model skipped really misses it (its bound adds the table's error)
    for name in order[:picked]:
        assert true_errors[name] + 2 * ERROR_BOUND > tolerance
    assert np.all(r.snap_through_voltage_v > 0)  # bounds from the large-strain model


def test_tolerance_below_the_table_bound_runs_the_full_solve() -> None:
    r = predict(PAPER, 1370.0, 1000.0, model="auto", tolerance=ERROR_BOUND / 2)
    assert r.model == "neo-hookean-full"
    assert "below the table" in r.reason


def test_no_tolerance_means_the_default_large_strain_model() -> None:
    r = predict(PAPER, 1370.0, 1000.0, model="auto")
    assert r.model == "neo-hookean" and r.reason


def test_a_state_beyond_the_fold_never_selects_a_linear_model() -> None:
    r = predict(PAPER, np.array([1370.0, 1370.0]), np.array([0.0, 7000.0]), model="auto", tolerance=0.9)
    assert r.model == "neo-hookean"
    assert list(r.status) == [OK, BEYOND_SNAP_THROUGH]
    assert "not valid here" in r.reason
