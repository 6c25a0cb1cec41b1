"""The exact Hencky membrane: classical K, independent shooting check, voltage term."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from dea_bench.model import predict
from dea_bench.model.hencky import hencky_coefficient, voltage_table
from dea_bench.model.membrane import Membrane
from dea_bench.model.result import OK, WRINKLED

PAPER = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6)


def _direct(nu: float, m: float) -> tuple[float, float]:
    """Shoot S'' + 3 S'/rho = -1/(8 S^2) on S(0) with S'(1) + (1 - nu)(S(1) + m) = 0.

    An independent check of the similarity solution: returns (K, S(0)).
    """
    r0 = 1e-5

    def run(s0: float) -> np.ndarray:
        def rhs(r: float, y: np.ndarray) -> list[float]:
            return [y[1], -1.0 / (8.0 * y[0] ** 2) - 3.0 * y[1] / r, r / (2.0 * y[0])]

        y0 = [s0 - r0**2 / (64 * s0**2), -r0 / (32 * s0**2), r0**2 / (4 * s0)]
        return solve_ivp(rhs, (r0, 1.0), y0, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]

    s0 = brentq(lambda s: (lambda y: y[1] + (1 - nu) * (y[0] + m))(run(s)), 0.2, 3.0, xtol=1e-14)
    return float(run(s0)[2]), s0


def test_classical_coefficient_at_nu_0_3() -> None:
    assert round(hencky_coefficient(0.3), 3) == 0.653


@pytest.mark.parametrize("nu", [0.3, 0.5])
def test_coefficient_matches_direct_shooting(nu: float) -> None:
    k, _ = _direct(nu, 0.0)
    assert hencky_coefficient(nu) == pytest.approx(k, rel=1e-9)


@pytest.mark.parametrize("m", [0.05, 0.15])
def test_voltage_term_matches_direct_shooting(m: float) -> None:
    s0, k, _, _ = voltage_table(0.5).evaluate(np.array([m]))
    k_direct, s0_direct = _direct(0.5, m)
    assert float(k[0]) == pytest.approx(k_direct, rel=1e-7)
    assert float(s0[0]) == pytest.approx(s0_direct, rel=1e-7)


def test_deflection_formula_at_zero_voltage() -> None:
    r = predict(PAPER, 1370.0, 0.0, model="hencky")
    q = 1370.0 * PAPER.radius_m / (PAPER.youngs_modulus_pa * PAPER.thickness_m)
    assert r.apex_deflection_m == pytest.approx(hencky_coefficient(0.5) * PAPER.radius_m * q ** (1 / 3))
    assert r.status == OK


def test_monotonic_in_pressure_and_voltage_and_wrinkles_at_low_pressure() -> None:
    by_v = predict(PAPER, 1370.0, np.array([0.0, 1000.0, 2000.0, 3000.0]), model="hencky")
    assert np.all(np.diff(by_v.apex_deflection_m) > 0)
    by_p = predict(PAPER, np.array([100.0, 500.0, 1370.0]), 0.0, model="hencky")
    assert np.all(np.diff(by_p.apex_deflection_m) > 0)
    low = predict(PAPER, np.array([5.0, 0.0, 0.0]), np.array([3000.0, 3000.0, 0.0]), model="hencky")
    assert list(low.status) == [WRINKLED, WRINKLED, OK]
    assert low.apex_deflection_m[2] == 0.0
    assert np.isfinite(low.apex_deflection_m).all()


def test_profile_runs_from_apex_to_clamp() -> None:
    r = predict(PAPER, 1370.0, 2000.0, model="hencky", profile_points=21)
    assert r.deflection_m[0] == pytest.approx(r.apex_deflection_m, rel=1e-9)
    assert r.deflection_m[-1] == pytest.approx(0.0, abs=1e-15)
    assert np.all(np.diff(r.deflection_m) < 0)
    assert r.radius_m[-1] == pytest.approx(PAPER.radius_m, rel=1e-12)


def test_an_absurd_pressure_is_outside_the_small_strain_range_not_ok() -> None:
    r = predict(PAPER, 1e300, 0.0, model="hencky")
    assert r.status == "outside_validity" and np.isfinite(r.apex_deflection_m)
    assert "small-strain range (0.2" in r.warnings[0]


def test_the_strain_flag_is_at_a_pole_strain_of_20_percent() -> None:
    """At nu = 0.3 the Hencky pole strain reaches 0.20 below the neo-Hookean limit pressure
    (which uses mu = E/3 whatever nu says): the flag there is the strain's alone."""
    soft = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.8e6, poisson_ratio=0.3)
    low, high = 100.0, 3000.0
    for _ in range(60):  # the pressure where the pole strain is 0.20, to 1e-12
        mid = 0.5 * (low + high)
        low, high = (mid, high) if predict(soft, mid, 0.0, model="hencky").pole_stretch < 1.20 else (low, mid)
    assert predict(soft, low * (1 - 1e-6), 0.0, model="neo-hookean").status == OK  # a state exists there
    assert predict(soft, low * (1 - 1e-6), 0.0, model="hencky").status == OK
    strained = predict(soft, high * (1 + 1e-6), 0.0, model="hencky")
    assert strained.status == "outside_validity" and "pole strain up to 0.2" in strained.warnings[0]


def test_where_no_large_strain_state_exists_hencky_is_not_ok() -> None:
    """Beyond the neo-Hookean fold (V_c = 4.85 kV at 1.37 kPa) or its limit pressure there is
    no balloon to describe: a finite Hencky number there would be a wrong ok."""
    v_c = predict(PAPER, 1370.0, 0.0).snap_through_voltage_v
    r = predict(PAPER, 1370.0, np.array([0.99 * v_c, 1.01 * v_c]), model="hencky")
    assert list(r.status) == [OK, "outside_validity"] and np.isfinite(r.apex_deflection_m).all()
    assert "no large-strain equilibrium" in r.warnings[0]
    p_lim = predict(PAPER, 1370.0, 0.0).limit_pressure_pa  # 3.13 kPa; Hencky's strain there 0.17
    assert predict(PAPER, 0.99 * p_lim, 0.0, model="hencky").status == OK
    assert predict(PAPER, 1.01 * p_lim, 0.0, model="hencky").status == "outside_validity"
